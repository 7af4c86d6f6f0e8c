//! Building blocks of the fused attention kernel: strided matrix views, a bounds-checked wrapper
//! around the `gemm` crate's tile products, and the element-wise row loops (max, exp, sum) written
//! so that LLVM vectorises them, compiled twice: for the baseline target and for AVX-512.

use std::sync::OnceLock;

/// A read-only strided matrix inside a slice: element `(r, c)` is `data[offset + r·rs + c·cs]`.
/// Strides may be zero (broadcast) and need not be row-major; transposing is free.
#[derive(Clone, Copy, Debug)]
pub(super) struct Mat<'a> {
    pub data: &'a [f32],
    pub offset: usize,
    pub rows: usize,
    pub cols: usize,
    pub rs: usize,
    pub cs: usize,
}

impl Mat<'_> {
    /// The transpose, as a view of the same elements.
    pub fn t(self) -> Self {
        Self { rows: self.cols, cols: self.rows, rs: self.cs, cs: self.rs, ..self }
    }

    /// Whether every element lies inside `data`.
    fn in_bounds(&self) -> bool {
        self.rows == 0
            || self.cols == 0
            || last_index(self.offset, self.rows, self.cols, self.rs, self.cs) < self.data.len()
    }
}

/// A mutable row-major matrix inside a slice: element `(r, c)` is `data[offset + r·rs + c]`, with
/// `rs ≥ cols` so distinct elements never alias.
#[derive(Debug)]
pub(super) struct MatMut<'a> {
    pub data: &'a mut [f32],
    pub offset: usize,
    pub rows: usize,
    pub cols: usize,
    pub rs: usize,
}

fn last_index(offset: usize, rows: usize, cols: usize, rs: usize, cs: usize) -> usize {
    offset + (rows - 1) * rs + (cols - 1) * cs
}

/// `dst ← [dst +] alpha · a · b`: `a` is `[m, k]`, `b` is `[k, n]`, `dst` is `[m, n]`
/// (`accumulate` keeps the old `dst`, otherwise it is overwritten). Single-threaded: the kernel
/// parallelises over tiles.
///
/// # Panics
/// On mismatched sizes or views reaching outside their slices (internal invariants of the kernel).
pub(super) fn matmul(dst: MatMut, a: Mat, b: Mat, alpha: f32, accumulate: bool) {
    let (m, n, k) = (dst.rows, dst.cols, a.cols);
    assert!(
        a.rows == m && b.rows == k && b.cols == n,
        "matmul: [{m}, {n}] ← [{}, {k}] · [{}, {}]",
        a.rows,
        b.rows,
        b.cols
    );
    assert!(a.in_bounds() && b.in_bounds(), "matmul: operand view out of bounds");
    assert!(dst.rs >= n, "matmul: destination rows overlap");
    if m == 0 || n == 0 {
        return;
    }
    assert!(last_index(dst.offset, m, n, dst.rs, 1) < dst.data.len(), "matmul: destination view out of bounds");
    if k == 0 {
        if !accumulate {
            for r in 0..m {
                dst.data[dst.offset + r * dst.rs..][..n].fill(0.0);
            }
        }
        return;
    }
    // SAFETY: the asserts above guarantee that every element `gemm` reads (`a`, `b`) or writes
    // (`dst`) lies inside the corresponding slice; `dst` is borrowed mutably, so it cannot alias
    // the shared borrows `a.data`, `b.data`; `rs ≥ n` with unit column stride makes the written
    // elements pairwise distinct, as `gemm` requires. (`gemm` computes `dst := α·dst + β·lhs·rhs`;
    // with `read_dst = false` the old `dst` is never read, so it may be uninitialised garbage.)
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.data.as_mut_ptr().add(dst.offset),
            1,
            dst.rs as isize,
            accumulate,
            a.data.as_ptr().add(a.offset),
            a.cs as isize,
            a.rs as isize,
            b.data.as_ptr().add(b.offset),
            b.cs as isize,
            b.rs as isize,
            1.0,
            alpha,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// The widest instruction set the row loops are compiled for that the running CPU supports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Simd {
    /// AVX-512F with FMA.
    Avx512,
    /// AVX2 with FMA.
    Avx2,
    /// The compilation target's baseline (SSE2 on x86-64).
    Baseline,
}

/// Detected once per process. `TSSR_SIMD=avx2|baseline` caps the choice (to test the fallbacks).
fn simd() -> Simd {
    static SIMD: OnceLock<Simd> = OnceLock::new();
    *SIMD.get_or_init(|| {
        let cap = std::env::var("TSSR_SIMD");
        if cap.as_deref() == Ok("baseline") {
            return Simd::Baseline;
        }
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            if has!("avx512f") && has!("fma") && cap.as_deref() != Ok("avx2") {
                return Simd::Avx512;
            }
            if has!("avx2") && has!("fma") {
                return Simd::Avx2;
            }
        }
        Simd::Baseline
    })
}

/// How the row loops compute `a · b + c`: one fused instruction where the target has FMA, two
/// operations otherwise (`f32::mul_add` without hardware FMA is a slow library call).
trait MulAdd {
    fn mul_add(a: f32, b: f32, c: f32) -> f32;
}

/// Hardware FMA.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
struct Fused;

impl MulAdd for Fused {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
}

/// Separate multiply and add.
struct Unfused;

impl MulAdd for Unfused {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a * b + c
    }
}

/// Defines a function whose body is generic over `$fma: MulAdd` three times: for AVX-512, for
/// AVX2 (both with FMA) and for the baseline target, chosen at run time by [`simd`]. The bodies
/// are plain loops over fixed-width lanes that LLVM vectorises for whichever target it compiles.
macro_rules! simd_dispatch {
    (
        $(#[$meta:meta])*
        $vis:vis fn $name:ident<$fma:ident>($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block
    ) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            fn body<$fma: MulAdd>($($arg: $ty),*) $(-> $ret)? $body

            #[cfg(target_arch = "x86_64")]
            {
                // `unsafe fn` rather than safe `#[target_feature]` fns (Rust ≥ 1.86) for MSRV 1.85.
                /// # Safety
                /// The CPU must support AVX-512F and FMA.
                #[target_feature(enable = "avx512f,fma")]
                unsafe fn avx512($($arg: $ty),*) $(-> $ret)? {
                    body::<Fused>($($arg),*)
                }
                /// # Safety
                /// The CPU must support AVX2 and FMA.
                #[target_feature(enable = "avx2,fma")]
                unsafe fn avx2($($arg: $ty),*) $(-> $ret)? {
                    body::<Fused>($($arg),*)
                }
                match simd() {
                    // SAFETY: `simd` detected these features on the running CPU, the only
                    // requirement of `avx512` / `avx2`; the body itself is safe code.
                    Simd::Avx512 => return unsafe { avx512($($arg),*) },
                    Simd::Avx2 => return unsafe { avx2($($arg),*) },
                    Simd::Baseline => {}
                }
            }
            body::<Unfused>($($arg),*)
        }
    };
}

/// Lanes of the hand-unrolled reductions: one AVX-512 register of f32.
const LANES: usize = 16;

/// `exp(x)` for f32, Cephes `expf`: range reduction by ln 2 and a degree-6 polynomial, relative
/// error ≈ 2e-7 over the normal range; `x < −87.3` (including −∞) gives exactly 0. Branch-free, so
/// loops over it vectorise.
#[inline(always)]
fn exp<F: MulAdd>(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    // Adding and subtracting 1.5·2²³ rounds to the nearest integer (|v| < 2²²).
    const ROUND: f32 = 12_582_912.0;
    let xc = x.clamp(-87.3, 88.3);
    let n = F::mul_add(xc, LOG2E, ROUND) - ROUND;
    let r = F::mul_add(n, -LN2_LO, F::mul_add(n, -LN2_HI, xc));
    let mut p = 1.987_569_1e-4;
    p = F::mul_add(p, r, 1.398_199_9e-3);
    p = F::mul_add(p, r, 8.333_452e-3);
    p = F::mul_add(p, r, 4.166_579_6e-2);
    p = F::mul_add(p, r, 0.166_666_65);
    p = F::mul_add(p, r, 0.5);
    let y = F::mul_add(p, r * r, r) + 1.0;
    // 2ⁿ without a float → int conversion (Rust's saturating `as` does not vectorise): n + 127 ∈
    // [1, 254] lands in the low mantissa bits of n + 127 + 2²³; shifting them into the exponent field
    // drops the rest.
    let two_n = f32::from_bits((n + (127.0 + 8_388_608.0)).to_bits() << 23);
    if x < -87.3 {
        0.0
    } else {
        y * two_n
    }
}

simd_dispatch! {
    /// The maximum of `x` (−∞ when empty).
    pub(super) fn row_max<F>(x: &[f32]) -> f32 {
        let mut acc = [f32::NEG_INFINITY; LANES];
        let mut chunks = x.chunks_exact(LANES);
        for chunk in &mut chunks {
            for (a, &v) in acc.iter_mut().zip(chunk) {
                *a = if v > *a { v } else { *a };
            }
        }
        let tail = chunks.remainder().iter().fold(f32::NEG_INFINITY, |m, &v| if v > m { v } else { m });
        acc.iter().fold(tail, |m, &v| if v > m { v } else { m })
    }
}

simd_dispatch! {
    /// `x ← exp(x − shift)`, returning the sum of the new `x`.
    pub(super) fn exp_sub_sum<F>(x: &mut [f32], shift: f32) -> f32 {
        let mut acc = [0.0f32; LANES];
        let mut chunks = x.chunks_exact_mut(LANES);
        for chunk in &mut chunks {
            for (a, v) in acc.iter_mut().zip(chunk) {
                *v = exp::<F>(*v - shift);
                *a += *v;
            }
        }
        let mut tail = 0.0;
        for v in chunks.into_remainder() {
            *v = exp::<F>(*v - shift);
            tail += *v;
        }
        acc.iter().sum::<f32>() + tail
    }
}

simd_dispatch! {
    /// `x ← exp(x − shift)`.
    pub(super) fn exp_sub<F>(x: &mut [f32], shift: f32) {
        for v in x {
            *v = exp::<F>(*v - shift);
        }
    }
}

simd_dispatch! {
    /// `ds ← p ⊙ (ds − delta)`: turns `dP` into `dS` for one row.
    pub(super) fn softmax_grad<F>(ds: &mut [f32], p: &[f32], delta: f32) {
        for (g, &p) in ds.iter_mut().zip(p) {
            *g = p * (*g - delta);
        }
    }
}

simd_dispatch! {
    /// `x ← x · s`.
    pub(super) fn scale<F>(x: &mut [f32], s: f32) {
        for v in x {
            *v *= s;
        }
    }
}

simd_dispatch! {
    /// `Σ a ⊙ b`.
    pub(super) fn dot<F>(a: &[f32], b: &[f32]) -> f32 {
        let mut acc = [0.0f32; LANES];
        let mut ca = a.chunks_exact(LANES);
        let mut cb = b.chunks_exact(LANES);
        for (xa, xb) in (&mut ca).zip(&mut cb) {
            for ((s, &u), &v) in acc.iter_mut().zip(xa).zip(xb) {
                *s = F::mul_add(u, v, *s);
            }
        }
        let tail: f32 = ca.remainder().iter().zip(cb.remainder()).map(|(&u, &v)| u * v).sum();
        acc.iter().sum::<f32>() + tail
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_matches_std() {
        let mut worst = 0.0f32;
        for i in -8700..=8800 {
            let x = i as f32 * 0.01;
            let rel =
                ((exp::<Unfused>(x) - x.exp()) / x.exp()).abs().max(((exp::<Fused>(x) - x.exp()) / x.exp()).abs());
            worst = worst.max(rel);
        }
        assert!(worst < 1e-6, "max relative error {worst}");
        assert_eq!(exp::<Unfused>(f32::NEG_INFINITY), 0.0);
        assert_eq!(exp::<Fused>(-100.0), 0.0);
    }

    #[test]
    fn row_helpers() {
        let x: Vec<f32> = (0..37).map(|i| ((i * 7) % 11) as f32 - 3.0).collect();
        assert_eq!(row_max(&x), 7.0);
        assert_eq!(row_max(&[]), f32::NEG_INFINITY);
        let mut y = x.clone();
        let sum = exp_sub_sum(&mut y, 7.0);
        let want: f32 = x.iter().map(|v| (v - 7.0).exp()).sum();
        assert!((sum - want).abs() < 1e-5 * want);
        assert!((dot(&x, &x) - x.iter().map(|v| v * v).sum::<f32>()).abs() < 1e-3);
    }

    #[test]
    fn matmul_strided() {
        // a: [2, 3] row-major; b = aᵀ viewed through strides: a·aᵀ.
        let a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let view = Mat { data: &a, offset: 0, rows: 2, cols: 3, rs: 3, cs: 1 };
        let mut out = [0.0f32; 4];
        matmul(MatMut { data: &mut out, offset: 0, rows: 2, cols: 2, rs: 2 }, view, view.t(), 2.0, false);
        assert_eq!(out, [28.0, 64.0, 64.0, 154.0]);
    }
}

//! Building blocks of the fused attention kernel: strided matrix views, a bounds-checked wrapper
//! around the `gemm` crate's tile products, and the element-wise row loops (max, exp, sum) written
//! so that LLVM vectorises them, compiled per instruction set ([`crate::simd`]).

use crate::simd::{exp, simd_dispatch, LANES};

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

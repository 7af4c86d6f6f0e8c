//! Run-time instruction-set dispatch for the kernels' element-wise loops: a loop body written once,
//! generic over how `a · b + c` is computed, compiled for AVX-512, AVX2 (both with FMA) and the
//! baseline target by [`simd_dispatch!`], and picked once per process by [`simd`]; and a
//! branch-free `exp` that vectorises inside such loops (std's `f32::exp` is a library call per
//! element).

use std::sync::OnceLock;

/// The widest instruction set the row loops are compiled for that the running CPU supports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Simd {
    /// AVX-512F with FMA.
    Avx512,
    /// AVX2 with FMA.
    Avx2,
    /// The compilation target's baseline (SSE2 on x86-64).
    Baseline,
}

/// Detected once per process. `TSSR_SIMD=avx2|baseline` caps the choice (to test the fallbacks).
pub(crate) fn simd() -> Simd {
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
pub(crate) trait MulAdd {
    fn mul_add(a: f32, b: f32, c: f32) -> f32;
}

/// Hardware FMA.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) struct Fused;

impl MulAdd for Fused {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
}

/// Separate multiply and add.
pub(crate) struct Unfused;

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
            fn body<$fma: $crate::simd::MulAdd>($($arg: $ty),*) $(-> $ret)? $body

            #[cfg(target_arch = "x86_64")]
            {
                // `unsafe fn` rather than safe `#[target_feature]` fns (Rust ≥ 1.86) for MSRV 1.85.
                /// # Safety
                /// The CPU must support AVX-512F and FMA.
                #[target_feature(enable = "avx512f,fma")]
                unsafe fn avx512($($arg: $ty),*) $(-> $ret)? {
                    body::<$crate::simd::Fused>($($arg),*)
                }
                /// # Safety
                /// The CPU must support AVX2 and FMA.
                #[target_feature(enable = "avx2,fma")]
                unsafe fn avx2($($arg: $ty),*) $(-> $ret)? {
                    body::<$crate::simd::Fused>($($arg),*)
                }
                match $crate::simd::simd() {
                    // SAFETY: `simd` detected these features on the running CPU, the only
                    // requirement of `avx512` / `avx2`; the body itself is safe code.
                    $crate::simd::Simd::Avx512 => return unsafe { avx512($($arg),*) },
                    $crate::simd::Simd::Avx2 => return unsafe { avx2($($arg),*) },
                    $crate::simd::Simd::Baseline => {}
                }
            }
            body::<$crate::simd::Unfused>($($arg),*)
        }
    };
}

/// Lanes of the hand-unrolled reductions: one AVX-512 register of f32.
pub(crate) const LANES: usize = 16;

/// `exp(x)` for f32: range reduction by ln 2 (Cody–Waite, two constants), then
/// `eʳ ≈ 1 + r + r²·q(r)` on |r| ≤ ln 2 / 2 with a cubic `q` fitted for minimax relative error
/// (degree 5 in all, two terms fewer than Cephes `expf`'s, as accurate: relative error ≤ 2e-7 over the
/// normal range). `x ≤ −88` (including −∞) gives exactly 0: there n = −127, whose 2ⁿ built below has
/// no bits set. Branch-free, so loops over it vectorise.
#[inline(always)]
pub(crate) fn exp<F: MulAdd>(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    // Adding and subtracting 1.5·2²³ rounds to the nearest integer (|v| < 2²²).
    const ROUND: f32 = 12_582_912.0;
    let xc = x.clamp(-88.0, 88.3);
    let n = F::mul_add(xc, LOG2E, ROUND) - ROUND;
    let r = F::mul_add(n, -LN2_LO, F::mul_add(n, -LN2_HI, xc));
    let mut q = 8.316_658e-3;
    q = F::mul_add(q, r, 4.189_104_6e-2);
    q = F::mul_add(q, r, 0.166_670_72);
    q = F::mul_add(q, r, 0.499_992_22);
    let y = F::mul_add(q, r * r, r) + 1.0;
    // 2ⁿ without a float → int conversion (Rust's saturating `as` does not vectorise): n + 127 ∈
    // [0, 254] lands in the low mantissa bits of n + 127 + 2²³; shifting them into the exponent field
    // drops the rest (n + 127 = 0 leaves no bit: 2ⁿ = 0).
    let two_n = f32::from_bits((n + (127.0 + 8_388_608.0)).to_bits() << 23);
    y * two_n
}
pub(crate) use simd_dispatch;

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
        assert!(worst < 3e-7, "max relative error {worst}");
        for x in [f32::NEG_INFINITY, -100.0, -88.0] {
            assert_eq!(exp::<Unfused>(x), 0.0);
            assert_eq!(exp::<Fused>(x), 0.0);
        }
        // Just above the cut-off the result is still the (tiny, normal) true value.
        let tiny = exp::<Fused>(-87.3);
        assert!((tiny / (-87.3f64).exp() as f32 - 1.0).abs() < 1e-5, "exp(-87.3) = {tiny}");
        assert!(exp::<Fused>(f32::NAN).is_nan());
    }
}

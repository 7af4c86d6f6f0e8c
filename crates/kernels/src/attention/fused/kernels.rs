//! Building blocks of the fused attention kernel: the element-wise row loops (max, exp, sum) written
//! so that LLVM vectorises them, compiled per instruction set ([`crate::simd`]). The tile products
//! are [`crate::matmul`]'s.

use crate::simd::{exp, simd_dispatch, LANES};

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
}

//! f32 tile products through the `gemm` crate (run-time dispatched AVX-512 / AVX2 / scalar kernels).

use super::view::{check_product, Mat, MatMut};

/// `dst ← [dst +] alpha · a · b`: `a` is `[m, k]`, `b` is `[k, n]`, `dst` is `[m, n]`
/// (`accumulate` keeps the old `dst`, otherwise it is overwritten). Single-threaded: the kernel
/// parallelises over tiles.
///
/// # Panics
/// On mismatched sizes or views reaching outside their slices (internal invariants of the kernel).
pub(crate) fn matmul(dst: MatMut, a: Mat, b: Mat, alpha: f32, accumulate: bool) {
    check_product(&dst, &a, &b);
    let (m, n, k) = (dst.rows, dst.cols, a.cols);
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            for r in 0..m {
                dst.data[dst.offset + r * dst.rs..][..n].fill(0.0);
            }
        }
        return;
    }
    // SAFETY: `check_product` guarantees that every element `gemm` reads (`a`, `b`) or writes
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

#[cfg(test)]
mod tests {
    use super::*;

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

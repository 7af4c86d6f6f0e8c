//! f32 products through the `gemm` crate (run-time dispatched AVX-512 / AVX2 / scalar kernels):
//! tiles on the calling thread ([`matmul`]), and whole products split over rayon's pool
//! ([`par_matmul`]).

use std::mem::MaybeUninit;

use rayon::prelude::*;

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
    // elements pairwise distinct.
    unsafe { gemm_raw(dst.data.as_mut_ptr().add(dst.offset), dst.rs, a, b, alpha, accumulate, gemm::Parallelism::None) }
}

/// `dst ← [dst +] alpha · a · b` by one gemm call, `dst` row-major with row stride
/// `rs` (`[a.rows, b.cols]`). (`gemm` computes `dst := α·dst + β·lhs·rhs`; with `read_dst = false`
/// the old `dst` is never read, so it may be uninitialised, and k = 0 stores zeros.)
///
/// # Safety
/// Every element of `a` and `b` lies inside its slice; `dst` is valid for writes (and reads, with
/// `accumulate`) of the `[a.rows, b.cols]` elements at row stride `rs ≥ b.cols`, which no one else
/// reads or writes meanwhile and which do not overlap `a` or `b`.
unsafe fn gemm_raw(
    dst: *mut f32,
    rs: usize,
    a: Mat,
    b: Mat,
    alpha: f32,
    accumulate: bool,
    parallelism: gemm::Parallelism,
) {
    gemm::gemm(
        a.rows,
        b.cols,
        a.cols,
        dst,
        1,
        rs as isize,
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
        parallelism,
    );
}

/// Below this many multiply-adds a product runs on the calling thread (gemm's own threshold).
const SPLIT_WORK: usize = gemm::DEFAULT_THREADING_THRESHOLD;
/// A long reduction is cut into about this many blocks (fewer where they would be too small or too
/// large), whatever the number of threads: several per thread, so that work stealing evens out a
/// core that another process slows.
const BLOCKS: usize = 8;
/// Block sizes are a multiple of these (whole micro-kernel rows and columns of gemm's AVX2 and
/// AVX-512 kernels), and at most [`MAX_BLOCK`].
const ROW_ALIGN: usize = 32;
const COL_ALIGN: usize = 48;
const MAX_BLOCK: usize = 512;

/// `dst ← a · b` into a row-major, contiguous `[a.rows, b.cols]` destination, in parallel.
///
/// A product with many rows (a forward `x·Wᵀ`, `dx = dy·W`) is one gemm call with gemm's own
/// threading, which packs B once for all threads. A long reduction (`k` at least `m` and `n`: a
/// weight gradient `dyᵀ·x`, summed over every token of the batch) is cut into blocks of `dst`'s rows
/// (or of its columns, when it has more columns than rows: a layer that narrows, whose row blocks
/// would each pack all of `x`), each block one single-threaded gemm call on a rayon task, with no
/// barrier between tasks: there gemm's own threading, which meets all threads at a barrier after
/// every block of B it packs, ran up to 1.4× slower (the 128 → 128 layers, and 600 rows) on a
/// 2-core AMD EPYC (docs/performance.md). The blocks depend on the shape only, and gemm's
/// threading splits rows without changing any sum, so the result is the same to the bit on any
/// number of threads.
///
/// # Panics
/// On mismatched sizes or operand views reaching outside their slices.
pub(crate) fn par_matmul(dst: &mut [MaybeUninit<f32>], a: Mat, b: Mat) {
    let (m, n, k) = (a.rows, b.cols, a.cols);
    assert!(a.cols == b.rows && dst.len() == m * n, "matmul: {} values ← [{m}, {k}] · [{}, {n}]", dst.len(), b.rows);
    assert!(a.in_bounds() && b.in_bounds(), "matmul: an operand view out of bounds");
    if m == 0 || n == 0 {
        return;
    }
    let dst = SharedDst(dst.as_mut_ptr().cast::<f32>());
    let by_rows = m >= n;
    let (len, align) = if by_rows { (m, ROW_ALIGN) } else { (n, COL_ALIGN) };
    let block = len.div_ceil(BLOCKS).next_multiple_of(align).min(MAX_BLOCK);
    if k < m.max(n) || block >= len || m * n * k < SPLIT_WORK {
        let threads = rayon::current_num_threads();
        let parallelism = if threads > 1 { gemm::Parallelism::Rayon(threads) } else { gemm::Parallelism::None };
        // SAFETY: `a`, `b` are in bounds (asserted); `dst` is the caller's exclusive `[m, n]`.
        return unsafe { gemm_raw(dst.at(0), n, a, b, 1.0, false, parallelism) };
    }
    (0..len.div_ceil(block)).into_par_iter().for_each(|t| {
        let (lo, hi) = (t * block, ((t + 1) * block).min(len));
        let one = gemm::Parallelism::None;
        // SAFETY: the blocks are in bounds and each task writes only its own rows `lo..hi` (or
        // columns `lo..hi`) of the caller's exclusive `dst`, so no two tasks write one element.
        unsafe {
            if by_rows {
                let a = Mat { offset: a.offset + lo * a.rs, rows: hi - lo, ..a };
                gemm_raw(dst.at(lo * n), n, a, b, 1.0, false, one)
            } else {
                let b = Mat { offset: b.offset + lo * b.cs, cols: hi - lo, ..b };
                gemm_raw(dst.at(lo), n, a, b, 1.0, false, one)
            }
        }
    });
}

/// A destination whose disjoint blocks rayon tasks write.
#[derive(Clone, Copy)]
struct SharedDst(*mut f32);
// SAFETY: only sent to the tasks of `par_matmul`, which write disjoint elements through it.
unsafe impl Send for SharedDst {}
unsafe impl Sync for SharedDst {}

impl SharedDst {
    /// The element `offset` places on. (A method, so that closures capture the whole `Send`
    /// wrapper rather than its raw pointer.)
    ///
    /// # Safety
    /// `offset` lies inside the destination.
    unsafe fn at(self, offset: usize) -> *mut f32 {
        self.0.add(offset)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `a · b` by a triple loop in f64.
    fn oracle(a: Mat, b: Mat) -> Vec<f64> {
        let mut out = vec![0.0; a.rows * b.cols];
        for i in 0..a.rows {
            for j in 0..b.cols {
                out[i * b.cols + j] = (0..a.cols)
                    .map(|q| {
                        a.data[a.offset + i * a.rs + q * a.cs] as f64 * b.data[b.offset + q * b.rs + j * b.cs] as f64
                    })
                    .sum();
            }
        }
        out
    }

    fn values(len: usize, seed: u64) -> Vec<f32> {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        (0..len)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
            })
            .collect()
    }

    /// Split and unsplit shapes (many rows, one block, ragged last blocks of rows and of columns, a
    /// transposed left operand as a weight gradient has it, k = 0) against the oracle, on pools of
    /// 1 and 3 threads, which agree to the bit.
    #[test]
    fn par_matmul_matches_the_oracle_on_any_thread_count() {
        let on = |threads: usize, a: Mat, b: Mat| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let mut out = vec![MaybeUninit::new(f32::NAN); a.rows * b.cols];
            pool.install(|| par_matmul(&mut out, a, b));
            out.into_iter().map(|x| unsafe { x.assume_init() }).collect::<Vec<f32>>()
        };
        for (m, k, n, transposed) in [
            (0, 5, 3, false),
            (1, 5, 3, false),
            (37, 64, 19, false),
            (301, 96, 40, false),
            (700, 128, 130, false),
            (96, 555, 64, true),
            (40, 700, 300, true),
            (1000, 64, 48, false),
            (200, 0, 7, false),
        ] {
            let av = values(m * k, 1);
            let bv = values(k * n, 2);
            let a = if transposed {
                Mat { data: &av, offset: 0, rows: m, cols: k, rs: 1, cs: m } // column-major [m, k]
            } else {
                Mat { data: &av, offset: 0, rows: m, cols: k, rs: k, cs: 1 }
            };
            let b = Mat { data: &bv, offset: 0, rows: k, cols: n, rs: n, cs: 1 };
            let got = on(3, a, b);
            for (i, (g, w)) in got.iter().zip(oracle(a, b)).enumerate() {
                assert!((*g as f64 - w).abs() <= 1e-4 * (1.0 + w.abs()), "[{m}, {k}] · [{k}, {n}] at {i}: {g} vs {w}");
            }
            let one = on(1, a, b);
            assert!(
                got.iter().zip(&one).all(|(x, y)| x.to_bits() == y.to_bits()),
                "[{m}, {k}] · [{k}, {n}]: 3 threads ≠ 1"
            );
        }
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

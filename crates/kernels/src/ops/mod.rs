//! Fused CPU kernels with their own backward passes, for the element-wise chains that dominate a
//! candle training step on CPU (each candle op allocates, launches and, in backward, accumulates a
//! gradient of its own), and the optimiser's update in place. Each op falls back to the equivalent
//! composite of candle ops on other devices and dtypes, which also serves as its test oracle.

pub mod adamw;
pub mod bias;
pub mod rms_norm;
pub mod rope;
pub mod swiglu;

use std::mem::MaybeUninit;

use candle_core::{CpuStorage, DType, Device, Layout, Tensor};
use rayon::prelude::*;

/// Whether the fused CPU kernels apply to `x` (f32, contiguous, on the CPU).
fn fused_applies(x: &Tensor) -> bool {
    matches!(x.device(), Device::Cpu) && x.dtype() == DType::F32 && x.is_contiguous()
}

/// Values per parallel task for `len` values in rows of `n` (whole rows, about 32k values), or an
/// error naming `op` when `len` is not a whole number of rows.
fn row_chunk(op: &str, len: usize, n: usize) -> candle_core::Result<usize> {
    if n == 0 || !len.is_multiple_of(n) {
        candle_core::bail!("{op}: {len} values are not rows of {n}");
    }
    Ok(rows_per_task(n) * n)
}

/// Rows per parallel task for `n` rows of `d` values: about 32k values a task.
fn rows_per_task(d: usize) -> usize {
    (32_768 / d.max(1)).max(1)
}

/// The f32 values of a contiguous CPU storage, or an error naming the op.
fn contiguous_f32<'a>(s: &'a CpuStorage, l: &Layout) -> candle_core::Result<&'a [f32]> {
    let data = s.as_slice::<f32>()?;
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&data[a..b]),
        None => candle_core::bail!("fused op: input must be contiguous"),
    }
}

/// A vector of `len` f32 filled in parallel without a zeroing pass first (a kernel's output is
/// written once, so zeroing it would be a wasted serial pass over its memory): `fill(start, out)`
/// gets the chunks of `chunk` values in turn, `out` being the values `start..start + out.len()`,
/// and must write every element of `out`.
fn uninit_f32(len: usize, chunk: usize, fill: impl Fn(usize, &mut [MaybeUninit<f32>]) + Sync) -> Vec<f32> {
    let chunk = chunk.max(1);
    let mut v = Vec::with_capacity(len);
    v.spare_capacity_mut()[..len].par_chunks_mut(chunk).enumerate().for_each(|(c, out)| fill(c * chunk, out));
    // SAFETY: `fill` has written all `len` values (its contract); f32 has no drop glue.
    unsafe { v.set_len(len) };
    v
}

/// Σ of per-block partial sums `[n]` over the blocks of `chunk` values of a `len`-value input, in
/// parallel: `add(start, end, acc)` adds the rows of values `start..end` into `acc` (a gain's or a
/// bias's gradient, summed over rows).
fn par_block_sums(len: usize, chunk: usize, n: usize, add: impl Fn(usize, usize, &mut [f32]) + Sync) -> Vec<f32> {
    let chunk = chunk.max(1);
    (0..len.div_ceil(chunk))
        .into_par_iter()
        .map(|c| {
            let mut acc = vec![0f32; n];
            add(c * chunk, ((c + 1) * chunk).min(len), &mut acc);
            acc
        })
        .reduce(
            || vec![0f32; n],
            |mut a, b| {
                a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
                a
            },
        )
}

//! Attention from candle ops: the reference implementation and the non-CPU path.

use candle_core::{DType, Result, Tensor, D};

use super::{check_inputs, AttnSpec, Dims, Window};

/// Query rows per chunk of a windowed [`plain_attention`]: each chunk materialises only the scores of
/// its rows against the keys its window reaches, so memory grows as S · window, not S².
const CHUNK_ROWS: usize = 1024;

/// Attention from plain candle ops: `softmax(Q Kᵀ · scale + bias) ⊙ visible · V`.
///
/// `q`: `[B, H, Sq, D]`, `k`, `v`: `[B, H, Sk, D]` → `[B, H, Sq, D]`. Without a window the whole
/// `[B, H, Sq, Sk]` score tensor is materialised; with one, queries are taken in chunks of
/// [`CHUNK_ROWS`] rows, each against the span of keys its window reaches, so memory stays
/// O(Sq · window) (the path CUDA runs). Any device and float dtype; differentiable through candle's
/// autograd.
///
/// Invisible keys get a large negative finite bias (not −∞, so a row without visible keys stays
/// finite), and the probabilities are multiplied by the 0/1 visibility afterwards: that zeroes the
/// rows without visible keys, and is a no-op elsewhere because `exp(−big) = 0` exactly.
pub fn plain_attention(q: &Tensor, k: &Tensor, v: &Tensor, spec: &AttnSpec) -> Result<Tensor> {
    chunked_attention(q, k, v, spec, CHUNK_ROWS)
}

/// [`plain_attention`] with `rows` query rows per chunk (windowed attention only).
fn chunked_attention(q: &Tensor, k: &Tensor, v: &Tensor, spec: &AttnSpec, rows: usize) -> Result<Tensor> {
    let dims = check_inputs(q, k, v, spec)?;
    let Some(window) = spec.window.filter(|_| dims.sq > rows) else {
        return dense(q, k, v, spec, &dims, (0, 0));
    };
    // Whole faces per chunk, so a chunk's window span is one contiguous key range.
    let rows = (rows / window.q_per_face).max(1) * window.q_per_face;
    let mut outs = Vec::with_capacity(dims.sq.div_ceil(rows));
    for r0 in (0..dims.sq).step_by(rows) {
        let r1 = (r0 + rows).min(dims.sq);
        // Window ranges are monotone in the row: the chunk's keys are spanned by its first and last row.
        let (lo, hi) = (window.key_range(r0, dims.sk).0, window.key_range(r1 - 1, dims.sk).1);
        let qc = q.narrow(2, r0, r1 - r0)?;
        if lo >= hi {
            outs.push(qc.zeros_like()?);
            continue;
        }
        let mask = match spec.key_mask {
            Some(m) => Some(m.narrow(1, lo, hi - lo)?.contiguous()?),
            None => None,
        };
        let (kc, vc) = (k.narrow(2, lo, hi - lo)?, v.narrow(2, lo, hi - lo)?);
        let chunk_spec = AttnSpec { key_mask: mask.as_ref(), ..*spec };
        let chunk_dims = Dims { sq: r1 - r0, sk: hi - lo, ..dims };
        outs.push(dense(&qc, &kc, &vc, &chunk_spec, &chunk_dims, (r0, lo))?);
    }
    Tensor::cat(&outs, 2)
}

/// The materialised attention of queries `q` (global rows from `offset.0`) over keys `k`, `v`
/// (global positions from `offset.1`, which the window is measured in).
fn dense(q: &Tensor, k: &Tensor, v: &Tensor, spec: &AttnSpec, dims: &Dims, offset: (usize, usize)) -> Result<Tensor> {
    // candle's matmul wants (batch-)contiguous operands; `contiguous` is free when they already are.
    let scores = (q.contiguous()?.matmul(&k.contiguous()?.t()?)? * spec.scale)?; // [B, H, Sq, Sk]
    let probs = match visibility(dims, spec, q, offset)? {
        None => candle_nn::ops::softmax(&scores, D::Minus1)?,
        Some(visible) => {
            // visible: [B or 1, 1, Sq or 1, Sk], 1 = visible, 0 = not.
            let big = if q.dtype() == DType::F16 { 3.0e4 } else { 1.0e9 };
            let bias = visible.affine(big, -big)?; // 0 where visible, −big elsewhere
            let probs = candle_nn::ops::softmax(&scores.broadcast_add(&bias)?, D::Minus1)?;
            probs.broadcast_mul(&visible)? // [B, H, Sq, Sk]
        }
    };
    probs.matmul(&v.contiguous()?) // [B, H, Sq, D]
}

/// The 0/1 key visibility in the dtype of `like`: `[B, 1, 1, Sk]` (key mask only),
/// `[1, 1, Sq, Sk]` (window only), `[B, 1, Sq, Sk]` (both) or `None` (everything visible).
fn visibility(dims: &Dims, spec: &AttnSpec, like: &Tensor, offset: (usize, usize)) -> Result<Option<Tensor>> {
    let Dims { b, sq, sk, .. } = *dims;
    let keys = match spec.key_mask {
        Some(mask) => Some(mask.ne(0u8)?.to_dtype(like.dtype())?.reshape((b, 1, 1, sk))?), // [B, 1, 1, Sk]
        None => None,
    };
    let band = match spec.window {
        Some(window) => Some(band_mask(window, (sq, sk), offset, like)?), // [1, 1, Sq, Sk]
        None => None,
    };
    Ok(match (keys, band) {
        (Some(keys), Some(band)) => Some(keys.broadcast_mul(&band)?), // [B, 1, Sq, Sk]
        (keys, band) => keys.or(band),
    })
}

/// The window as an explicit `[1, 1, Sq, Sk]` 0/1 band for query rows `q0..q0 + Sq` and key
/// positions `k0..k0 + Sk` (global indices, in which the window is measured).
fn band_mask(window: Window, (sq, sk): (usize, usize), (q0, k0): (usize, usize), like: &Tensor) -> Result<Tensor> {
    let mut band = vec![0u8; sq * sk]; // [Sq, Sk]
    for (i, row) in band.chunks_exact_mut(sk).enumerate().take(sq) {
        let (lo, hi) = window.key_range(q0 + i, usize::MAX);
        let (lo, hi) = (lo.saturating_sub(k0).min(sk), hi.saturating_sub(k0).min(sk));
        if lo < hi {
            row[lo..hi].fill(1);
        }
    }
    Tensor::from_vec(band, (1, 1, sq, sk), like.device())?.to_dtype(like.dtype())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attention::tests::tensor;

    /// Chunked windowed attention equals the materialised one, values and gradients, with padding,
    /// across token/vertex levels and causal windows.
    #[test]
    fn chunks_equal_the_whole() {
        let mask = Tensor::from_vec(
            (0..2 * 90).map(|i| u8::from(i % 90 < 70)).collect::<Vec<u8>>(),
            (2, 90),
            &candle_core::Device::Cpu,
        )
        .unwrap();
        for (window, sq, sk) in
            [(Window::new(1, 9, 9), 90, 90), (Window::new(2, 9, 3), 90, 30), (Window::causal(usize::MAX), 90, 90)]
        {
            let q = candle_core::Var::from_tensor(&tensor(&[2, 2, sq, 16], 1)).unwrap();
            let k = candle_core::Var::from_tensor(&tensor(&[2, 2, sk, 16], 2)).unwrap();
            let v = tensor(&[2, 2, sk, 16], 3);
            let m = (sk == 90).then(|| mask.clone());
            let spec = AttnSpec::new(16).with_window(Some(window)).with_key_mask(m.as_ref());
            let whole = chunked_attention(&q, &k, &v, &spec, usize::MAX).unwrap();
            let parts = chunked_attention(&q, &k, &v, &spec, 20).unwrap();
            assert!(crate::testing::max_abs_diff(&whole, &parts) < 1e-5, "{window:?}");
            let gw = whole.sqr().unwrap().sum_all().unwrap().backward().unwrap();
            let gp = parts.sqr().unwrap().sum_all().unwrap().backward().unwrap();
            for x in [&q, &k] {
                let d = crate::testing::max_abs_diff(gw.get(x).unwrap(), gp.get(x).unwrap());
                assert!(d < 1e-4, "{window:?}: gradient differs by {d}");
            }
        }
    }
}

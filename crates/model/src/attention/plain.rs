//! Attention from candle ops: the reference implementation and the non-CPU path.

use candle_core::{DType, Result, Tensor, D};

use super::{check_inputs, AttnSpec, Dims, Window};

/// Attention from plain candle ops: `softmax(Q Kᵀ · scale + bias) ⊙ visible · V`.
///
/// `q`: `[B, H, Sq, D]`, `k`, `v`: `[B, H, Sk, D]` → `[B, H, Sq, D]`. Materialises the
/// `[B, H, Sq, Sk]` scores, so memory grows as Sq · Sk even with a window (the window is an explicit
/// band mask here). Any device and float dtype; differentiable through candle's autograd.
///
/// Invisible keys get a large negative finite bias (not −∞, so a row without visible keys stays
/// finite), and the probabilities are multiplied by the 0/1 visibility afterwards: that zeroes the
/// rows without visible keys, and is a no-op elsewhere because `exp(−big) = 0` exactly.
pub fn plain_attention(q: &Tensor, k: &Tensor, v: &Tensor, spec: &AttnSpec) -> Result<Tensor> {
    let dims = check_inputs(q, k, v, spec)?;
    // candle's matmul wants (batch-)contiguous operands; `contiguous` is free when they already are.
    let scores = (q.contiguous()?.matmul(&k.contiguous()?.t()?)? * spec.scale)?; // [B, H, Sq, Sk]
    let probs = match visibility(&dims, spec, q)? {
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
fn visibility(dims: &Dims, spec: &AttnSpec, like: &Tensor) -> Result<Option<Tensor>> {
    let Dims { b, sq, sk, .. } = *dims;
    let keys = match spec.key_mask {
        Some(mask) => Some(mask.ne(0u8)?.to_dtype(like.dtype())?.reshape((b, 1, 1, sk))?), // [B, 1, 1, Sk]
        None => None,
    };
    let band = match spec.window {
        Some(window) => Some(band_mask(window, sq, sk, like)?), // [1, 1, Sq, Sk]
        None => None,
    };
    Ok(match (keys, band) {
        (Some(keys), Some(band)) => Some(keys.broadcast_mul(&band)?), // [B, 1, Sq, Sk]
        (keys, band) => keys.or(band),
    })
}

/// The window as an explicit `[1, 1, Sq, Sk]` 0/1 band.
fn band_mask(window: Window, sq: usize, sk: usize, like: &Tensor) -> Result<Tensor> {
    let mut band = vec![0u8; sq * sk]; // [Sq, Sk]
    for (i, row) in band.chunks_exact_mut(sk).enumerate().take(sq) {
        let (lo, hi) = window.key_range(i, sk);
        if lo < hi {
            row[lo..hi].fill(1);
        }
    }
    Tensor::from_vec(band, (1, 1, sq, sk), like.device())?.to_dtype(like.dtype())
}

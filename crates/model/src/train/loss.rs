//! What a training step reports, and the loss both networks train with: a cross-entropy over the
//! positions a weight selects (L_mask and L_uniform of Algorithm 1, the AR baseline's next-token CE).

use candle_core::{DType, Tensor, D};
use serde::Serialize;

use crate::error::Result;

/// The losses of one step, each logged on its own.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct StepLosses {
    /// The optimised sum (L_mask + L_uniform + L_φ + λ·L_conn for TSSR; the CE for the AR baseline).
    pub total: f64,
    /// L_mask, the sculptor's CE on masked tokens (the next-token CE for the AR baseline).
    pub mask: f64,
    /// L_uniform, the refiner's CE on every real token.
    pub uniform: f64,
    /// L_φ, the classifier's BCE.
    pub phi: f64,
    /// L_connection.
    pub connection: f64,
    /// Share of masked tokens the sculptor's argmax gets right.
    pub masked_accuracy: f64,
    /// Share of real tokens the refiner's argmax gets right.
    pub refined_accuracy: f64,
    /// Global gradient norm before clipping.
    pub grad_norm: f64,
    /// The step's learning rate.
    pub lr: f64,
    /// Real tokens in the batch.
    pub tokens: usize,
}

/// Validation on held-out shapes: the sculptor's masked-token CE and accuracy at fixed t (TSSR), or
/// the next-token CE and accuracy (the AR baseline).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Validation {
    /// The CE over the scored tokens.
    pub mask_loss: f64,
    /// Share of the scored tokens whose argmax is right.
    pub masked_accuracy: f64,
}

/// Σ w·CE(logits, target) / Σ w. logits `[N, V]`, target `[N]` u32 (clamped into range where w = 0),
/// weight `[N]` f32. Used for L_mask (w = masked) and L_uniform (w = real).
pub fn weighted_cross_entropy(logits: &Tensor, target: &Tensor, weight: &Tensor) -> Result<Tensor> {
    let lp = candle_nn::ops::log_softmax(logits, D::Minus1)?; // [N, V]
    let picked = lp.gather(&target.unsqueeze(1)?, 1)?.squeeze(1)?; // [N]
    let denom = weight.sum_all()?.to_scalar::<f32>()?.max(1.0) as f64;
    Ok(((picked * weight)?.sum_all()?.neg()? / denom)?)
}

/// A `[N]` f32 tensor from booleans.
pub fn mask_f32(mask: &[bool], device: &candle_core::Device) -> Result<Tensor> {
    let v: Vec<f32> = mask.iter().map(|&b| b as u8 as f32).collect();
    Ok(Tensor::from_vec(v, mask.len(), device)?.to_dtype(DType::F32)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn cross_entropy_matches_hand_computation() {
        let d = Device::Cpu;
        let logits = Tensor::new(&[[0f32, 1., 2.], [1., 1., 1.]], &d).unwrap();
        let target = Tensor::new(&[2u32, 0], &d).unwrap();
        let w = Tensor::new(&[1f32, 0.], &d).unwrap();
        let got: f32 = weighted_cross_entropy(&logits, &target, &w).unwrap().to_scalar().unwrap();
        let want = -(2f32 - (1f32 + 1f32.exp() + 2f32.exp()).ln());
        assert!((got - want).abs() < 1e-6);
    }
}

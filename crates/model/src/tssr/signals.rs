//! Absolute position signals (tssr's addition, not the paper's: [`Config::position_signals`]).
//!
//! From 9N [MASK] every token embedding is the same vector, so every attention output is the same
//! too (a convex combination of equal values), whatever RoPE does to queries and keys: all faces get
//! identical logits, and a token cannot even tell whether it is a z or an x coordinate. These
//! signals give each token what the sorted sequence implies about it:
//! - where its face sits in the sequence, u = (f + ½) / N (faces are sorted by their lowest vertex,
//!   so face f lies near the u-quantile of the heights), as u and sin/cos(π·2ᵏ·u), k < [`OCTAVES`];
//! - its slot within the face, i mod 9 (vertex 0..3 × coordinate z, y, x), one-hot;
//! - the face count N itself, as ln N / ln 1000 and √(N / 1000).
//!
//! A bias-free linear layer, zero-initialised, maps them to d and adds them to the token embedding:
//! a network built with them computes exactly what it computed without them until training moves
//! that layer, so an older checkpoint can be fine-tuned with them (`tssr train --init-from`).

use candle_core::{Device, Module, Tensor};
use candle_nn::VarBuilder;
use tssr_mesh::tokenizer::TOKENS_PER_FACE;

use crate::config::Config;
use crate::error::Result;
use crate::nn::layers::Linear;

/// Frequencies of the sin/cos features of the face fraction u.
pub const OCTAVES: usize = 6;
/// Slots of a face (three vertices × z, y, x).
const SLOTS: usize = TOKENS_PER_FACE;
/// Features per token: u, 2 · OCTAVES sin/cos of u, the slot one-hot, two of N.
pub const FEATURES: usize = 1 + 2 * OCTAVES + SLOTS + 2;

/// The per-token features `[B, S, FEATURES]` of a batch whose item b has `faces[b]` real faces
/// (padding after them gets zeros); `s` is the padded length in tokens (a multiple of 9).
pub fn features(s: usize, faces: &[usize], device: &Device) -> Result<Tensor> {
    let mut out = vec![0f32; faces.len() * s * FEATURES];
    for (b, &n) in faces.iter().enumerate() {
        let n_feats = [(n.max(1) as f32).ln() / 1000f32.ln(), (n as f32 / 1000.0).sqrt()];
        for i in 0..s.min(n * SLOTS) {
            let row = &mut out[(b * s + i) * FEATURES..][..FEATURES];
            let u = ((i / SLOTS) as f32 + 0.5) / n as f32;
            row[0] = u;
            for k in 0..OCTAVES {
                let a = std::f32::consts::PI * (1 << k) as f32 * u;
                row[1 + 2 * k] = a.sin();
                row[2 + 2 * k] = a.cos();
            }
            row[1 + 2 * OCTAVES + i % SLOTS] = 1.0;
            row[FEATURES - 2..].copy_from_slice(&n_feats);
        }
    }
    Ok(Tensor::from_vec(out, (faces.len(), s, FEATURES), device)?)
}

/// The zero-initialised projection of the features to the model width.
#[derive(Clone, Debug)]
pub struct PositionSignals {
    proj: Linear,
}

impl PositionSignals {
    /// Weights under `vb` (`weight`, `[d_model, FEATURES]`, zeros).
    pub fn new(cfg: &Config, vb: VarBuilder) -> Result<PositionSignals> {
        Ok(PositionSignals { proj: Linear::zeros(FEATURES, cfg.d_model, vb)? })
    }

    /// `[B, S, d]` for features `[B, S, FEATURES]` from [`features`].
    pub fn forward(&self, features: &Tensor) -> Result<Tensor> {
        Ok(self.proj.forward(features)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn features_tell_faces_slots_and_counts_apart_and_padding_is_zero() {
        let f = features(36, &[4, 2], &Device::Cpu).unwrap();
        assert_eq!(f.dims(), &[2, 36, FEATURES]);
        let v: Vec<Vec<Vec<f32>>> = f.to_vec3().unwrap();
        // Item 0: every token's row differs from every other token's.
        for i in 0..36 {
            for j in 0..i {
                assert_ne!(v[0][i], v[0][j], "tokens {i} and {j}");
            }
        }
        // Face fraction and slot.
        assert!((v[0][9][0] - 1.5 / 4.0).abs() < 1e-6);
        assert_eq!(v[0][10][1 + 2 * OCTAVES + 1], 1.0);
        // Item 1 has 2 faces: tokens from 18 on are padding.
        assert!(v[1][18..].iter().all(|r| r.iter().all(|&x| x == 0.0)));
        assert!(v[1][17].iter().any(|&x| x != 0.0));
        // The same position in a mesh of another size reads differently (N is in it).
        assert_ne!(v[0][0], v[1][0]);
    }

    #[test]
    fn a_new_projection_adds_nothing() {
        let vm = candle_nn::VarMap::new();
        let cfg = Config::micro();
        let vb = VarBuilder::from_varmap(&vm, candle_core::DType::F32, &Device::Cpu);
        let p = PositionSignals::new(&cfg, vb).unwrap();
        let out = p.forward(&features(18, &[2], &Device::Cpu).unwrap()).unwrap();
        assert_eq!(out.dims(), &[1, 18, cfg.d_model]);
        let sum: f32 = out.abs().unwrap().sum_all().unwrap().to_scalar().unwrap();
        assert_eq!(sum, 0.0);
    }
}

//! Embeddings of the time step and of the task flag: tssr's (a sinusoid of 1000·t through an MLP, a
//! learned flag row) and the released code's (diffusers `Timesteps` sinusoids through its MLPs,
//! official-format.md §3.3).

use candle_core::{DType, Module, Tensor};
use candle_nn::VarBuilder;

use crate::error::Result;
use crate::nn::layers::Linear;

/// Sinusoidal embedding of 1000·t → Linear → SiLU → Linear (tssr's time token).
#[derive(Clone, Debug)]
pub struct TimeEmbedding {
    l1: Linear,
    l2: Linear,
    dim: usize,
}

impl TimeEmbedding {
    /// An embedding of width `dim`.
    pub fn new(dim: usize, vb: VarBuilder) -> Result<TimeEmbedding> {
        Ok(TimeEmbedding { l1: Linear::new(dim, dim, vb.pp("l1"))?, l2: Linear::new(dim, dim, vb.pp("l2"))?, dim })
    }

    /// t `[B]` in [0, 1] → `[B, dim]`.
    pub fn forward(&self, t: &Tensor) -> Result<Tensor> {
        let half = self.dim / 2;
        let f: Vec<f32> = (0..half).map(|i| (-(10_000f32).ln() * i as f32 / half as f32).exp()).collect();
        let f = Tensor::from_vec(f, (1, half), t.device())?;
        let a = (t.to_dtype(DType::F32)? * 1000.0)?.unsqueeze(1)?.broadcast_mul(&f)?; // [B, half]
        let mut e = Tensor::cat(&[a.sin()?, a.cos()?], 1)?;
        if e.dim(1)? < self.dim {
            e = e.pad_with_zeros(1, 0, self.dim - e.dim(1)?)?;
        }
        let h = candle_nn::ops::silu(&self.l1.forward(&e)?)?;
        Ok(self.l2.forward(&h)?)
    }
}

/// The diffusers `Timesteps` sinusoid with `flip_sin_to_cos = True` (official-format.md §3.3): for
/// each value v, [cos(v·w₀) … cos(v·w_{h−1}), sin(v·w₀) … sin(v·w_{h−1})] with h = n/2 and
/// w_j = exp(−ln(10000)·j / (h − shift)) in f32 (the product first, then the division); an odd n
/// gets one zero appended. `[len(values), n]` on the host.
pub fn diffusers_sinusoid(values: &[f32], n: usize, shift: f32) -> Vec<f32> {
    let half = n / 2;
    let ln = -(10_000f64.ln()) as f32;
    let w: Vec<f32> = (0..half).map(|j| (ln * j as f32 / (half as f32 - shift)).exp()).collect();
    let mut out = Vec::with_capacity(values.len() * n);
    for &v in values {
        out.extend(w.iter().map(|&wj| (v * wj).cos()));
        out.extend(w.iter().map(|&wj| (v * wj).sin()));
        if n % 2 == 1 {
            out.push(0.0);
        }
    }
    out
}

/// Width of the released flag sinusoid.
const FLAG_SINUSOID: usize = 256;

/// The released flag and time tokens (official-format.md §3.3), under the released names:
/// flag → sinusoid(256, shift 1) → `face_count_emb.value_embedder.linear_1` → SiLU → `linear_2`;
/// integer time index → sinusoid(time_freq_dim, shift 0) → `time_embedder.linear_1` → SiLU →
/// `linear_2` → `time_proj`.
#[derive(Clone, Debug)]
pub struct ReleasedEmbeddings {
    flag: [Linear; 2],
    time: [Linear; 3],
    time_freq_dim: usize,
}

impl ReleasedEmbeddings {
    /// Tokens of width `ctx_dim` from a time sinusoid of width `time_freq_dim`.
    pub fn new(ctx_dim: usize, time_freq_dim: usize, vb: VarBuilder) -> Result<ReleasedEmbeddings> {
        let fv = vb.pp("face_count_emb.value_embedder");
        let tv = vb.pp("time_embedder");
        Ok(ReleasedEmbeddings {
            flag: [
                Linear::new(FLAG_SINUSOID, ctx_dim, fv.pp("linear_1"))?,
                Linear::new(ctx_dim, ctx_dim, fv.pp("linear_2"))?,
            ],
            time: [
                Linear::new(time_freq_dim, time_freq_dim, tv.pp("linear_1"))?,
                Linear::new(time_freq_dim, time_freq_dim, tv.pp("linear_2"))?,
                Linear::new(time_freq_dim, ctx_dim, vb.pp("time_proj"))?,
            ],
            time_freq_dim,
        })
    }

    /// The flag token `[B, C]` of flag value `flag` (1 = sculptor, 0 = refiner) for a batch of `b`.
    pub fn flag(&self, flag: u32, b: usize, device: &candle_core::Device) -> Result<Tensor> {
        let e = diffusers_sinusoid(&vec![flag as f32; b], FLAG_SINUSOID, 1.0);
        let e = Tensor::from_vec(e, (b, FLAG_SINUSOID), device)?;
        let h = candle_nn::ops::silu(&self.flag[0].forward(&e)?)?;
        Ok(self.flag[1].forward(&h)?)
    }

    /// The time token `[B, C]` of t `[B]` in [0, 1]: the released network takes the integer index
    /// round(1000·t) of its 1000-step grid (the released sampler passes 0, 5, …, 995).
    pub fn time(&self, t: &Tensor) -> Result<Tensor> {
        let idx: Vec<f32> = t.to_dtype(DType::F32)?.to_vec1::<f32>()?.iter().map(|&v| (v * 1000.0).round()).collect();
        let b = idx.len();
        let e =
            Tensor::from_vec(diffusers_sinusoid(&idx, self.time_freq_dim, 0.0), (b, self.time_freq_dim), t.device())?;
        let h = candle_nn::ops::silu(&self.time[0].forward(&e)?)?;
        Ok(self.time[2].forward(&self.time[1].forward(&h)?)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diffusers_sinusoid_puts_cos_first() {
        let e = diffusers_sinusoid(&[0.0, 2.0], 4, 0.0);
        // v = 0: cos = 1, sin = 0.
        assert_eq!(&e[..4], &[1.0, 1.0, 0.0, 0.0]);
        // v = 2, w = (1, 1e-2): [cos 2, cos 0.02, sin 2, sin 0.02].
        let want = [2f32.cos(), 0.02f32.cos(), 2f32.sin(), 0.02f32.sin()];
        for (g, w) in e[4..].iter().zip(want) {
            assert!((g - w).abs() < 1e-6, "{g} vs {w}");
        }
        // Flag 0 with shift 1 is 128 ones then 128 zeros (official-format.md §3.3).
        let f = diffusers_sinusoid(&[0.0], 256, 1.0);
        assert!(f[..128].iter().all(|&x| x == 1.0) && f[128..].iter().all(|&x| x == 0.0));
        assert_eq!(diffusers_sinusoid(&[1.0], 5, 0.0).len(), 5, "odd widths get a zero");
    }
}

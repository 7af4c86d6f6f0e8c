//! tssr's point encoder (method.md §3): a Perceiver over Fourier features of the points.

use candle_core::{Module, Tensor, D};
use candle_nn::VarBuilder;

use crate::config::Config;
use crate::error::{ModelError, Result};
use crate::nn::block::{Attention, AttnOptions, Side};
use crate::nn::layers::{Linear, RmsNorm, SwiGlu};

/// A pre-norm Perceiver layer: cross-attention from the latents to the points, or self-attention.
#[derive(Clone, Debug)]
struct EncoderLayer {
    n1: RmsNorm,
    nk: Option<RmsNorm>,
    attn: Attention,
    n2: RmsNorm,
    ffn: SwiGlu,
}

impl EncoderLayer {
    fn new(cfg: &Config, cross: bool, vb: VarBuilder) -> Result<EncoderLayer> {
        let (d, eps) = (cfg.ctx_dim, cfg.norm_eps);
        Ok(EncoderLayer {
            n1: RmsNorm::new(d, eps, vb.pp("n1"))?,
            nk: if cross { Some(RmsNorm::new(d, eps, vb.pp("nk"))?) } else { None },
            attn: Attention::new(d, d, cfg.heads, AttnOptions { qk_norm: false, out_bias: false, eps }, vb.pp("attn"))?,
            n2: RmsNorm::new(d, eps, vb.pp("n2"))?,
            ffn: SwiGlu::new(d, cfg.ctx_ffn_hidden(), vb.pp("ffn"))?,
        })
    }

    fn forward(&self, x: &Tensor, points: Option<&Tensor>) -> Result<Tensor> {
        let none = Side { rope: None, mask: None };
        let h = self.n1.forward(x)?;
        let a = match (&self.nk, points) {
            (Some(nk), Some(p)) => self.attn.forward(&h, &nk.forward(p)?, none, none, None)?,
            _ => self.attn.forward(&h, &h, none, none, None)?,
        };
        let x = (x + a)?;
        Ok((&x + self.ffn.forward(&self.n2.forward(&x)?)?)?)
    }
}

/// Perceiver encoder: Fourier features of xyz (8 octaves) + normal → Linear(d_ctx); L learned
/// queries cross-attend to the points, then self-attention layers, then RMSNorm.
#[derive(Clone, Debug)]
pub struct PointEncoder {
    input: Linear,
    latents: Tensor,
    layers: Vec<EncoderLayer>,
    norm: RmsNorm,
    freqs: Tensor,
}

impl PointEncoder {
    /// The encoder `cfg` describes, its weights from `vb`.
    pub fn new(cfg: &Config, vb: VarBuilder) -> Result<PointEncoder> {
        let n_in = 3 + 3 * 2 * cfg.fourier_octaves + 3;
        let latents = vb.get_with_hints(
            (cfg.latents, cfg.ctx_dim),
            "latents",
            candle_nn::Init::Randn { mean: 0.0, stdev: 0.02 },
        )?;
        let mut layers = vec![EncoderLayer::new(cfg, true, vb.pp("layers.0"))?];
        for i in 0..cfg.encoder_layers {
            layers.push(EncoderLayer::new(cfg, false, vb.pp(format!("layers.{}", i + 1)))?);
        }
        let freqs: Vec<f32> = (0..cfg.fourier_octaves).map(|k| (2f32).powi(k as i32) * std::f32::consts::PI).collect();
        Ok(PointEncoder {
            input: Linear::new(n_in, cfg.ctx_dim, vb.pp("input"))?,
            latents,
            layers,
            norm: RmsNorm::new(cfg.ctx_dim, cfg.norm_eps, vb.pp("norm"))?,
            freqs: Tensor::from_vec(freqs, cfg.fourier_octaves, vb.device())?,
        })
    }

    /// points `[B, P, 6]` (xyz, normal) → latents `[B, L, d_ctx]`.
    pub fn forward(&self, points: &Tensor) -> Result<Tensor> {
        let (b, p, c) = points.dims3()?;
        if c != 6 {
            return Err(ModelError::Input(format!("points must be [B, P, 6] (xyz + normal), got [{b}, {p}, {c}]")));
        }
        let xyz = points.narrow(D::Minus1, 0, 3)?;
        let nrm = points.narrow(D::Minus1, 3, 3)?;
        let ang = xyz.unsqueeze(D::Minus1)?.broadcast_mul(&self.freqs)?.flatten_from(2)?; // [B, P, 3·oct]
        let feats = Tensor::cat(&[&xyz, &ang.sin()?, &ang.cos()?, &nrm], D::Minus1)?;
        let pts = self.input.forward(&feats)?; // [B, P, d_ctx]
        let (l, d) = self.latents.dims2()?;
        let mut x = self.latents.unsqueeze(0)?.broadcast_as((b, l, d))?.contiguous()?;
        x = self.layers[0].forward(&x, Some(&pts))?;
        for layer in &self.layers[1..] {
            x = layer.forward(&x, None)?;
        }
        Ok(self.norm.forward(&x)?)
    }
}

//! The context c (method.md §3): a Perceiver point encoder, a time-step embedding and a task-flag
//! embedding, concatenated into `[B, L + 2, d_ctx]` context tokens.

use candle_core::{DType, Module, Tensor, D};
use candle_nn::{Embedding, VarBuilder};

use crate::config::Config;
use crate::error::{ModelError, Result};
use crate::nn::block::{Attention, Side};
use crate::nn::layers::{Linear, RmsNorm, SwiGlu};

/// Which network the shared weights act as (the task flag).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Task {
    /// Mask noise → topology sculptor.
    Sculptor = 0,
    /// Uniform noise → shape refiner.
    Refiner = 1,
}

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
            attn: Attention::new(d, d, cfg.heads, false, eps, vb.pp("attn"))?,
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

/// Sinusoidal embedding of 1000·t → Linear → SiLU → Linear.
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

/// The context tokens: point latents, then the time token, then the flag token.
#[derive(Clone, Debug)]
pub struct Context {
    /// The Perceiver point encoder.
    pub encoder: PointEncoder,
    time: TimeEmbedding,
    flag: Embedding,
}

impl Context {
    /// The context modules `cfg` describes, their weights from `vb`.
    pub fn new(cfg: &Config, vb: VarBuilder) -> Result<Context> {
        Ok(Context {
            encoder: PointEncoder::new(cfg, vb.pp("encoder"))?,
            time: TimeEmbedding::new(cfg.ctx_dim, vb.pp("time"))?,
            flag: candle_nn::embedding(2, cfg.ctx_dim, vb.pp("flag"))?,
        })
    }

    /// latents `[B, L, d_ctx]`, t `[B]`, task → `[B, L + 2, d_ctx]`.
    pub fn tokens(&self, latents: &Tensor, t: &Tensor, task: Task) -> Result<Tensor> {
        let b = latents.dim(0)?;
        let ids = Tensor::full(task as u32, b, latents.device())?;
        let flag = self.flag.forward(&ids)?.unsqueeze(1)?; // [B, 1, d_ctx]
        let time = self.time.forward(t)?.unsqueeze(1)?; // [B, 1, d_ctx]
        Ok(Tensor::cat(&[latents, &time, &flag], 1)?)
    }
}

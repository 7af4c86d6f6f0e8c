//! The context c (method.md §3) the hourglass cross-attends to: point-cloud latents, a time token and
//! a task-flag token, `[B, L + 2, d_ctx]`. tssr's context ([`ContextKind::Tssr`]: a Perceiver,
//! [latents; time; flag]) or the released code's ([`ContextKind::Released`]: Michelangelo,
//! [latents; flag; time], official-format.md §3.3 and §4).

use candle_core::{Module, Tensor};
use candle_nn::{Embedding, VarBuilder};

use crate::config::{Config, ContextKind};
use crate::error::Result;
use crate::nn::encoder::PointEncoder;
use crate::nn::michelangelo::{Michelangelo, Posterior};
use crate::nn::timestep::{ReleasedEmbeddings, TimeEmbedding};

/// Which network the shared weights act as (the task flag).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Task {
    /// Mask noise → topology sculptor.
    Sculptor = 0,
    /// Uniform noise → shape refiner.
    Refiner = 1,
}

impl Task {
    /// The released code's flag value (`face_count_id`): 1 = sculptor, 0 = refiner (official-format.md §3.1).
    pub fn released_flag(self) -> u32 {
        match self {
            Task::Sculptor => 1,
            Task::Refiner => 0,
        }
    }
}

/// The point encoder of a context.
#[derive(Clone, Debug)]
pub enum Encoder {
    /// tssr's Perceiver.
    Perceiver(PointEncoder),
    /// The released Michelangelo autoencoder's encoder half and decoder transformer.
    Michelangelo(Box<Michelangelo>),
}

impl Encoder {
    /// points `[B, P, 6]` (xyz, normal) → latents `[B, L, d_ctx]`; for Michelangelo the posterior
    /// mean (the deterministic path).
    pub fn forward(&self, points: &Tensor) -> Result<Tensor> {
        self.latents(points, Posterior::Mean)
    }

    /// Latents with a posterior choice (Michelangelo's KL layer; the Perceiver has none and ignores it).
    pub fn latents(&self, points: &Tensor, posterior: Posterior) -> Result<Tensor> {
        match self {
            Encoder::Perceiver(e) => e.forward(points),
            Encoder::Michelangelo(m) => m.context(points, posterior),
        }
    }

    /// Width of the posterior noise ε (`[B, L, e]`) a sampled context needs, if the encoder has a KL layer.
    pub fn posterior_shape(&self) -> Option<(usize, usize)> {
        match self {
            Encoder::Perceiver(_) => None,
            Encoder::Michelangelo(m) => {
                (m.config().embed_dim > 0).then(|| (m.config().num_latents, m.config().embed_dim))
            }
        }
    }
}

/// The time and flag tokens.
#[derive(Clone, Debug)]
enum Tokens {
    Tssr { time: TimeEmbedding, flag: Embedding },
    Released(ReleasedEmbeddings),
}

/// The context modules: point encoder, time and flag embeddings.
#[derive(Clone, Debug)]
pub struct Context {
    /// The point encoder.
    pub encoder: Encoder,
    tokens: Tokens,
}

impl Context {
    /// The context modules `cfg` describes, their weights from `vb` (tssr's under `encoder`, `time`,
    /// `flag`; the released ones under `point_encoder` and their released names).
    pub fn new(cfg: &Config, vb: VarBuilder) -> Result<Context> {
        Ok(match &cfg.wiring.context {
            ContextKind::Tssr => Context {
                encoder: Encoder::Perceiver(PointEncoder::new(cfg, vb.pp("encoder"))?),
                tokens: Tokens::Tssr {
                    time: TimeEmbedding::new(cfg.ctx_dim, vb.pp("time"))?,
                    flag: candle_nn::embedding(2, cfg.ctx_dim, vb.pp("flag"))?,
                },
            },
            ContextKind::Released { encoder, time_freq_dim } => Context {
                encoder: Encoder::Michelangelo(Box::new(Michelangelo::new(encoder, vb.pp("point_encoder"))?)),
                tokens: Tokens::Released(ReleasedEmbeddings::new(cfg.ctx_dim, *time_freq_dim, vb.clone())?),
            },
        })
    }

    /// latents `[B, L, d_ctx]`, t `[B]`, task → `[B, L + 2, d_ctx]`.
    pub fn tokens(&self, latents: &Tensor, t: &Tensor, task: Task) -> Result<Tensor> {
        let b = latents.dim(0)?;
        match &self.tokens {
            Tokens::Tssr { time, flag } => {
                let ids = Tensor::full(task as u32, b, latents.device())?;
                let flag = flag.forward(&ids)?.unsqueeze(1)?; // [B, 1, d_ctx]
                let time = time.forward(t)?.unsqueeze(1)?; // [B, 1, d_ctx]
                Ok(Tensor::cat(&[latents, &time, &flag], 1)?)
            }
            Tokens::Released(e) => {
                let flag = e.flag(task.released_flag(), b, latents.device())?.unsqueeze(1)?;
                let time = e.time(t)?.unsqueeze(1)?;
                Ok(Tensor::cat(&[latents, &flag, &time], 1)?)
            }
        }
    }
}

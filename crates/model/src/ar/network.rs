//! The autoregressive baseline TSSR is compared against (the MeshAnything / BPT / DeepMesh family,
//! method.md §7): the same tokenizer with [BOS]/[EOS], a causal decoder with cross-attention to the
//! same Perceiver point encoder, trained by the same `tssr train` (`--model ar`) with next-token
//! cross-entropy, and sampled token by token with a KV cache ([`decode`]).
//!
//! Input position i holds [BOS] (i = 0) or the GT token i − 1 and predicts token i: one of the V
//! coordinate bins, or [EOS] (class V) once the mesh is complete. Positions carry 1-D RoPE and a
//! learned slot embedding of i mod 9 (which coordinate of which corner comes next), the coordinate-type
//! embedding of AR mesh models. [`crate::arch::matched_config`] sizes the decoder to the TSSR config it is
//! compared with, within 10 % of its parameters.

use candle_core::{Device, Module, Tensor};
use candle_nn::{Embedding, VarBuilder};
use tssr_mesh::tokenizer::{Vocab, TOKENS_PER_FACE};

use crate::config::{Arch, Config, RopeKind};
use crate::error::{ModelError, Result};
use crate::nn::block::{Attention, AttnOptions, Side};
use crate::nn::encoder::PointEncoder;
use crate::nn::layers::{Linear, RmsNorm, SwiGlu};
use crate::nn::rope::{Level, RopeTable};
use tssr_kernels::attention::Window;

/// Slots of the learned position-in-face embedding.
const SLOTS: usize = TOKENS_PER_FACE;

/// Pre-RMSNorm decoder block: causal self-attention, cross-attention to the point latents, SwiGLU.
#[derive(Clone, Debug)]
pub(crate) struct ArBlock {
    pub(crate) n1: RmsNorm,
    pub(crate) attn: Attention,
    pub(crate) n2: RmsNorm,
    pub(crate) cross: Attention,
    pub(crate) n3: RmsNorm,
    pub(crate) ffn: SwiGlu,
}

impl ArBlock {
    fn new(cfg: &Config, vb: VarBuilder) -> Result<ArBlock> {
        let (d, h, eps) = (cfg.d_model, cfg.heads, cfg.norm_eps);
        let opts = AttnOptions::hourglass(cfg);
        Ok(ArBlock {
            n1: RmsNorm::new(d, eps, vb.pp("n1"))?,
            attn: Attention::new(d, d, h, opts, vb.pp("attn"))?,
            n2: RmsNorm::new(d, eps, vb.pp("n2"))?,
            cross: Attention::new(d, cfg.ctx_dim, h, opts, vb.pp("cross"))?,
            n3: RmsNorm::new(d, eps, vb.pp("n3"))?,
            ffn: SwiGlu::new(d, cfg.ffn_hidden(), vb.pp("ffn"))?,
        })
    }

    /// Teacher-forced pass over a whole sequence.
    fn forward(&self, x: &Tensor, rope: &RopeTable, latents: &Tensor) -> Result<Tensor> {
        let me = Side { rope: Some(rope), mask: None };
        let none = Side { rope: None, mask: None };
        let h = self.n1.forward(x)?;
        // Causal: padding only ever follows the real tokens, so no real query sees it.
        let x = (x + self.attn.forward(&h, &h, me, me, Some(Window::causal(usize::MAX)))?)?;
        let x = (&x + self.cross.forward(&self.n2.forward(&x)?, latents, none, none, None)?)?;
        Ok((&x + self.ffn.forward(&self.n3.forward(&x)?)?)?)
    }
}

/// The causal decoder.
pub struct ArNet {
    cfg: Config,
    pub(crate) embed: Embedding,
    pub(crate) slot: Embedding,
    pub(crate) blocks: Vec<ArBlock>,
    pub(crate) norm: RmsNorm,
    pub(crate) head: Linear,
    /// The Perceiver point encoder (method.md §3).
    pub encoder: PointEncoder,
}

impl ArNet {
    /// The decoder an `Arch::Ar` config describes, its weights from `vb`.
    pub fn new(cfg: &Config, vb: VarBuilder) -> Result<ArNet> {
        cfg.validate()?;
        let Arch::Ar { layers } = cfg.arch else {
            return Err(ModelError::Config("this config builds TSSR, not the AR baseline".into()));
        };
        let d = cfg.d_model;
        Ok(ArNet {
            cfg: cfg.clone(),
            embed: candle_nn::embedding(Vocab::new(cfg.bins)?.size() as usize, d, vb.pp("embed"))?,
            slot: candle_nn::embedding(SLOTS, d, vb.pp("slot"))?,
            blocks: (0..layers).map(|i| ArBlock::new(cfg, vb.pp(format!("blocks.{i}")))).collect::<Result<_>>()?,
            norm: RmsNorm::new(d, cfg.norm_eps, vb.pp("norm"))?,
            // V coordinate classes and [EOS] (class V).
            head: Linear::new(d, cfg.bins as usize + 1, vb.pp("head"))?,
            encoder: PointEncoder::new(cfg, vb.pp("encoder"))?,
        })
    }

    /// The config it was built from.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// The device its weights are on.
    pub fn device(&self) -> &Device {
        self.embed.embeddings().device()
    }

    /// Longest input: [BOS] and 9 · max_faces tokens.
    pub fn max_len(&self) -> usize {
        TOKENS_PER_FACE * self.cfg.max_faces + 1
    }

    /// The rotary table for `len` positions (1-D over the token index).
    pub fn rope(&self, len: usize) -> Result<RopeTable> {
        RopeTable::new(RopeKind::OneD, Level::Face, len, self.cfg.head_dim(), self.cfg.rope_theta, self.device())
    }

    /// Token embedding + slot embedding of positions `first..first + S`: ids `[B, S]` → `[B, S, d]`.
    pub(crate) fn embed(&self, ids: &Tensor, first: usize) -> Result<Tensor> {
        let s = ids.dim(1)?;
        let slots: Vec<u32> = (first..first + s).map(|i| (i % SLOTS) as u32).collect();
        let slots = self.slot.forward(&Tensor::from_vec(slots, s, self.device())?)?; // [S, d]
        Ok(self.embed.forward(ids)?.broadcast_add(&slots)?)
    }

    /// Teacher-forced logits: ids `[B, S]` ([BOS] then tokens), latents `[B, L, d_ctx]` →
    /// `[B, S, V + 1]`.
    pub fn forward(&self, ids: &Tensor, latents: &Tensor) -> Result<Tensor> {
        let (_, s) = ids.dims2()?;
        if s == 0 || s > self.max_len() {
            return Err(ModelError::Input(format!("AR input of {s} tokens (1..={} allowed)", self.max_len())));
        }
        let rope = self.rope(s)?;
        let mut x = self.embed(ids, 0)?;
        for b in &self.blocks {
            x = b.forward(&x, &rope, latents)?;
        }
        Ok(self.head.forward(&self.norm.forward(&x)?)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::init::seeded;

    fn micro_ar() -> Config {
        Config { arch: Arch::Ar { layers: 2 }, max_faces: 12, ..Config::micro() }
    }

    /// A later token never changes an earlier position's logits (the decoder is causal).
    #[test]
    fn logits_are_causal() {
        let cfg = micro_ar();
        let (_, net) = seeded(&cfg, 1, &Device::Cpu, ArNet::new).unwrap();
        let pts = Tensor::randn(0f32, 1.0, (1, cfg.points, 6), &Device::Cpu).unwrap();
        let lat = net.encoder.forward(&pts).unwrap();
        let a: Vec<u32> = std::iter::once(cfg.bins + 2).chain((0..20).map(|i| i * 5 % cfg.bins)).collect();
        let mut b = a.clone();
        b[15] = (b[15] + 1) % cfg.bins;
        let run =
            |ids: &[u32]| net.forward(&Tensor::new(ids, &Device::Cpu).unwrap().unsqueeze(0).unwrap(), &lat).unwrap();
        let (la, lb) = (run(&a), run(&b));
        let d_before = crate::test_util::max_abs_diff(&la.narrow(1, 0, 15).unwrap(), &lb.narrow(1, 0, 15).unwrap());
        let d_after = crate::test_util::max_abs_diff(&la.narrow(1, 15, 6).unwrap(), &lb.narrow(1, 15, 6).unwrap());
        assert!(d_before < 1e-5, "earlier logits changed by {d_before}");
        assert!(d_after > 1e-4, "later logits must see the change");
        assert_eq!(la.dims(), &[1, 21, cfg.bins as usize + 1]);
    }
}

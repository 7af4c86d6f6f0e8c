//! Attention layers, the hourglass block and a level stack (method.md §3).

use candle_core::{Module, Tensor};
use candle_nn::VarBuilder;

use crate::config::Config;
use crate::error::Result;
use crate::nn::layers::{Linear, RmsNorm, SwiGlu};
use crate::nn::rope::RopeTable;
use tssr_kernels::attention::{attention, AttnSpec, Window};

/// One side of an attention: the sequence's rotary table and key-padding mask (`[B, S]` u8, 1 = real).
#[derive(Clone, Copy)]
pub struct Side<'a> {
    /// Rotary table of the sequence's positions (`None`: no positions).
    pub rope: Option<&'a RopeTable>,
    /// Key-padding mask (`None`: every position is real).
    pub mask: Option<&'a Tensor>,
}

/// `[B, H, S, hd]` → `[B, S, H·hd]`.
fn merge_heads(x: &Tensor) -> Result<Tensor> {
    let (b, h, s, hd) = x.dims4()?;
    Ok(x.transpose(1, 2)?.reshape((b, s, h * hd))?)
}

/// How an [`Attention`]'s projections are built.
#[derive(Clone, Copy, Debug)]
pub struct AttnOptions {
    /// Per-head RMSNorm of queries and keys (one gain of the head size, shared by the heads).
    pub qk_norm: bool,
    /// A bias on the output projection (the released network's `to_out`; tssr's has none).
    pub out_bias: bool,
    /// ε of the qk-norm.
    pub eps: f64,
}

impl AttnOptions {
    /// The options of the hourglass's attentions under `cfg` (qk-norm; the wiring's output bias).
    pub fn hourglass(cfg: &Config) -> AttnOptions {
        AttnOptions { qk_norm: true, out_bias: cfg.wiring.attention_out_bias, eps: cfg.norm_eps }
    }
}

/// Multi-head attention with optional RMS qk-norm; queries from `x`, keys and values from `mem`
/// (`mem = x` for self-attention). Rotary positions are applied after the qk-norm.
#[derive(Clone, Debug)]
pub struct Attention {
    q: Linear,
    k: Linear,
    v: Linear,
    out: Linear,
    q_norm: Option<RmsNorm>,
    k_norm: Option<RmsNorm>,
    heads: usize,
    scale: f64,
}

impl Attention {
    /// Width `d` (queries and output), memory width `d_mem`, `heads` heads.
    pub fn new(d: usize, d_mem: usize, heads: usize, opts: AttnOptions, vb: VarBuilder) -> Result<Attention> {
        let hd = d / heads;
        let (q_norm, k_norm) = if opts.qk_norm {
            (Some(RmsNorm::new(hd, opts.eps, vb.pp("q_norm"))?), Some(RmsNorm::new(hd, opts.eps, vb.pp("k_norm"))?))
        } else {
            (None, None)
        };
        Ok(Attention {
            q: Linear::no_bias(d, d, vb.pp("q"))?,
            k: Linear::no_bias(d_mem, d, vb.pp("k"))?,
            v: Linear::no_bias(d_mem, d, vb.pp("v"))?,
            out: if opts.out_bias { Linear::new(d, d, vb.pp("out"))? } else { Linear::no_bias(d, d, vb.pp("out"))? },
            q_norm,
            k_norm,
            heads,
            scale: 1.0 / (hd as f64).sqrt(),
        })
    }

    /// x `[B, Sq, d]`, mem `[B, Sk, d_mem]` → `[B, Sq, d]`.
    pub fn forward(&self, x: &Tensor, mem: &Tensor, qs: Side, ks: Side, window: Option<Window>) -> Result<Tensor> {
        let q = self.queries(x, qs.rope, 0)?;
        let (k, v) = self.keys_values(mem, ks.rope, 0)?;
        self.attend(&q, &k, &v, ks.mask, window)
    }

    /// Queries `[B, H, Sq, hd]` of `x`: projected, qk-normed, then rotated as positions
    /// `first..first + Sq` of `rope`.
    pub fn queries(&self, x: &Tensor, rope: Option<&RopeTable>, first: usize) -> Result<Tensor> {
        self.heads_of(&self.q, self.q_norm.as_ref(), x, rope, first)
    }

    /// Keys and values `[B, H, Sk, hd]` of `mem` (keys qk-normed and rotated as positions
    /// `first..first + Sk`): what a KV cache stores.
    pub fn keys_values(&self, mem: &Tensor, rope: Option<&RopeTable>, first: usize) -> Result<(Tensor, Tensor)> {
        // Separate k and v projections (not one split by `narrow`: see `SwiGlu`).
        let k = self.heads_of(&self.k, self.k_norm.as_ref(), mem, rope, first)?;
        let v = self.heads_of(&self.v, None, mem, None, 0)?;
        Ok((k, v))
    }

    /// `x` `[B, S, ·]` projected by `proj` to `[B, S, H, hd]`, normed and rotated per head in that
    /// layout (the projection's own, so nothing is copied), then viewed as `[B, H, S, hd]` (a
    /// strided view: the fused kernel reads it as it is, the plain path makes it contiguous).
    fn heads_of(
        &self,
        proj: &Linear,
        norm: Option<&RmsNorm>,
        x: &Tensor,
        rope: Option<&RopeTable>,
        first: usize,
    ) -> Result<Tensor> {
        let (b, s, _) = x.dims3()?;
        let mut t = proj.forward(x)?;
        let d = t.dim(2)?;
        t = t.reshape((b, s, self.heads, d / self.heads))?;
        if let Some(n) = norm {
            t = n.forward(&t)?;
        }
        if let Some(r) = rope {
            t = r.apply(&t, first)?;
        }
        Ok(t.transpose(1, 2)?)
    }

    /// Attention of prepared queries over prepared keys and values, heads merged and projected:
    /// `[B, Sq, d]`.
    pub fn attend(
        &self,
        q: &Tensor,
        k: &Tensor,
        v: &Tensor,
        key_mask: Option<&Tensor>,
        window: Option<Window>,
    ) -> Result<Tensor> {
        let y = attention(q, k, v, &AttnSpec { key_mask, window, scale: self.scale })?;
        Ok(self.out.forward(&merge_heads(&y)?)?)
    }
}

/// What a block attends to besides itself: the neighbouring level (level cross-attention) and the context.
pub struct Memory<'a> {
    /// The level this block's level cross-attention reads, with its positions and padding.
    pub level: Option<(&'a Tensor, Side<'a>)>,
    /// Window (in faces) of the level cross-attention, with the two sides' positions per face.
    pub level_window: Option<Window>,
    /// Point-cloud latents + time + flag tokens `[B, L + 2, d_ctx]`.
    pub context: &'a Tensor,
}

impl<'a> Memory<'a> {
    /// The neighbouring level (if any), its window and the context.
    pub fn new(level: Option<(&'a Tensor, Side<'a>)>, level_window: Option<Window>, context: &'a Tensor) -> Memory<'a> {
        Memory { level, level_window, context }
    }
}

/// Pre-RMSNorm residual block: self-attention, level cross-attention, [condition cross-attention], SwiGLU.
#[derive(Clone, Debug)]
pub struct Block {
    n1: RmsNorm,
    attn: Attention,
    level: Option<(RmsNorm, Attention)>,
    cond: Option<(RmsNorm, Attention)>,
    n4: RmsNorm,
    ffn: SwiGlu,
}

impl Block {
    /// A block of `cfg`, with condition cross-attention if `with_condition`.
    pub fn new(cfg: &Config, with_condition: bool, vb: VarBuilder) -> Result<Block> {
        let (d, h, eps) = (cfg.d_model, cfg.heads, cfg.norm_eps);
        let opts = AttnOptions::hourglass(cfg);
        let level = if cfg.level_cross_attention {
            Some((RmsNorm::new(d, eps, vb.pp("n2"))?, Attention::new(d, d, h, opts, vb.pp("level"))?))
        } else {
            None
        };
        let cond = if with_condition {
            Some((RmsNorm::new(d, eps, vb.pp("n3"))?, Attention::new(d, cfg.ctx_dim, h, opts, vb.pp("cond"))?))
        } else {
            None
        };
        Ok(Block {
            n1: RmsNorm::new(d, eps, vb.pp("n1"))?,
            attn: Attention::new(d, d, h, opts, vb.pp("attn"))?,
            level,
            cond,
            n4: RmsNorm::new(d, eps, vb.pp("n4"))?,
            ffn: SwiGlu::new(d, cfg.ffn_hidden(), vb.pp("ffn"))?,
        })
    }

    /// x `[B, S, d]` with its own positions and padding `me` and self-attention window → `[B, S, d]`.
    pub fn forward(&self, x: &Tensor, me: Side, window: Option<Window>, mem: &Memory) -> Result<Tensor> {
        // (1) bidirectional self-attention, qk-norm then multi-level RoPE
        let h = self.n1.forward(x)?;
        let mut x = (x + self.attn.forward(&h, &h, me, me, window)?)?;
        // (2) level cross-attention to the neighbouring level
        if let (Some((n, a)), Some((m, ms))) = (&self.level, mem.level) {
            x = (&x + a.forward(&n.forward(&x)?, m, me, ms, mem.level_window)?)?;
        }
        // (3) condition cross-attention: the context is a set (no positions, no padding)
        if let Some((n, a)) = &self.cond {
            let none = Side { rope: None, mask: None };
            x = (&x + a.forward(&n.forward(&x)?, mem.context, none, none, None)?)?;
        }
        // (4) SwiGLU feed-forward
        Ok((&x + self.ffn.forward(&self.n4.forward(&x)?)?)?)
    }
}

/// The blocks of one hourglass stage, ending with RMSNorm.
#[derive(Clone, Debug)]
pub struct Stack {
    blocks: Vec<Block>,
    norm: RmsNorm,
}

impl Stack {
    /// `n` blocks whose global indices start at `first` (for the condition interval).
    pub fn new(cfg: &Config, n: usize, first: usize, vb: VarBuilder) -> Result<Stack> {
        let blocks = (0..n)
            .map(|i| Block::new(cfg, cfg.has_condition(first, i), vb.pp(format!("blocks.{i}"))))
            .collect::<Result<_>>()?;
        Ok(Stack { blocks, norm: RmsNorm::new(cfg.d_model, cfg.norm_eps, vb.pp("norm"))? })
    }

    /// The blocks in order on x `[B, S, d]`, then the final RMSNorm.
    pub fn forward(&self, x: &Tensor, me: Side, window: Option<Window>, mem: &Memory) -> Result<Tensor> {
        let mut x = x.clone();
        for b in &self.blocks {
            x = b.forward(&x, me, window, mem)?;
        }
        Ok(self.norm.forward(&x)?)
    }
}

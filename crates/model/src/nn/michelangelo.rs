//! The released TSSR point encoder, `MichelangeloAutoencoder`, as the official pipeline uses it
//! (official-format.md §4): point cloud → Fourier features → Perceiver encoder (learned or FPS
//! queries) → shape latents → KL moments → posterior mean or sample → `post_kl` → the decoder
//! `transformer` → the network's context `[B, num_latents, width]`.
//!
//! Weights load under their official names (§2.2) from the `point_encoder` folder; the occupancy
//! decoder (`decoder.*`) is never read (§1.5). Whatever the dtype on disk (F32, BF16, F16), weights
//! are widened to f32 and everything is computed in f32, as the official `from_pretrained` does.
//!
//! One deviation: a cloud of more than `n_samples` points is subsampled by farthest-point sampling
//! starting at point 0, where the released code starts at a random point (§4.1, nondeterministic).

use std::path::Path;

use candle_core::{DType, Device, Module, Tensor, D};
use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};
use tssr_kernels::attention::{attention, AttnSpec};

use crate::error::{ModelError, Result};
use crate::nn::layers::Linear;

/// ε of every block LayerNorm and of `ln_post` (§4.3).
const LN_EPS: f64 = 1e-5;
/// ε of the optional per-head qk LayerNorm (§4.4).
const QK_NORM_EPS: f64 = 1e-6;
/// `logvar` is clamped to this range before use (§4.5).
const LOGVAR_RANGE: (f32, f32) = (-30.0, 11.0);

/// `point_encoder/config.json` of the released checkpoint (official-format.md §1.3), every key with
/// its official default.
///
/// Parse the official file with [`MichelangeloConfig::from_json`], which drops the diffusers
/// metadata keys (`_class_name`, `_diffusers_version`, any key starting with `_`). The derived
/// `Deserialize` is strict: an unknown key is an error that names it (the official constructor
/// swallows unknown keys in `**kwargs`; here they are refused, as they may be hyper-parameters this
/// port does not know). Serializes to the same keys, so it can be stored in checkpoint metadata.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MichelangeloConfig {
    /// Largest point count encoded as is; larger clouds are subsampled by FPS (§4.1). Default 4096.
    pub n_samples: usize,
    /// Queries are the input points at FPS indices (true) or the learned `encoder.query` (§4.3).
    pub use_downsample: bool,
    /// L: latent tokens of the context (with FPS queries, the requested count; §4.3).
    pub num_latents: usize,
    /// Channels after xyz in the input: 0 or 3 (normals) (§1.3).
    pub point_feats: usize,
    /// Whether the normals get Fourier features too (§4.3 step 1).
    pub embed_point_feats: bool,
    /// Output width of the occupancy decoder (unused by TSSR).
    pub out_dim: usize,
    /// e: width of the KL latent (`pre_kl` gives 2e moments, §4.5).
    pub embed_dim: usize,
    /// Point embedding; only `"fourier"` is supported (§4.2).
    pub embed_type: String,
    /// Kf: Fourier frequencies 2^0 … 2^(Kf−1) (§4.2).
    pub num_freqs: usize,
    /// Whether the frequencies are multiplied by π (§4.2).
    pub include_pi: bool,
    /// W: model width (768 in the 2B model, = the network's `context_dim`).
    pub width: usize,
    /// h: attention heads; the head width is c = W / h (§4.4).
    pub heads: usize,
    /// Self-attention blocks of the encoder after its cross block (§4.3 step 4).
    pub num_encoder_layers: usize,
    /// Self-attention blocks of the decoder `transformer` (§4.5).
    pub num_decoder_layers: usize,
    /// Initialisation scale of the official constructor (unused at inference).
    pub init_scale: f64,
    /// Whether `c_qkv`, `c_q` and `c_kv` have biases (§2.2).
    pub qkv_bias: bool,
    /// Whether the encoder ends with the LayerNorm `ln_post` (§4.3 step 5).
    pub use_ln_post: bool,
    /// Flash/SDPA kernel in the official code: the same maths, ignored here (§4.4).
    pub use_flash: bool,
    /// Random multi-resolution subsampling; must be false (the released code cannot run it, §1.3).
    pub use_multi_reso: bool,
    /// Resolutions of the multi-resolution mode (unused).
    pub resolutions: Option<Vec<usize>>,
    /// Probabilities of the multi-resolution mode (unused).
    pub sampling_prob: Option<Vec<f64>>,
    /// Per-head LayerNorm (ε 1e-6) of queries and keys in every encoder attention (§4.4).
    pub qk_norm: bool,
}

impl Default for MichelangeloConfig {
    /// The official constructor's defaults (§1.3).
    fn default() -> Self {
        MichelangeloConfig {
            n_samples: 4096,
            use_downsample: false,
            num_latents: 256,
            point_feats: 0,
            embed_point_feats: false,
            out_dim: 1,
            embed_dim: 64,
            embed_type: "fourier".into(),
            num_freqs: 8,
            include_pi: true,
            width: 768,
            heads: 12,
            num_encoder_layers: 8,
            num_decoder_layers: 16,
            init_scale: 0.25,
            qkv_bias: true,
            use_ln_post: false,
            use_flash: false,
            use_multi_reso: false,
            resolutions: None,
            sampling_prob: None,
            qk_norm: false,
        }
    }
}

impl MichelangeloConfig {
    /// Parses the official `point_encoder/config.json` text (§1.3): missing keys take their
    /// defaults, keys starting with `_` (diffusers metadata) are ignored, any other unknown key is
    /// an error naming it. The result is validated ([`MichelangeloConfig::validate`]).
    pub fn from_json(text: &str) -> Result<MichelangeloConfig> {
        let bad = |e: serde_json::Error| ModelError::Config(format!("point encoder config: {e}"));
        let mut map: serde_json::Map<String, serde_json::Value> = serde_json::from_str(text).map_err(bad)?;
        map.retain(|k, _| !k.starts_with('_'));
        let cfg: MichelangeloConfig = serde_json::from_value(serde_json::Value::Object(map.clone())).map_err(|e| {
            // serde names an unknown key but not the key of a mistyped value: find the culprit.
            let alone = |k: &String, v: &serde_json::Value| {
                let one = serde_json::Map::from_iter([(k.clone(), v.clone())]);
                serde_json::from_value::<MichelangeloConfig>(serde_json::Value::Object(one)).is_err()
            };
            match map.iter().find(|(k, v)| alone(k, v)) {
                Some((k, _)) => ModelError::Config(format!("point encoder config: key `{k}`: {e}")),
                None => bad(e),
            }
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks what the released code needs to run and what this port implements (§1.3, §2.2).
    pub fn validate(&self) -> Result<()> {
        let fail = |m: String| Err(ModelError::Config(format!("point encoder config: {m}")));
        if self.use_multi_reso {
            return fail(
                "use_multi_reso is true, but the released code cannot run it (its random.choice call always \
                         raises), so no working checkpoint has it on"
                    .into(),
            );
        }
        if self.embed_type != "fourier" {
            return fail(format!("embed_type {:?} is not supported (only \"fourier\")", self.embed_type));
        }
        if self.heads == 0 || self.width == 0 || !self.width.is_multiple_of(self.heads) {
            return fail(format!("width {} must be a positive multiple of heads {}", self.width, self.heads));
        }
        if self.point_feats != 0 && self.point_feats != 3 {
            return fail(format!("point_feats must be 0 (xyz only) or 3 (xyz + normals), got {}", self.point_feats));
        }
        if self.embed_point_feats && self.point_feats != 3 {
            return fail("embed_point_feats needs point_feats 3 (the Fourier embedder takes 3-vectors)".into());
        }
        if self.embed_dim == 0 {
            return fail(
                "embed_dim 0: the released decode always calls post_kl, which exists only when \
                         embed_dim > 0, so such a checkpoint cannot produce a context"
                    .into(),
            );
        }
        if self.num_latents == 0 || self.n_samples == 0 {
            return fail(format!(
                "num_latents ({}) and n_samples ({}) must be positive",
                self.num_latents, self.n_samples
            ));
        }
        Ok(())
    }

    /// E = 3·(2·Kf + 1): width of the Fourier features of a 3-vector, raw coordinates included (§2.2).
    pub fn fourier_dim(&self) -> usize {
        3 * (2 * self.num_freqs + 1)
    }

    /// P: input width of `encoder.input_proj`, E plus E (embedded normals) or `point_feats` (§2.2).
    pub fn input_dim(&self) -> usize {
        self.fourier_dim() + if self.embed_point_feats { self.fourier_dim() } else { self.point_feats }
    }

    /// 3 + `point_feats`: channels of an input point (§4.1).
    pub fn point_channels(&self) -> usize {
        3 + self.point_feats
    }
}

/// Which latent the KL layer hands to the decoder (§4.5).
#[derive(Clone, Copy, Debug)]
pub enum Posterior<'a> {
    /// The deterministic path: z = mean.
    Mean,
    /// The released pipeline's path: z = mean + exp(0.5·logvar)·ε, with ε `[B, num_latents,
    /// embed_dim]` standard normal noise supplied by the caller (seedable, testable).
    Sample(&'a Tensor),
}

/// Number of points torch_cluster's `fps` takes to keep `k` of `n` points (§4.3 step 2): the
/// official code passes `ratio = k / n`, which torch_cluster turns into a float32 tensor and
/// multiplies by the float32 point count, so this is ⌈f32(n) · f32(k / n)⌉. It is usually `k`; the
/// float32 product can round past `k`, giving `k + 1`, as in the released code.
pub fn fps_count(n: usize, k: usize) -> usize {
    if n == 0 {
        return 0;
    }
    let ratio = (k as f64 / n as f64) as f32;
    (n as f32 * ratio).ceil() as usize
}

/// Farthest-point sampling as torch_cluster's CPU `fps` with `random_start = False` (§4.3 step 2):
/// start at point 0, then repeatedly take the point with the largest squared distance to the chosen
/// set (the first index on ties), distances being float32 sums (Δx² + Δy²) + Δz². Returns `count`
/// indices (with repeats of 0 once every point is chosen, as torch_cluster does when `count` exceeds
/// the point count); empty for an empty cloud.
pub fn farthest_point_sampling(points: &[[f32; 3]], count: usize) -> Vec<usize> {
    if points.is_empty() || count == 0 {
        return Vec::new();
    }
    let sq = |a: &[f32; 3], b: &[f32; 3]| {
        let (dx, dy, dz) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
        dx * dx + dy * dy + dz * dz
    };
    let mut chosen = Vec::with_capacity(count);
    chosen.push(0);
    let mut dist: Vec<f32> = points.iter().map(|p| sq(p, &points[0])).collect();
    while chosen.len() < count {
        let mut best = 0;
        for (j, &d) in dist.iter().enumerate().skip(1) {
            if d > dist[best] {
                best = j;
            }
        }
        chosen.push(best);
        let p = points[best];
        for (d, q) in dist.iter_mut().zip(points) {
            *d = d.min(sq(q, &p));
        }
    }
    chosen
}

/// LayerNorm over the last dimension with weight and bias (`weight`, `bias`), computed in two passes
/// (mean, then the variance of the centred values) as torch does. candle-nn's fused kernel uses
/// E[x²] − E[x]², which loses precision when |mean| ≫ std.
#[derive(Clone, Debug)]
struct LayerNorm {
    weight: Tensor,
    bias: Tensor,
    eps: f64,
}

impl LayerNorm {
    fn new(size: usize, eps: f64, vb: VarBuilder) -> Result<LayerNorm> {
        let weight = vb.get_with_hints(size, "weight", candle_nn::Init::Const(1.0))?;
        let bias = vb.get_with_hints(size, "bias", candle_nn::Init::Const(0.0))?;
        Ok(LayerNorm { weight, bias, eps })
    }
}

impl Module for LayerNorm {
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let centred = x.broadcast_sub(&x.mean_keepdim(D::Minus1)?)?;
        let var = centred.sqr()?.mean_keepdim(D::Minus1)?;
        centred.broadcast_div(&(var + self.eps)?.sqrt()?)?.broadcast_mul(&self.weight)?.broadcast_add(&self.bias)
    }
}

/// `c_proj(GELU(c_fc(x)))` with the exact (erf) GELU, hidden width 4W (§4.3).
#[derive(Clone, Debug)]
struct Mlp {
    c_fc: Linear,
    c_proj: Linear,
}

impl Mlp {
    fn new(width: usize, vb: VarBuilder) -> Result<Mlp> {
        Ok(Mlp {
            c_fc: Linear::new(width, 4 * width, vb.pp("c_fc"))?,
            c_proj: Linear::new(4 * width, width, vb.pp("c_proj"))?,
        })
    }

    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        Ok(self.c_proj.forward(&self.c_fc.forward(x)?.gelu_erf()?)?)
    }
}

/// The Michelangelo attention core (§4.4): projections laid out per head, optional qk LayerNorm,
/// q and k each scaled by c^(−1/4), softmax over keys, heads merged in order.
#[derive(Clone, Debug)]
struct HeadAttention {
    heads: usize,
    /// Per-head LayerNorms of q and k (`attn.norm_q`, `attn.norm_k`) when `qk_norm`.
    qk_norm: Option<(LayerNorm, LayerNorm)>,
}

impl HeadAttention {
    fn new(cfg: &MichelangeloConfig, vb: &VarBuilder) -> Result<HeadAttention> {
        let c = cfg.width / cfg.heads;
        let qk_norm = if cfg.qk_norm {
            Some((LayerNorm::new(c, QK_NORM_EPS, vb.pp("norm_q"))?, LayerNorm::new(c, QK_NORM_EPS, vb.pp("norm_k"))?))
        } else {
            None
        };
        Ok(HeadAttention { heads: cfg.heads, qk_norm })
    }

    /// Slot `slot` of `slots` per head of `t` `[B, S, h·slots·c]` (head j owns features
    /// `[slots·c·j, slots·c·(j+1))`): `[B, S, h, c]`.
    fn slot(&self, t: &Tensor, slots: usize, slot: usize) -> Result<Tensor> {
        let (b, s, w) = t.dims3()?;
        let c = w / (self.heads * slots);
        Ok(t.reshape((b, s, self.heads, slots * c))?.narrow(D::Minus1, slot * c, c)?)
    }

    /// q `[B, Sq, h, c]`, k and v `[B, Sk, h, c]` → `[B, Sq, h·c]`.
    fn forward(&self, q: &Tensor, k: &Tensor, v: &Tensor) -> Result<Tensor> {
        let (b, sq, h, c) = q.dims4()?;
        let (q, k) = match &self.qk_norm {
            Some((nq, nk)) => (nq.forward(q)?, nk.forward(k)?),
            None => (q.clone(), k.clone()),
        };
        let scale = 1.0 / (c as f64).sqrt().sqrt();
        let q = (q * scale)?.transpose(1, 2)?;
        let k = (k * scale)?.transpose(1, 2)?;
        let v = v.transpose(1, 2)?;
        let y = attention(&q, &k, &v, &AttnSpec { key_mask: None, window: None, scale: 1.0 })?; // [B, h, Sq, c]
        Ok(y.transpose(1, 2)?.reshape((b, sq, h * c))?)
    }
}

/// `ResidualAttentionBlock`: x + c_proj(MHA(c_qkv(ln_1(x)))), then x + mlp(ln_2(x)) (§4.3 step 4).
#[derive(Clone, Debug)]
struct SelfBlock {
    ln_1: LayerNorm,
    c_qkv: Linear,
    attn: HeadAttention,
    c_proj: Linear,
    ln_2: LayerNorm,
    mlp: Mlp,
}

impl SelfBlock {
    fn new(cfg: &MichelangeloConfig, vb: VarBuilder) -> Result<SelfBlock> {
        let w = cfg.width;
        let a = vb.pp("attn");
        Ok(SelfBlock {
            ln_1: LayerNorm::new(w, LN_EPS, vb.pp("ln_1"))?,
            c_qkv: projection(w, 3 * w, cfg.qkv_bias, a.pp("c_qkv"))?,
            attn: HeadAttention::new(cfg, &a)?,
            c_proj: Linear::new(w, w, a.pp("c_proj"))?,
            ln_2: LayerNorm::new(w, LN_EPS, vb.pp("ln_2"))?,
            mlp: Mlp::new(w, vb.pp("mlp"))?,
        })
    }

    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let qkv = self.c_qkv.forward(&self.ln_1.forward(x)?)?;
        let (q, k, v) = (self.attn.slot(&qkv, 3, 0)?, self.attn.slot(&qkv, 3, 1)?, self.attn.slot(&qkv, 3, 2)?);
        let x = (x + self.c_proj.forward(&self.attn.forward(&q, &k, &v)?)?)?;
        Ok((&x + self.mlp.forward(&self.ln_2.forward(&x)?)?)?)
    }
}

/// `ResidualCrossAttentionBlock`: x = q + c_proj(MHA(c_q(ln_1(q)), c_kv(ln_2(data)))), then
/// x + mlp(ln_3(x)) (§4.3 step 3).
#[derive(Clone, Debug)]
struct CrossBlock {
    ln_1: LayerNorm,
    ln_2: LayerNorm,
    c_q: Linear,
    c_kv: Linear,
    attn: HeadAttention,
    c_proj: Linear,
    ln_3: LayerNorm,
    mlp: Mlp,
}

impl CrossBlock {
    fn new(cfg: &MichelangeloConfig, vb: VarBuilder) -> Result<CrossBlock> {
        let w = cfg.width;
        let a = vb.pp("attn");
        Ok(CrossBlock {
            ln_1: LayerNorm::new(w, LN_EPS, vb.pp("ln_1"))?,
            ln_2: LayerNorm::new(w, LN_EPS, vb.pp("ln_2"))?,
            c_q: projection(w, w, cfg.qkv_bias, a.pp("c_q"))?,
            c_kv: projection(w, 2 * w, cfg.qkv_bias, a.pp("c_kv"))?,
            attn: HeadAttention::new(cfg, &a)?,
            c_proj: Linear::new(w, w, a.pp("c_proj"))?,
            ln_3: LayerNorm::new(w, LN_EPS, vb.pp("ln_3"))?,
            mlp: Mlp::new(w, vb.pp("mlp"))?,
        })
    }

    fn forward(&self, query: &Tensor, data: &Tensor) -> Result<Tensor> {
        let q = self.c_q.forward(&self.ln_1.forward(query)?)?;
        let kv = self.c_kv.forward(&self.ln_2.forward(data)?)?;
        let q = self.attn.slot(&q, 1, 0)?;
        let (k, v) = (self.attn.slot(&kv, 2, 0)?, self.attn.slot(&kv, 2, 1)?);
        let x = (query + self.c_proj.forward(&self.attn.forward(&q, &k, &v)?)?)?;
        Ok((&x + self.mlp.forward(&self.ln_3.forward(&x)?)?)?)
    }
}

/// A q/k/v projection, with a bias only when `qkv_bias` (§2.2 "[b]").
fn projection(d_in: usize, d_out: usize, bias: bool, vb: VarBuilder) -> Result<Linear> {
    if bias {
        Linear::new(d_in, d_out, vb)
    } else {
        Linear::no_bias(d_in, d_out, vb)
    }
}

/// Rows `idx[b]` of `t[b]` for each batch item: `t` `[B, N, C]` → `[B, K, C]`.
fn gather_rows(t: &Tensor, idx: &[Vec<usize>]) -> Result<Tensor> {
    let rows = idx
        .iter()
        .enumerate()
        .map(|(b, ix)| {
            let ix: Vec<u32> = ix.iter().map(|&i| i as u32).collect();
            let n = ix.len();
            Ok(t.get(b)?.index_select(&Tensor::from_vec(ix, n, t.device())?, 0)?)
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Tensor::stack(&rows, 0)?)
}

/// FPS indices of every batch item of `xyz` `[B, N, 3]`, `count` each ([`farthest_point_sampling`]).
fn fps_indices(xyz: &Tensor, count: usize) -> Result<Vec<Vec<usize>>> {
    let clouds = xyz.to_vec3::<f32>()?;
    Ok(clouds
        .iter()
        .map(|pts| {
            let pts: Vec<[f32; 3]> = pts.iter().map(|p| [p[0], p[1], p[2]]).collect();
            farthest_point_sampling(&pts, count)
        })
        .collect())
}

/// The point encoder `MichelangeloAutoencoder` without its occupancy decoder (official-format.md §4).
#[derive(Clone, Debug)]
pub struct Michelangelo {
    cfg: MichelangeloConfig,
    /// f_k = 2^k (· π), `[Kf]` (§4.2).
    freqs: Tensor,
    input_proj: Linear,
    /// `encoder.query` `[L, W]`, absent with FPS queries.
    query: Option<Tensor>,
    cross: CrossBlock,
    encoder_blocks: Vec<SelfBlock>,
    ln_post: Option<LayerNorm>,
    pre_kl: Linear,
    post_kl: Linear,
    transformer: Vec<SelfBlock>,
}

impl Michelangelo {
    /// The encoder `cfg` describes (validated first), its weights under their official names (§2.2)
    /// from `vb` rooted at the `point_encoder` tensors; `decoder.*` is never requested (§1.5). The
    /// weights are read as f32 whatever the dtype of `vb` or on disk.
    pub fn new(cfg: &MichelangeloConfig, vb: VarBuilder) -> Result<Michelangelo> {
        cfg.validate()?;
        let vb = vb.set_dtype(DType::F32);
        let (w, e) = (cfg.width, cfg.embed_dim);
        let enc = vb.pp("encoder");
        let query = if cfg.use_downsample {
            None
        } else {
            let init = candle_nn::Init::Randn { mean: 0.0, stdev: 0.02 };
            Some(enc.get_with_hints((cfg.num_latents, w), "query", init)?)
        };
        let encoder_blocks = (0..cfg.num_encoder_layers)
            .map(|i| SelfBlock::new(cfg, enc.pp(format!("self_attn.resblocks.{i}"))))
            .collect::<Result<Vec<_>>>()?;
        let transformer = (0..cfg.num_decoder_layers)
            .map(|i| SelfBlock::new(cfg, vb.pp(format!("transformer.resblocks.{i}"))))
            .collect::<Result<Vec<_>>>()?;
        let freqs: Vec<f32> = (0..cfg.num_freqs)
            .map(|k| {
                let f = 2f32.powi(k as i32);
                if cfg.include_pi {
                    f * std::f32::consts::PI
                } else {
                    f
                }
            })
            .collect();
        Ok(Michelangelo {
            freqs: Tensor::from_vec(freqs, cfg.num_freqs, vb.device())?,
            input_proj: Linear::new(cfg.input_dim(), w, enc.pp("input_proj"))?,
            query,
            cross: CrossBlock::new(cfg, enc.pp("cross_attn"))?,
            encoder_blocks,
            ln_post: if cfg.use_ln_post { Some(LayerNorm::new(w, LN_EPS, enc.pp("ln_post"))?) } else { None },
            pre_kl: Linear::new(w, 2 * e, vb.pp("pre_kl"))?,
            post_kl: Linear::new(e, w, vb.pp("post_kl"))?,
            transformer,
            cfg: cfg.clone(),
        })
    }

    /// Loads an official `point_encoder` folder (§1.1): `config.json` ([`MichelangeloConfig::from_json`])
    /// and `diffusion_pytorch_model.safetensors` (F32, BF16 or F16 on disk, computed in f32; §1.5).
    pub fn load(dir: &Path, device: &Device) -> Result<Michelangelo> {
        let read = |name: &str| {
            let path = dir.join(name);
            std::fs::read(&path).map_err(|error| ModelError::Io { path: path.display().to_string(), error })
        };
        let cfg_path = dir.join("config.json");
        let text = String::from_utf8(read("config.json")?)
            .map_err(|e| ModelError::Config(format!("{}: {e}", cfg_path.display())))?;
        let cfg = MichelangeloConfig::from_json(&text).map_err(|e| match e {
            ModelError::Config(m) => ModelError::Config(format!("{}: {m}", cfg_path.display())),
            other => other,
        })?;
        let weights = "diffusion_pytorch_model.safetensors";
        let vb = VarBuilder::from_buffered_safetensors(read(weights)?, DType::F32, device)?;
        Michelangelo::new(&cfg, vb).map_err(|e| ModelError::Checkpoint {
            path: dir.join(weights).display().to_string(),
            problem: e.to_string(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &MichelangeloConfig {
        &self.cfg
    }

    /// The Fourier features of 3-vectors (§4.2): `x` `[…, 3]` → `[…, E]`, laid out as
    /// [x, sin(x₀f₀ … x₀f_{Kf−1}, x₁f₀ …, x₂f_{Kf−1}), cos(same order)] (coordinate-major).
    pub fn fourier(&self, x: &Tensor) -> Result<Tensor> {
        let dims = x.dims();
        if dims.last() != Some(&3) {
            return Err(ModelError::Input(format!("Fourier features need [..., 3] vectors, got {dims:?}")));
        }
        let x = x.to_dtype(DType::F32)?;
        if self.cfg.num_freqs == 0 {
            return Ok(x);
        }
        let mut shape = dims.to_vec();
        *shape.last_mut().expect("rank ≥ 1") = 3 * self.cfg.num_freqs;
        let ang = x.unsqueeze(D::Minus1)?.broadcast_mul(&self.freqs)?.reshape(shape)?;
        Ok(Tensor::cat(&[&x, &ang.sin()?, &ang.cos()?], D::Minus1)?)
    }

    /// Checks `points` `[B, N, 3 + point_feats]` and returns them as f32, subsampled to
    /// [`fps_count`]`(N, n_samples)` points by FPS from point 0 when N > `n_samples` (§4.1; the
    /// released code starts at a random point).
    fn prepare(&self, points: &Tensor) -> Result<Tensor> {
        let want = self.cfg.point_channels();
        let shape_err = || {
            let what = if want == 3 { "xyz" } else { "xyz + normals" };
            ModelError::Input(format!("points must be [B, N, {want}] ({what}), got {:?}", points.dims()))
        };
        let (_, n, c) = points.dims3().map_err(|_| shape_err())?;
        if c != want || n == 0 {
            return Err(shape_err());
        }
        let points = points.to_dtype(DType::F32)?;
        if n <= self.cfg.n_samples {
            return Ok(points);
        }
        let idx = fps_indices(&points.narrow(D::Minus1, 0, 3)?, fps_count(n, self.cfg.n_samples))?;
        gather_rows(&points, &idx)
    }

    /// The encoder output before the KL layer, `enc_shape_latents` (§4.3): `points`
    /// `[B, N, 3 + point_feats]` (xyz, then normals) → `[B, L, W]`, L = `num_latents` (with FPS
    /// queries: [`fps_count`]`(N, num_latents)`).
    pub fn shape_latents(&self, points: &Tensor) -> Result<Tensor> {
        let points = self.prepare(points)?;
        let xyz = points.narrow(D::Minus1, 0, 3)?;
        let mut data = self.fourier(&xyz)?;
        if self.cfg.point_feats > 0 {
            let feats = points.narrow(D::Minus1, 3, self.cfg.point_feats)?;
            let feats = if self.cfg.embed_point_feats { self.fourier(&feats)? } else { feats };
            data = Tensor::cat(&[&data, &feats], D::Minus1)?;
        }
        let data = self.input_proj.forward(&data)?; // [B, N, W]
        let query = match &self.query {
            Some(q) => {
                let (l, w) = q.dims2()?;
                q.unsqueeze(0)?.broadcast_as((data.dim(0)?, l, w))?.contiguous()?
            }
            None => {
                let n = xyz.dim(1)?;
                gather_rows(&data, &fps_indices(&xyz, fps_count(n, self.cfg.num_latents))?)?
            }
        };
        let mut x = self.cross.forward(&query, &data)?;
        for block in &self.encoder_blocks {
            x = block.forward(&x)?;
        }
        if let Some(ln) = &self.ln_post {
            x = ln.forward(&x)?;
        }
        Ok(x)
    }

    /// `pre_kl` of the shape latents, `enc_moments` (§4.5): `[B, L, W]` → `[B, L, 2e]`, the mean in
    /// the first e channels and the (unclamped) log-variance in the last e.
    pub fn moments(&self, shape_latents: &Tensor) -> Result<Tensor> {
        Ok(self.pre_kl.forward(shape_latents)?)
    }

    /// The latent z the decoder gets (the official `kl_embed`, §4.5): `moments` `[B, L, 2e]` → the
    /// mean, or mean + exp(0.5·clamp(logvar, −30, 11))·ε, `[B, L, e]`.
    pub fn kl_embed(&self, moments: &Tensor, posterior: Posterior) -> Result<Tensor> {
        let e = self.cfg.embed_dim;
        let mean = moments.narrow(D::Minus1, 0, e)?;
        match posterior {
            Posterior::Mean => Ok(mean.contiguous()?),
            Posterior::Sample(eps) => {
                if eps.dims() != mean.dims() {
                    return Err(ModelError::Input(format!(
                        "posterior noise must be {:?} ([B, num_latents, embed_dim]), got {:?}",
                        mean.dims(),
                        eps.dims()
                    )));
                }
                let logvar = moments.narrow(D::Minus1, e, e)?.clamp(LOGVAR_RANGE.0, LOGVAR_RANGE.1)?;
                let std = (logvar * 0.5)?.exp()?;
                Ok((mean + std.mul(&eps.to_dtype(DType::F32)?)?)?)
            }
        }
    }

    /// The official `decode` (§4.5): `post_kl`, then the `num_decoder_layers` self blocks of
    /// `transformer` with no final norm: z `[B, L, e]` → `[B, L, W]`.
    pub fn decode(&self, z: &Tensor) -> Result<Tensor> {
        let mut x = self.post_kl.forward(z)?;
        for block in &self.transformer {
            x = block.forward(&x)?;
        }
        Ok(x)
    }

    /// The network's context (§3.1, §4.5): `points` `[B, N, 3 + point_feats]` → `[B, L, W]` through
    /// [`Michelangelo::shape_latents`], [`Michelangelo::moments`], [`Michelangelo::kl_embed`] and
    /// [`Michelangelo::decode`]. The released pipeline uses [`Posterior::Sample`]
    /// (`enc_context_sampled`); [`Posterior::Mean`] is the deterministic path (`enc_context_mean`).
    pub fn context(&self, points: &Tensor, posterior: Posterior) -> Result<Tensor> {
        let moments = self.moments(&self.shape_latents(points)?)?;
        self.decode(&self.kl_embed(&moments, posterior)?)
    }
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;
    use std::path::PathBuf;

    use candle_core::safetensors::Load;
    use candle_nn::VarMap;

    use super::*;
    use crate::test_util::max_abs_diff;

    const FIXTURE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/official-fixture/dev");
    /// Acceptance threshold of official-format.md §8 for encoder outputs.
    const TOL: f32 = 2e-5;

    /// The dev fixture's folder, or `None` (with a visible notice) when it is not on this machine.
    fn fixture() -> Option<PathBuf> {
        let dir = PathBuf::from(FIXTURE);
        if dir.join("official/point_encoder/config.json").is_file() {
            Some(dir)
        } else {
            eprintln!("SKIPPED: official fixture not found at {FIXTURE}");
            None
        }
    }

    /// The named tensors of a safetensors file, as stored.
    fn tensors(path: &Path, names: &[&str]) -> HashMap<String, Tensor> {
        let bytes = std::fs::read(path).unwrap();
        let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
        names.iter().map(|&n| (n.to_string(), st.tensor(n).unwrap().load(&Device::Cpu).unwrap())).collect()
    }

    struct Fixture {
        enc: Michelangelo,
        points: Tensor,
        out: HashMap<String, Tensor>,
    }

    const OUTPUTS: [&str; 6] = [
        "enc_fourier_first8",
        "enc_shape_latents",
        "enc_moments",
        "enc_context_mean",
        "enc_eps",
        "enc_context_sampled",
    ];

    fn load_fixture() -> Option<Fixture> {
        let dir = fixture()?;
        let enc = Michelangelo::load(&dir.join("official/point_encoder"), &Device::Cpu).unwrap();
        let points = tensors(&dir.join("inputs.safetensors"), &["enc_points"]).remove("enc_points").unwrap();
        let out = tensors(&dir.join("outputs.safetensors"), &OUTPUTS);
        Some(Fixture { enc, points, out })
    }

    fn check(name: &str, got: &Tensor, want: &Tensor, tol: f32) -> f32 {
        assert_eq!(got.dims(), want.dims(), "{name}: shape");
        let d = max_abs_diff(got, &want.to_dtype(DType::F32).unwrap());
        eprintln!("{name}: max |Δ| = {d:.3e} (tolerance {tol:.0e})");
        assert!(d <= tol, "{name}: max |Δ| = {d:e} > {tol:e}");
        d
    }

    #[test]
    fn fixture_fourier_first8() {
        let Some(f) = load_fixture() else { return };
        let xyz = f.points.get(0).unwrap().narrow(0, 0, 8).unwrap().narrow(1, 0, 3).unwrap();
        check("enc_fourier_first8", &f.enc.fourier(&xyz).unwrap(), &f.out["enc_fourier_first8"], TOL);
    }

    #[test]
    fn fixture_shape_latents_and_moments() {
        let Some(f) = load_fixture() else { return };
        let sl = f.enc.shape_latents(&f.points).unwrap();
        check("enc_shape_latents", &sl, &f.out["enc_shape_latents"], TOL);
        check("enc_moments", &f.enc.moments(&sl).unwrap(), &f.out["enc_moments"], TOL);
    }

    #[test]
    fn fixture_context_mean() {
        let Some(f) = load_fixture() else { return };
        let ctx = f.enc.context(&f.points, Posterior::Mean).unwrap();
        check("enc_context_mean", &ctx, &f.out["enc_context_mean"], TOL);
    }

    #[test]
    fn fixture_context_sampled() {
        let Some(f) = load_fixture() else { return };
        let ctx = f.enc.context(&f.points, Posterior::Sample(&f.out["enc_eps"])).unwrap();
        check("enc_context_sampled", &ctx, &f.out["enc_context_sampled"], TOL);
    }

    #[test]
    fn fixture_batch_items_are_independent() {
        let Some(f) = load_fixture() else { return };
        // Item 1 is the fixture cloud reversed: with learned queries the order of the points does not matter.
        let one = f.points.get(0).unwrap();
        let rev = one.flip(&[0]).unwrap();
        let both = Tensor::stack(&[one, rev], 0).unwrap();
        let ctx = f.enc.context(&both, Posterior::Mean).unwrap();
        for b in 0..2 {
            check("batched enc_context_mean", &ctx.narrow(0, b, 1).unwrap(), &f.out["enc_context_mean"], TOL);
        }
    }

    #[test]
    fn wrong_channel_count_names_the_expected_shape() {
        let Some(f) = load_fixture() else { return };
        let xyz = f.points.narrow(2, 0, 3).unwrap();
        let err = f.enc.shape_latents(&xyz).unwrap_err().to_string();
        assert!(err.contains("[B, N, 6]") && err.contains("[1, 256, 3]"), "{err}");
        let eps = Tensor::zeros((1, 16, 4), DType::F32, &Device::Cpu).unwrap();
        let err = f.enc.context(&f.points, Posterior::Sample(&eps)).unwrap_err().to_string();
        assert!(err.contains("[1, 16, 8]"), "{err}");
    }

    /// The fixture weights stored as `dtype` give exactly the outputs of f32 weights rounded to
    /// `dtype` (loading widens exactly), and those stay within `dtype`-rounding distance of the
    /// official f32 outputs.
    #[test]
    fn half_precision_weights_on_disk() {
        let Some(dir) = fixture() else { return };
        let src = dir.join("official/point_encoder");
        let bytes = std::fs::read(src.join("diffusion_pytorch_model.safetensors")).unwrap();
        let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
        let f = load_fixture().unwrap();
        for (dtype, tol) in [(DType::BF16, 0.1f32), (DType::F16, 0.01)] {
            let half: HashMap<String, Tensor> = st
                .tensors()
                .into_iter()
                .map(|(n, v)| (n, v.load(&Device::Cpu).unwrap().to_dtype(dtype).unwrap()))
                .collect();
            let tmp = tempfile::tempdir().unwrap();
            std::fs::copy(src.join("config.json"), tmp.path().join("config.json")).unwrap();
            candle_core::safetensors::save(&half, tmp.path().join("diffusion_pytorch_model.safetensors")).unwrap();
            let from_disk = Michelangelo::load(tmp.path(), &Device::Cpu).unwrap();
            let widened: HashMap<String, Tensor> =
                half.iter().map(|(n, t)| (n.clone(), t.to_dtype(DType::F32).unwrap())).collect();
            let rounded =
                Michelangelo::new(f.enc.config(), VarBuilder::from_tensors(widened, DType::F32, &Device::Cpu)).unwrap();
            let eps = Posterior::Sample(&f.out["enc_eps"]);
            let got = from_disk.context(&f.points, eps).unwrap();
            assert_eq!(max_abs_diff(&got, &rounded.context(&f.points, eps).unwrap()), 0.0, "{dtype:?}: widening");
            check(&format!("{dtype:?} weights: enc_context_sampled"), &got, &f.out["enc_context_sampled"], tol);
            let sl = from_disk.shape_latents(&f.points).unwrap();
            check(&format!("{dtype:?} weights: enc_shape_latents"), &sl, &f.out["enc_shape_latents"], tol);
        }
    }

    #[test]
    fn config_parses_the_official_file() {
        let Some(dir) = fixture() else { return };
        let text = std::fs::read_to_string(dir.join("official/point_encoder/config.json")).unwrap();
        let cfg = MichelangeloConfig::from_json(&text).unwrap();
        assert_eq!((cfg.width, cfg.heads, cfg.num_latents, cfg.embed_dim), (16, 2, 16, 8));
        assert_eq!((cfg.num_encoder_layers, cfg.num_decoder_layers, cfg.n_samples), (1, 2, 256));
        assert!(cfg.use_ln_post && cfg.qkv_bias && !cfg.qk_norm && !cfg.include_pi && !cfg.use_downsample);
        assert_eq!((cfg.fourier_dim(), cfg.input_dim(), cfg.point_channels()), (51, 54, 6));
    }

    #[test]
    fn config_defaults_are_the_official_ones() {
        let cfg = MichelangeloConfig::from_json(r#"{"_class_name": "MichelangeloAutoencoder"}"#).unwrap();
        assert_eq!(cfg, MichelangeloConfig::default());
        assert_eq!(
            (cfg.n_samples, cfg.num_latents, cfg.point_feats, cfg.embed_dim, cfg.num_freqs),
            (4096, 256, 0, 64, 8)
        );
        assert_eq!((cfg.width, cfg.heads, cfg.num_encoder_layers, cfg.num_decoder_layers), (768, 12, 8, 16));
        assert!(cfg.include_pi && cfg.qkv_bias && !cfg.use_ln_post && !cfg.qk_norm && !cfg.use_downsample);
        assert_eq!((cfg.out_dim, cfg.init_scale, cfg.embed_type.as_str()), (1, 0.25, "fourier"));
        assert_eq!((cfg.resolutions.clone(), cfg.sampling_prob.clone()), (None, None));
    }

    #[test]
    fn config_round_trips_through_serde() {
        let cfg =
            MichelangeloConfig { qk_norm: true, point_feats: 3, resolutions: Some(vec![4096]), ..Default::default() };
        let json = serde_json::to_string(&cfg).unwrap();
        assert_eq!(serde_json::from_str::<MichelangeloConfig>(&json).unwrap(), cfg);
        assert_eq!(MichelangeloConfig::from_json(&json).unwrap(), cfg);
    }

    #[test]
    fn config_refuses_unknown_keys_and_unsupported_settings() {
        let err = |json: &str| MichelangeloConfig::from_json(json).unwrap_err().to_string();
        assert!(err(r#"{"width": 16, "heads": 2, "num_layers": 3}"#).contains("num_layers"));
        assert!(err(r#"{"use_multi_reso": true}"#).contains("use_multi_reso"));
        assert!(err(r#"{"width": 10, "heads": 3}"#).contains("multiple of heads"));
        assert!(err(r#"{"point_feats": 2}"#).contains("point_feats"));
        assert!(err(r#"{"embed_type": "learned_fourier"}"#).contains("embed_type"));
        assert!(err(r#"{"embed_point_feats": true}"#).contains("embed_point_feats"));
        assert!(err(r#"{"embed_dim": 0}"#).contains("embed_dim"));
        assert!(err(r#"{"width": "wide"}"#).contains("width"));
    }

    /// FPS by definition, recomputing every point's distance to the whole chosen set at each step.
    fn fps_brute_force(pts: &[[f32; 3]], count: usize) -> Vec<usize> {
        let sq = |a: &[f32; 3], b: &[f32; 3]| {
            let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
            d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
        };
        let mut chosen = vec![0];
        while chosen.len() < count {
            let to_set = |p: &[f32; 3]| chosen.iter().map(|&c| sq(p, &pts[c])).fold(f32::INFINITY, f32::min);
            let far = (0..pts.len()).map(|j| to_set(&pts[j])).fold(f32::NEG_INFINITY, f32::max);
            let next = (0..pts.len()).find(|&j| to_set(&pts[j]) == far).unwrap();
            chosen.push(next);
        }
        chosen
    }

    #[test]
    fn fps_hand_cases() {
        let line: Vec<[f32; 3]> = [0., 1., 2., 3., 10.].iter().map(|&x| [x, 0., 0.]).collect();
        assert_eq!(farthest_point_sampling(&line, 3), [0, 4, 3]);
        assert_eq!(farthest_point_sampling(&line, 5), [0, 4, 3, 1, 2]);
        // Square corners: 1 and 3 tie after 2 (the opposite corner); the first index wins.
        let sq = [[0., 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.]];
        assert_eq!(farthest_point_sampling(&sq, 4), [0, 2, 1, 3]);
        // Duplicates and a count beyond the cloud: repeats of 0 once every distance is zero.
        let dup = [[0., 0., 0.], [0., 0., 0.], [2., 0., 0.]];
        assert_eq!(farthest_point_sampling(&dup, 5), [0, 2, 0, 0, 0]);
        assert_eq!(farthest_point_sampling(&dup, 1), [0]);
        assert!(farthest_point_sampling(&[], 3).is_empty());
    }

    #[test]
    fn fps_matches_brute_force() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for case in 0..20 {
            let n = 5 + case * 7;
            // A coarse grid makes exact distance ties common.
            let pts: Vec<[f32; 3]> = (0..n)
                .map(|_| {
                    let mut c = || {
                        if case % 2 == 0 {
                            rng.random_range(0..4) as f32 * 0.5
                        } else {
                            rng.random::<f32>() * 2. - 1.
                        }
                    };
                    [c(), c(), c()]
                })
                .collect();
            let k = (n / 3).max(1);
            assert_eq!(farthest_point_sampling(&pts, k), fps_brute_force(&pts, k), "case {case}");
        }
    }

    #[test]
    fn fps_count_is_torch_clusters_float32_ceiling() {
        assert_eq!(fps_count(256, 16), 16);
        assert_eq!(fps_count(49_152, 4096), 4096);
        assert_eq!(fps_count(4096, 3072), 3072);
        assert_eq!(fps_count(10, 16), 16);
        assert_eq!(fps_count(0, 16), 0);
        for (n, k) in [(1000, 7), (49_152, 3072), (12_345, 678), (3, 1)] {
            let want = ((n as f32) * ((k as f64 / n as f64) as f32)).ceil() as usize;
            assert_eq!(fps_count(n, k), want);
            assert!(want == k || want == k + 1, "({n}, {k}) → {want}");
        }
    }

    /// A small random-weight encoder (VarMap init) for the paths the fixture does not cover.
    fn random_encoder(cfg: &MichelangeloConfig) -> Michelangelo {
        let vm = VarMap::new();
        Michelangelo::new(cfg, VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu)).unwrap()
    }

    fn random_cloud(n: usize, seed: u64) -> Tensor {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let v: Vec<f32> = (0..n * 6).map(|_| rng.random::<f32>() * 2. - 1.).collect();
        Tensor::from_vec(v, (1, n, 6), &Device::Cpu).unwrap()
    }

    fn small_config() -> MichelangeloConfig {
        MichelangeloConfig {
            n_samples: 64,
            num_latents: 8,
            point_feats: 3,
            embed_dim: 4,
            num_freqs: 4,
            width: 16,
            heads: 2,
            num_encoder_layers: 1,
            num_decoder_layers: 1,
            ..Default::default()
        }
    }

    #[test]
    fn fps_queries_are_the_data_rows_at_the_fps_indices() {
        let cfg = MichelangeloConfig { use_downsample: true, qk_norm: true, embed_point_feats: true, ..small_config() };
        let enc = random_encoder(&cfg);
        let pts = random_cloud(40, 1);
        let sl = enc.shape_latents(&pts).unwrap();
        assert_eq!(sl.dims(), [1, 8, 16]);
        // The same cloud reordered so that its FPS points come first, in FPS order: the queries and
        // the attended set are the same, so the shape latents are too.
        let xyz: Vec<[f32; 3]> =
            pts.get(0).unwrap().to_vec2::<f32>().unwrap().iter().map(|p| [p[0], p[1], p[2]]).collect();
        let idx = farthest_point_sampling(&xyz, 8);
        let mut order: Vec<u32> = idx.iter().map(|&i| i as u32).collect();
        order.extend((0..40u32).filter(|i| !idx.contains(&(*i as usize))));
        let reordered = pts.get(0).unwrap().index_select(&Tensor::new(order, &Device::Cpu).unwrap(), 0).unwrap();
        let sl2 = enc.shape_latents(&reordered.unsqueeze(0).unwrap()).unwrap();
        assert!(max_abs_diff(&sl, &sl2) < 1e-5);
    }

    #[test]
    fn clouds_above_n_samples_are_subsampled_by_fps_from_point_0() {
        let enc = random_encoder(&small_config());
        let pts = random_cloud(100, 2);
        let xyz: Vec<[f32; 3]> =
            pts.get(0).unwrap().to_vec2::<f32>().unwrap().iter().map(|p| [p[0], p[1], p[2]]).collect();
        let idx: Vec<u32> = farthest_point_sampling(&xyz, fps_count(100, 64)).iter().map(|&i| i as u32).collect();
        let kept = pts.get(0).unwrap().index_select(&Tensor::new(idx, &Device::Cpu).unwrap(), 0).unwrap();
        let a = enc.context(&pts, Posterior::Mean).unwrap();
        let b = enc.context(&kept.unsqueeze(0).unwrap(), Posterior::Mean).unwrap();
        assert_eq!(a.dims(), [1, 8, 16]);
        assert_eq!(max_abs_diff(&a, &b), 0.0);
    }
}

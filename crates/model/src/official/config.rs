//! The released checkpoint's config files (official-format.md §1.2–1.4) and the tssr [`Config`]
//! they translate to: the same network code, with the released [`Wiring`].

use std::path::Path;

use serde::de::IgnoredAny;
use serde::Deserialize;

use crate::config::{Config, ContextKind, RopeDispatch, RopeKind, RopeSemantics, Windows, Wiring};
use crate::error::{ModelError, Result};
use crate::nn::michelangelo::MichelangeloConfig;

/// `meshtron_net/config.json`: the constructor arguments of the released `MeshtronNet` (§1.2).
/// Keys that are read but unused at inference are accepted and ignored; any other unknown key is an error.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshtronConfig {
    /// Model width D.
    pub dim: usize,
    /// Width C of the condition tokens.
    pub context_dim: usize,
    /// Query heads.
    pub n_heads: usize,
    /// Key/value heads (must equal `n_heads`: the released 2B model has no GQA).
    pub n_kv_heads: usize,
    /// `[a, b, c]`: a/2, b/2, c, b/2, a/2 layers (§3.9).
    pub depth: [usize; 3],
    /// Must be 3.
    pub shorten_factor: usize,
    /// Must be `"linear"`.
    pub updown_sample_type: String,
    /// Rows of `token_emb` (= K + 4).
    pub vocab_size: usize,
    /// FFN hidden width = D·ffn_multiple.
    pub ffn_multiple: usize,
    /// `"rms_norm"` (per-head RMSNorm of q and k).
    pub qk_norm: Option<String>,
    /// Layer i of each stack has condition cross-attention iff i % this == 0.
    pub condition_interval: usize,
    /// Rows of the saved face RoPE table: the largest face count.
    pub max_infer_triangles: usize,
    /// Width of the time embedding.
    pub time_freq_dim: usize,
    /// K: coordinate classes.
    pub codebook_size: usize,
    /// Must be `"mask"` (mask id K).
    #[serde(default = "mask")]
    pub noise_type: String,
    /// `"MeshtronNet"` when present.
    #[serde(default, rename = "_class_name")]
    pub class_name: Option<String>,
    // Read but unused at inference (§1.2): accepted, ignored.
    #[serde(default, rename = "_diffusers_version")]
    _diffusers_version: IgnoredAny,
    #[serde(default, rename = "n_sliding_triangles")]
    _n_sliding_triangles: IgnoredAny,
    #[serde(default, rename = "num_timesteps")]
    _num_timesteps: IgnoredAny,
    #[serde(default, rename = "theta_rotary_emb")]
    _theta_rotary_emb: IgnoredAny,
    #[serde(default, rename = "RoPE")]
    _rope: IgnoredAny,
    #[serde(default, rename = "Alibi")]
    _alibi: IgnoredAny,
    #[serde(default, rename = "metric_induced")]
    _metric_induced: IgnoredAny,
}

fn mask() -> String {
    "mask".into()
}

/// `tokenizer/tokenizer_config.json` (§1.4).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TokenizerConfig {
    /// R: quantisation levels (must equal the network's K).
    pub n_discrete_size: usize,
    /// BOS tokens before the faces (9).
    #[serde(default)]
    pub bos_len: Option<usize>,
    /// EOS tokens after the faces (9).
    #[serde(default)]
    pub eos_len: Option<usize>,
    // Unused by inference (§1.4): accepted, ignored.
    #[serde(default, rename = "n_sliding_triangles")]
    _n_sliding_triangles: IgnoredAny,
    #[serde(default, rename = "split_method")]
    _split_method: IgnoredAny,
    #[serde(default, rename = "_class_name")]
    _class_name: IgnoredAny,
    #[serde(default, rename = "_diffusers_version")]
    _diffusers_version: IgnoredAny,
}

fn bad(path: &Path, problem: impl Into<String>) -> ModelError {
    ModelError::Checkpoint { path: path.display().to_string(), problem: problem.into() }
}

/// Parse a JSON config file, naming it in every error.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| bad(path, format!("cannot read: {e}")))?;
    serde_json::from_str(&text).map_err(|e| bad(path, e.to_string()))
}

/// The tssr config of a released network: its shapes, and the released [`Wiring`] with RoPE
/// `semantics`. `path` names the network's config file in errors.
pub fn translate(
    path: &Path,
    net: &MeshtronConfig,
    encoder: &MichelangeloConfig,
    tokenizer: &TokenizerConfig,
    semantics: RopeSemantics,
) -> Result<Config> {
    let check = |ok: bool, what: String| if ok { Ok(()) } else { Err(bad(path, what)) };
    if let Some(c) = &net.class_name {
        check(c == "MeshtronNet", format!("_class_name is {c:?}, expected \"MeshtronNet\""))?;
    }
    check(net.shorten_factor == 3, format!("shorten_factor {} (only 3 exists)", net.shorten_factor))?;
    check(
        net.updown_sample_type == "linear",
        format!("updown_sample_type {:?} (only \"linear\" is supported)", net.updown_sample_type),
    )?;
    check(
        net.n_kv_heads == net.n_heads,
        format!("n_kv_heads {} ≠ n_heads {} (grouped-query attention is not supported)", net.n_kv_heads, net.n_heads),
    )?;
    check(
        net.qk_norm.as_deref() == Some("rms_norm"),
        format!("qk_norm {:?} (only \"rms_norm\" is supported)", net.qk_norm),
    )?;
    check(net.noise_type == "mask", format!("noise_type {:?} (only \"mask\" is supported)", net.noise_type))?;
    check(
        net.vocab_size == net.codebook_size + 4,
        format!("vocab_size {} ≠ codebook_size {} + 4", net.vocab_size, net.codebook_size),
    )?;
    check(
        tokenizer.n_discrete_size == net.codebook_size,
        format!(
            "the tokenizer's n_discrete_size {} ≠ the network's codebook_size {}",
            tokenizer.n_discrete_size, net.codebook_size
        ),
    )?;
    check(
        encoder.width == net.context_dim,
        format!("the point encoder's width {} ≠ the network's context_dim {}", encoder.width, net.context_dim),
    )?;
    check(
        encoder.point_feats == 3,
        format!("the point encoder takes {} point features, expected 3 (normals)", encoder.point_feats),
    )?;
    let cfg = Config {
        name: "official".into(),
        arch: crate::config::Arch::Tssr,
        bins: net.codebook_size as u32,
        d_model: net.dim,
        heads: net.n_heads,
        depth: net.depth,
        condition_interval: net.condition_interval,
        ctx_dim: net.context_dim,
        latents: encoder.num_latents,
        points: encoder.n_samples,
        encoder_layers: encoder.num_encoder_layers,
        fourier_octaves: encoder.num_freqs,
        rope: RopeKind::MultiLevel,
        // θ = 10000 whatever theta_rotary_emb says (§1.2: read but unused).
        rope_theta: 10_000.0,
        level_cross_attention: true,
        // The released "windows" have no effect (§3.6): attention is full.
        windows: Windows::default(),
        max_faces: net.max_infer_triangles,
        norm_eps: 1e-6,
        position_signals: false,
        wiring: Wiring {
            attention_out_bias: true,
            condition_per_stack: true,
            ffn_hidden: Some(net.dim * net.ffn_multiple),
            rope_dispatch: RopeDispatch::Released,
            rope_semantics: semantics,
            context: ContextKind::Released { encoder: encoder.clone(), time_freq_dim: net.time_freq_dim },
        },
    };
    cfg.validate().map_err(|e| bad(path, e.to_string()))?;
    Ok(cfg)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 2B network's config (official-format.md §1.2: flow_mash.yaml + the handler's overrides).
    fn net_2b() -> MeshtronConfig {
        serde_json::from_str(
            r#"{"_class_name": "MeshtronNet", "dim": 2048, "context_dim": 768, "n_heads": 16, "n_kv_heads": 16,
                "depth": [4, 10, 10], "shorten_factor": 3, "updown_sample_type": "linear", "vocab_size": 1028,
                "n_sliding_triangles": 4000, "ffn_multiple": 4, "qk_norm": "rms_norm", "condition_interval": 4,
                "max_infer_triangles": 64000, "num_timesteps": 1000, "time_freq_dim": 768, "codebook_size": 1024,
                "noise_type": "mask", "theta_rotary_emb": 1000000.0, "RoPE": "3d", "Alibi": false,
                "metric_induced": false}"#,
        )
        .unwrap()
    }

    fn encoder_768() -> MichelangeloConfig {
        MichelangeloConfig { width: 768, point_feats: 3, ..MichelangeloConfig::default() }
    }

    fn tokenizer(r: usize) -> TokenizerConfig {
        serde_json::from_str(&format!(r#"{{"n_discrete_size": {r}, "bos_len": 9, "eos_len": 9}}"#)).unwrap()
    }

    /// The translated 2B config builds exactly the released network's parameters: 2,179,476,481 real
    /// parameters in §2.1, less `null_condition` (1 × 3072 × 768, unused and not loaded).
    #[test]
    fn the_2b_network_has_the_released_parameter_count() {
        let p = Path::new("meshtron_net/config.json");
        let cfg = translate(p, &net_2b(), &encoder_768(), &tokenizer(1024), RopeSemantics::Rotation).unwrap();
        let counts = crate::params::parameter_counts(&cfg).unwrap();
        let without_encoder = counts["total"] - counts["encoder"];
        assert_eq!(without_encoder, 2_179_476_481 - 3072 * 768);
        // §2.1: the blocks with condition cross-attention: 1 + 3 + 2 + 2 + 1 of 2, 5, 10, 5, 2.
        let with_cond = crate::params::parameter_shapes(&cfg)
            .unwrap()
            .keys()
            .filter(|k| k.ends_with(".cond.q.weight"))
            .cloned()
            .collect::<Vec<_>>();
        assert_eq!(with_cond.len(), 9, "{with_cond:?}");
    }

    #[test]
    fn configs_the_port_cannot_run_are_refused_by_name() {
        let p = Path::new("meshtron_net/config.json");
        let enc = encoder_768();
        let tok = tokenizer(1024);
        let refuse = |net: MeshtronConfig, tok: &TokenizerConfig, what: &str| {
            let e = translate(p, &net, &enc, tok, RopeSemantics::Rotation).unwrap_err().to_string();
            assert!(e.contains(what) && e.contains("meshtron_net/config.json"), "{e}");
        };
        refuse(MeshtronConfig { n_kv_heads: 4, ..net_2b() }, &tok, "grouped-query");
        refuse(MeshtronConfig { shorten_factor: 2, ..net_2b() }, &tok, "shorten_factor");
        refuse(MeshtronConfig { qk_norm: None, ..net_2b() }, &tok, "qk_norm");
        refuse(MeshtronConfig { vocab_size: 1030, ..net_2b() }, &tok, "vocab_size");
        refuse(net_2b(), &tokenizer(512), "n_discrete_size");
        let e = serde_json::from_str::<MeshtronConfig>(r#"{"dim": 8, "bogus": 1}"#).unwrap_err().to_string();
        assert!(e.contains("bogus"), "{e}");
    }
}

//! Every hyper-parameter of the network (method.md §3), with presets as data.

use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};

/// Position encoding of the hourglass levels (an ablation switch).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RopeKind {
    /// (face, vertex, coordinate) indices on three head-dim chunks (§3), 1-D at the face level.
    MultiLevel,
    /// Plain 1-D RoPE over each level's own sequence index.
    OneD,
}

/// Which network a config builds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Arch {
    /// The TSSR hourglass denoiser (method.md §3).
    #[default]
    Tssr,
    /// The autoregressive baseline (MeshAnything / BPT family): a causal decoder of `layers`
    /// blocks at width `d_model` with cross-attention to the same point encoder's latents
    /// ([`crate::ar`]).
    Ar {
        /// L: decoder blocks (method.md §7).
        layers: usize,
    },
}

impl Arch {
    /// Whether this is the TSSR denoiser (the default).
    pub fn is_tssr(&self) -> bool {
        *self == Arch::Tssr
    }
}

/// Which rotary table each attention uses (method.md §3; official-format.md §3.5).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RopeDispatch {
    /// Each level its own positions: token (face, vertex, coordinate), vertex (face, corner), face
    /// (face index), as the paper describes.
    #[default]
    PerLevel,
    /// The released code's rule: the token table at every level (rows 0..L−1), except that a
    /// sequence whose length equals hd/2 gets the 1-D face table; angles computed in f32 as the
    /// released code does (official-format.md §3.4–3.5).
    Released,
}

/// What a rotary table entry does to a pair of head features (official-format.md §7.1).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RopeSemantics {
    /// A rotation by the angle (the module as written).
    #[default]
    Rotation,
    /// The released eval script's bf16 cast keeps only the real part of the complex tables: both
    /// members of each pair are multiplied by cos(angle) and nothing rotates.
    ReleasedEval,
}

/// The context tokens the network cross-attends to (method.md §3; official-format.md §3.3, §4).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ContextKind {
    /// tssr's: a Perceiver point encoder, [latents; time token; flag token] with a learned flag embedding.
    #[default]
    Tssr,
    /// The released code's: the Michelangelo point encoder, [latents; flag token; time token] with
    /// the diffusers sinusoid embeddings of the flag and of the integer time index.
    Released {
        /// The point encoder's own config (its `config.json`).
        encoder: crate::nn::michelangelo::MichelangeloConfig,
        /// Width of the time embedding (`time_freq_dim`).
        time_freq_dim: usize,
    },
}

impl ContextKind {
    /// Whether this is tssr's own context.
    pub fn is_tssr(&self) -> bool {
        *self == ContextKind::Tssr
    }
}

/// Where a network is wired as the authors' released code is rather than as tssr's own
/// (issue 14: their checkpoint runs on the same network code, switched here). Every default is
/// tssr's; a tssr checkpoint's config leaves this out.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Wiring {
    /// Attention output projections with a bias (the released `to_out`).
    pub attention_out_bias: bool,
    /// `condition_interval` counts blocks within each stack (the released rule) rather than over the
    /// whole hourglass in execution order.
    pub condition_per_stack: bool,
    /// SwiGLU hidden width, when not tssr's 4d rounded up to a multiple of 64 (released:
    /// d·ffn_multiple).
    pub ffn_hidden: Option<usize>,
    /// Which rotary table each attention uses.
    pub rope_dispatch: RopeDispatch,
    /// What the rotary tables do.
    pub rope_semantics: RopeSemantics,
    /// The context tokens.
    pub context: ContextKind,
}

impl Wiring {
    /// Whether everything is tssr's own (what a tssr config leaves out).
    pub fn is_tssr(&self) -> bool {
        *self == Wiring::default()
    }
}

/// Local attention windows per level, in faces: a query in face f sees keys in faces [f − w, f + w].
/// `None` is full attention.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Windows {
    /// Window of the token level.
    pub token: Option<usize>,
    /// Window of the vertex level.
    pub vertex: Option<usize>,
    /// Window of the face level.
    pub face: Option<usize>,
}

/// The network's configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Preset name this config came from (informational).
    #[serde(default)]
    pub name: String,
    /// The network: TSSR (the default, omitted when written) or the AR baseline.
    #[serde(default, skip_serializing_if = "Arch::is_tssr")]
    pub arch: Arch,
    /// V: quantisation bins per axis; the vocabulary is V + 4 ids and the head predicts V classes.
    pub bins: u32,
    /// d: width of the hourglass.
    pub d_model: usize,
    /// Attention heads of every attention layer (the point encoder's included).
    pub heads: usize,
    /// [a, b, c]: a/2 token blocks down and up, b/2 vertex blocks down and up, c face blocks.
    pub depth: [usize; 3],
    /// Condition cross-attention in blocks whose global index (execution order) is a multiple of this.
    pub condition_interval: usize,
    /// Width of the point-cloud context (d_ctx).
    pub ctx_dim: usize,
    /// L: learned Perceiver queries.
    pub latents: usize,
    /// P: input points (with normals).
    pub points: usize,
    /// Self-attention layers of the point encoder after its cross-attention layer.
    pub encoder_layers: usize,
    /// Octaves of the Fourier features of the point positions.
    pub fourier_octaves: usize,
    /// Position encoding of the hourglass levels (the AR baseline always uses 1-D RoPE).
    pub rope: RopeKind,
    /// θ: base of the RoPE frequencies.
    pub rope_theta: f64,
    /// Level cross-attention (TSSR's addition; an ablation switch).
    pub level_cross_attention: bool,
    /// Local attention windows per hourglass level (self- and level cross-attention; TSSR only).
    pub windows: Windows,
    /// Largest face count the model is trained and sampled for.
    pub max_faces: usize,
    /// ε of every RMSNorm (and qk-norm).
    pub norm_eps: f64,
    /// Absolute per-token signals added to the token embedding: face fraction (f + ½)/N, slot
    /// i mod 9 and N ([`crate::tssr::signals`]; tssr's addition, off in every preset, TSSR only).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub position_signals: bool,
    /// Where the network follows the authors' released code (their checkpoint, `tssr import`);
    /// tssr's own wiring by default.
    #[serde(default, skip_serializing_if = "Wiring::is_tssr")]
    pub wiring: Wiring,
}

impl Config {
    /// Trains on a 2-core CPU: V = 128, a few million parameters, up to ~300 faces.
    pub fn tiny() -> Config {
        Config {
            name: "tiny".into(),
            arch: Arch::Tssr,
            bins: 128,
            d_model: 128,
            heads: 4,
            depth: [2, 4, 4],
            condition_interval: 4,
            ctx_dim: 128,
            latents: 64,
            points: 2048,
            encoder_layers: 2,
            fourier_octaves: 8,
            rope: RopeKind::MultiLevel,
            rope_theta: 10_000.0,
            level_cross_attention: true,
            windows: Windows { token: Some(8), vertex: Some(16), face: None },
            max_faces: 300,
            norm_eps: 1e-6,
            position_signals: false,
            wiring: Wiring::default(),
        }
    }

    /// A mid-size model for a GPU or a long CPU run.
    pub fn small() -> Config {
        Config {
            name: "small".into(),
            bins: 256,
            d_model: 384,
            heads: 6,
            depth: [2, 6, 6],
            ctx_dim: 384,
            latents: 128,
            points: 4096,
            windows: Windows { token: Some(16), vertex: Some(32), face: None },
            max_faces: 1000,
            ..Config::tiny()
        }
    }

    /// The paper's scale (about 2 × 10⁹ parameters).
    pub fn paper() -> Config {
        Config {
            name: "paper".into(),
            bins: 1024,
            d_model: 2048,
            heads: 16,
            depth: [4, 10, 10],
            ctx_dim: 768,
            latents: 256,
            points: 49_152,
            encoder_layers: 4,
            windows: Windows::default(),
            max_faces: 10_000,
            ..Config::tiny()
        }
    }

    /// A preset by name.
    pub fn preset(name: &str) -> Option<Config> {
        match name {
            "tiny" => Some(Config::tiny()),
            "small" => Some(Config::small()),
            "paper" => Some(Config::paper()),
            _ => None,
        }
    }

    /// Names of the presets [`Config::preset`] knows.
    pub const PRESETS: [&'static str; 3] = ["tiny", "small", "paper"];

    /// A very small network for unit tests (windows of 1 and 2 faces, condition every 2nd block).
    #[cfg(test)]
    pub(crate) fn micro() -> Config {
        Config {
            name: "micro".into(),
            d_model: 32,
            heads: 2,
            depth: [2, 2, 2],
            ctx_dim: 32,
            latents: 4,
            points: 16,
            encoder_layers: 1,
            condition_interval: 2,
            windows: Windows { token: Some(1), vertex: Some(2), face: None },
            ..Config::tiny()
        }
    }

    /// Parse JSON or TOML (by content: JSON starts with `{`).
    pub fn from_str_any(text: &str) -> Result<Config> {
        let cfg: Config = if text.trim_start().starts_with('{') {
            serde_json::from_str(text).map_err(|e| ModelError::Config(e.to_string()))?
        } else {
            toml::from_str(text).map_err(|e| ModelError::Config(e.to_string()))?
        };
        cfg.validate()?;
        Ok(cfg)
    }

    /// The scale from the unit frame [−0.5, 0.5]³ to the frame the point encoder takes: 1 for
    /// tssr's, 1.9 for the released encoder, which was trained on clouds normalised to [−0.95, 0.95]
    /// (official-format.md §5, "Other facts").
    pub fn point_scale(&self) -> f32 {
        match self.wiring.context {
            ContextKind::Tssr => 1.0,
            ContextKind::Released { .. } => 1.9,
        }
    }

    /// Head size d / heads.
    pub fn head_dim(&self) -> usize {
        self.d_model / self.heads
    }

    /// SwiGLU hidden width: 4d rounded up to a multiple of 64 unless the wiring says otherwise.
    pub fn ffn_hidden(&self) -> usize {
        self.wiring.ffn_hidden.unwrap_or((4 * self.d_model).div_ceil(64) * 64)
    }

    /// SwiGLU hidden width of the point encoder: 4·d_ctx rounded up to a multiple of 64.
    pub fn ctx_ffn_hidden(&self) -> usize {
        (4 * self.ctx_dim).div_ceil(64) * 64
    }

    /// Blocks per stack in execution order: token-down, vertex-down, face, vertex-up, token-up.
    pub fn stack_sizes(&self) -> [usize; 5] {
        let [a, b, c] = self.depth;
        [a / 2, b / 2, c, b / 2, a / 2]
    }

    /// Whether block `local` of the stack whose first block has global index `first` has condition
    /// cross-attention (the index that counts is the wiring's).
    pub fn has_condition(&self, first: usize, local: usize) -> bool {
        let i = if self.wiring.condition_per_stack { local } else { first + local };
        i.is_multiple_of(self.condition_interval)
    }

    /// Refuse a request for more faces than the model is trained and sampled for (the one place
    /// this limit is checked).
    pub fn check_faces(&self, faces: usize) -> Result<()> {
        if faces > self.max_faces {
            return Err(ModelError::Input(format!(
                "{faces} faces asked for; this model is trained for at most {}",
                self.max_faces
            )));
        }
        Ok(())
    }

    /// Check the invariants the network relies on.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(ModelError::Config(m));
        if !(2..=65_536).contains(&self.bins) {
            return bad(format!("bins must be in 2..=65536, got {}", self.bins));
        }
        if self.heads == 0 || !self.d_model.is_multiple_of(self.heads) {
            return bad(format!("d_model ({}) must be a multiple of heads ({})", self.d_model, self.heads));
        }
        if !self.head_dim().is_multiple_of(2) || self.head_dim() < 6 {
            return bad(format!("the head size d_model/heads = {} must be even and at least 6", self.head_dim()));
        }
        if !self.ctx_dim.is_multiple_of(self.heads) {
            return bad(format!("ctx_dim ({}) must be a multiple of heads ({})", self.ctx_dim, self.heads));
        }
        if !self.depth[0].is_multiple_of(2) || !self.depth[1].is_multiple_of(2) {
            return bad(format!("depth a and b must be even, got {:?}", self.depth));
        }
        if self.arch == (Arch::Ar { layers: 0 }) {
            return bad("the AR baseline needs at least 1 layer".into());
        }
        if !self.wiring.is_tssr() && !self.arch.is_tssr() {
            return bad("the released wiring is a TSSR network's; the AR baseline has none".into());
        }
        if self.wiring.ffn_hidden == Some(0) {
            return bad("ffn_hidden must be at least 1".into());
        }
        if self.position_signals && !self.arch.is_tssr() {
            return bad("position_signals is a TSSR option; the AR baseline has its own slot embedding".into());
        }
        if self.condition_interval == 0 {
            return bad("condition_interval must be at least 1".into());
        }
        if self.latents == 0 || self.points == 0 || self.max_faces == 0 {
            return bad("latents, points and max_faces must be at least 1".into());
        }
        if self.d_model < 4 {
            return bad("d_model must be at least 4 (the classifier has widths d/2 and d/4)".into());
        }
        if self.norm_eps.is_nan() || self.norm_eps <= 0.0 || self.rope_theta.is_nan() || self.rope_theta <= 1.0 {
            return bad("norm_eps must be > 0 and rope_theta > 1".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_and_round_trip() {
        for name in Config::PRESETS {
            let c = Config::preset(name).unwrap();
            c.validate().unwrap();
            let json = serde_json::to_string(&c).unwrap();
            assert_eq!(Config::from_str_any(&json).unwrap(), c);
            let toml = toml::to_string(&c).unwrap();
            assert_eq!(Config::from_str_any(&toml).unwrap(), c);
        }
    }

    #[test]
    fn bad_configs_are_refused() {
        let mut c = Config::tiny();
        c.heads = 3;
        assert!(c.validate().is_err());
        let mut c = Config::tiny();
        c.depth = [3, 4, 4];
        assert!(c.validate().is_err());
        assert!(Config::from_str_any("{\"bins\": 12}").is_err());
        let mut json: serde_json::Value = serde_json::to_value(Config::tiny()).unwrap();
        json["no_such_key"] = 1.into();
        assert!(Config::from_str_any(&json.to_string()).unwrap_err().to_string().contains("no_such_key"));
    }
}

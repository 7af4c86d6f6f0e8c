//! The network a config's [`Arch`] builds: the TSSR denoiser or the AR baseline. This is the one
//! place that dispatches on the kind: training, validation, checkpoints and inference call
//! [`Network`]'s methods, and each goes to the model's own module ([`crate::tssr`], [`crate::ar`]).

use candle_core::Device;
use candle_nn::VarBuilder;
use rand_chacha::ChaCha8Rng;
use tssr_mesh::tokenizer::{FaceCount, FaceGrammar, TokenSeq};
use tssr_mesh::PointCloud;

use crate::ar::decode::ArOptions;
use crate::ar::ArNet;
use crate::config::{Arch, Config};
use crate::data::Item;
use crate::error::{ModelError, Result};
use crate::params::parameter_counts;
use crate::train::batch::Batch;
use crate::train::loss::{StepLosses, Validation};
use crate::train::optim::AdamW;
use crate::tssr::canvas::Canvas;
use crate::tssr::network::TssrNet;
use crate::tssr::sampler::{cloud_tensor, sample_canvas, SamplerOptions, StepReport};
use crate::tssr::{train_step, TrainOptions};

/// A network of either kind.
// One per loaded model, never in a collection: boxing the larger variant would buy nothing.
#[allow(clippy::large_enum_variant)]
pub enum Network {
    /// The TSSR hourglass denoiser.
    Tssr(TssrNet),
    /// The autoregressive baseline.
    Ar(ArNet),
}

impl Network {
    /// The network `cfg.arch` names, its weights from `vb`.
    pub fn new(cfg: &Config, vb: VarBuilder) -> Result<Network> {
        Ok(match cfg.arch {
            Arch::Tssr => Network::Tssr(TssrNet::new(cfg, vb)?),
            Arch::Ar { .. } => Network::Ar(ArNet::new(cfg, vb)?),
        })
    }

    /// Its config.
    pub fn config(&self) -> &Config {
        match self {
            Network::Tssr(n) => n.config(),
            Network::Ar(n) => n.config(),
        }
    }

    /// Where its weights live.
    pub fn device(&self) -> &Device {
        match self {
            Network::Tssr(n) => n.device(),
            Network::Ar(n) => n.device(),
        }
    }

    /// One training step on `batch`: Algorithm 1 with `losses` and the noise of `rng` (TSSR), or the
    /// teacher-forced next-token CE (AR; `losses` and `rng` unused).
    pub fn train_step(
        &self,
        batch: &Batch,
        opt: &mut AdamW,
        losses: &TrainOptions,
        rng: &mut ChaCha8Rng,
    ) -> Result<StepLosses> {
        match self {
            Network::Tssr(net) => train_step(net, batch, opt, losses, rng),
            Network::Ar(net) => crate::ar::train::step(net, batch, opt),
        }
    }

    /// Held-out validation on `items`: the sculptor's masked-token loss and accuracy at fixed noise
    /// drawn from `seed` (TSSR), or the next-token loss and accuracy (AR).
    pub fn validation(&self, items: &[Item], seed: u64, device: &Device) -> Result<Validation> {
        match self {
            Network::Tssr(net) => crate::tssr::validation::score(net, items, seed, device),
            Network::Ar(net) => crate::ar::train::validation(net, items, device),
        }
    }

    /// How many [`StepReport`]s [`Network::sample_tokens`] gives for `opts` (at most): T for TSSR, one
    /// for the AR baseline (when its token-by-token decoding ends).
    pub fn step_reports(&self, opts: &SamplerOptions) -> usize {
        match self {
            Network::Tssr(_) => opts.steps,
            Network::Ar(_) => 1,
        }
    }

    /// Tokens for `faces` faces on `cloud` (the unit frame): Algorithm 2 (TSSR), or decoding until
    /// [EOS] or `faces` faces with `opts`' temperature, top-k and seed (AR).
    pub fn sample_tokens(
        &self,
        cloud: &PointCloud,
        faces: FaceCount,
        opts: &SamplerOptions,
        on_step: impl FnMut(&StepReport<'_>),
    ) -> Result<TokenSeq> {
        self.sample_canvas(cloud, &Canvas::blank(faces), opts, on_step)
    }

    /// [`Network::sample_tokens`] from a canvas that may keep faces (TSSR only: the AR baseline
    /// decodes left to right and cannot fill slots between fixed faces).
    pub fn sample_canvas(
        &self,
        cloud: &PointCloud,
        canvas: &Canvas,
        opts: &SamplerOptions,
        mut on_step: impl FnMut(&StepReport<'_>),
    ) -> Result<TokenSeq> {
        let faces = canvas.faces();
        match self {
            Network::Tssr(net) => sample_canvas(net, cloud, canvas, opts, on_step),
            Network::Ar(_) if canvas.kept_faces() > 0 => Err(ModelError::Input(
                "the AR baseline cannot keep faces (it decodes left to right); edit with a TSSR checkpoint".into(),
            )),
            Network::Ar(net) => {
                let points = cloud_tensor(self.config(), cloud, net.device())?;
                // With the face grammar the AR decoder writes exactly N valid faces ([EOS] masked
                // until then); without, it stops at [EOS] or N.
                let ar = ArOptions {
                    max_faces: faces.get(),
                    min_faces: if opts.face_grammar { faces.get() } else { 0 },
                    temperature: opts.temperature,
                    top_k: opts.top_k,
                    seed: opts.seed,
                    grammar: opts.face_grammar.then(|| FaceGrammar::new(opts.weld)),
                };
                let tokens = crate::ar::decode::decode(net, &points, &ar, |_| {})?;
                on_step(&StepReport { step: 0, steps: 1, tokens: tokens.as_slice(), masked: 0 });
                Ok(tokens)
            }
        }
    }
}

/// The AR config matched to `tssr`: same width, heads, vocabulary, point encoder and face limit, and
/// the number of decoder layers whose parameter count is nearest to the TSSR network's.
pub fn matched_config(tssr: &Config) -> Result<Config> {
    let target = parameter_counts(&Config { arch: Arch::Tssr, ..tssr.clone() })?["total"] as i64;
    let with = |layers| Config {
        name: format!("{}-ar", tssr.name),
        arch: Arch::Ar { layers },
        position_signals: false,
        ..tssr.clone()
    };
    let count = |layers| -> Result<i64> { Ok(parameter_counts(&with(layers))?["total"] as i64) };
    let mut best = (i64::MAX, 1);
    for layers in 1..=256 {
        let diff = count(layers)? - target;
        if diff.abs() < best.0 {
            best = (diff.abs(), layers);
        }
        if diff > 0 {
            break;
        }
    }
    Ok(with(best.1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matched_configs_are_within_ten_percent() {
        for cfg in [Config::tiny(), Config::small(), Config { bins: 64, ..Config::tiny() }] {
            let ar = matched_config(&cfg).unwrap();
            let (a, t) = (parameter_counts(&ar).unwrap()["total"], parameter_counts(&cfg).unwrap()["total"]);
            let rel = (a as f64 - t as f64).abs() / t as f64;
            assert!(rel < 0.10, "{}: AR {a} vs TSSR {t} ({:.1} %)", cfg.name, 100.0 * rel);
            assert!(matches!(ar.arch, Arch::Ar { layers } if layers > 1));
        }
    }
}

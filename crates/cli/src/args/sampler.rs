//! The sampler's flags (method.md §5), shared by generate, eval and demo.

use anyhow::Result;
use tssr_model::{Method, SamplerOptions, Turn};

/// Sampler flags (method.md §5); the defaults are the settings tuned on the validation split.
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct SamplerArgs {
    /// T: denoising steps [default: 3; 200 with --method released].
    #[arg(long, value_parser = clap::builder::TypedValueParser::map(clap::value_parser!(u64).range(1..=SamplerOptions::MAX_STEPS as u64), |v| v as usize))]
    pub steps: Option<usize>,
    /// σ: re-mask the refiner's tokens whose φ confidence is below this.
    #[arg(long, default_value_t = SamplerOptions::default().sigma, allow_negative_numbers = true)]
    pub sigma: f64,
    /// τ: 0 is greedy; above 0 samples from softmax(logits/τ).
    #[arg(long, default_value_t = SamplerOptions::default().temperature, allow_negative_numbers = true)]
    pub temperature: f64,
    /// The sampler (`--sampler` is the same flag): hybrid (Algorithm 2: sculptor, refiner, φ
    /// re-masking), mask-only (the sculptor alone, confidence-ordered unmasking) or released (the
    /// authors' released sampler: argmax sculptor, argmax refiner, classifier re-masking with
    /// probability (1 − p)·linspace(0.2, 0.9, T); T = 200 unless --steps says).
    #[arg(long, alias = "sampler", default_value = Method::Hybrid.name(), value_parser = names::<Method>(&Method::NAMES))]
    pub method: Method,
    /// Also re-mask faces that are degenerate or repeat an earlier face (hybrid; an addition to
    /// Algorithm 2): true or false.
    #[arg(long, default_value_t = SamplerOptions::default().remask_invalid, action = clap::ArgAction::Set)]
    pub remask_invalid: bool,
    /// With --remask-invalid, also re-mask the faces that would give an edge a third face, keeping
    /// the most confident two; in the last step (nothing re-masked) replace them by the likeliest
    /// grammar-valid face whose edges have room (hybrid; an addition to Algorithm 2): true or false.
    #[arg(long, default_value_t = SamplerOptions::default().edge_rule, action = clap::ArgAction::Set)]
    pub edge_rule: bool,
    /// Commit whole faces the face grammar accepts (hybrid; an addition to Algorithm 2): each face
    /// of the refiner's answer that breaks it becomes the likeliest face that does. The AR baseline
    /// then writes exactly N faces that obey it, in sorted order, each edge on at most two: true or
    /// false.
    #[arg(long, default_value_t = SamplerOptions::default().face_grammar, action = clap::ArgAction::Set)]
    pub face_grammar: bool,
    /// Stop after a step that re-masks nothing (hybrid), before --steps: true or false.
    #[arg(long, default_value_t = SamplerOptions::default().early_stop, action = clap::ArgAction::Set)]
    pub early_stop: bool,
    /// The AR baseline: sample among the K most likely tokens (0: all; with --temperature 0, greedy).
    #[arg(long, default_value_t = 0)]
    pub top_k: usize,
    /// After decoding, keep at most two faces per edge (dropping later faces and repeats): true or
    /// false.
    #[arg(long, default_value_t = SamplerOptions::default().manifold, action = clap::ArgAction::Set)]
    pub manifold: bool,
    /// Weld vertices within this many bins after decoding (0: exact detokenizer).
    #[arg(long, default_value_t = SamplerOptions::default().weld, value_parser = clap::value_parser!(u32).range(0..=SamplerOptions::MAX_WELD as i64))]
    pub weld: u32,
    /// Welding skips a merge that would give an edge a third face: true or false.
    #[arg(long, default_value_t = SamplerOptions::default().manifold_weld, action = clap::ArgAction::Set)]
    pub manifold_weld: bool,
    /// After decoding, move each vertex by up to this many bins per axis to fit the input points
    /// (never flipping a face; 0: off, the vertices stay on the grid).
    #[arg(long, value_name = "BINS", default_value_t = SamplerOptions::default().fit, allow_negative_numbers = true)]
    pub fit: f64,
    /// After decoding, wind the faces consistently and facing the input points' normals (moves no
    /// vertex; false: each face as decoded): true or false.
    #[arg(long, default_value_t = SamplerOptions::default().orient, action = clap::ArgAction::Set)]
    pub orient: bool,
    /// Sample this many meshes (seeds drawn from --seed) and keep the one closest to the input
    /// points (Chamfer distance); costs as many sampler runs [default: 3; 1 with --method released].
    #[arg(long, value_name = "K", value_parser = clap::builder::TypedValueParser::map(clap::value_parser!(u64).range(1..=SamplerOptions::MAX_CANDIDATES as u64), |v| v as usize))]
    pub candidates: Option<usize>,
    /// Which candidates see the input turned about the up axis so that the smallest rectangle
    /// holding it, seen from above, is square to the axes (as the training shapes are; the mesh is
    /// turned back): none, footprint (every one) or alternate (the 2nd, 4th, …).
    #[arg(long, default_value = SamplerOptions::default().turn.name(), value_parser = names::<Turn>(&Turn::NAMES))]
    pub turn: Turn,
}

/// A parser for one of an option's `names` into the model's type (its `FromStr` takes exactly them).
fn names<T>(names: &'static [&'static str]) -> impl clap::builder::TypedValueParser<Value = T>
where
    T: std::str::FromStr + Clone + Send + Sync + 'static,
    T::Err: std::fmt::Debug,
{
    clap::builder::TypedValueParser::map(clap::builder::PossibleValuesParser::new(names), |s: String| {
        s.parse::<T>().expect("PossibleValuesParser passes only the listed names")
    })
}

impl SamplerArgs {
    pub fn options(&self, seed: u64) -> Result<SamplerOptions> {
        let d = SamplerOptions::for_method(self.method);
        let opts = SamplerOptions {
            method: d.method,
            steps: self.steps.unwrap_or(d.steps),
            sigma: self.sigma,
            temperature: self.temperature,
            remask_invalid: self.remask_invalid,
            edge_rule: self.edge_rule,
            face_grammar: self.face_grammar,
            early_stop: self.early_stop,
            top_k: self.top_k,
            seed,
            weld: self.weld,
            manifold_weld: self.manifold_weld,
            manifold: self.manifold,
            fit: self.fit,
            orient: self.orient,
            candidates: self.candidates.unwrap_or(d.candidates),
            turn: self.turn,
        };
        // The ranges clap cannot check (σ, τ and the fit are floats), with the flag's name.
        opts.check().map_err(|e| anyhow::anyhow!("--{} {}", e.name.replace('_', "-"), e.problem))?;
        Ok(opts)
    }
}

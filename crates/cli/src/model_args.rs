//! Arguments shared by the commands that run a trained model: the checkpoint and the sampler.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use candle_core::Device;
use tssr_model::device::DeviceChoice;
use tssr_model::infer::Model;
use tssr_model::tssr::{Method, SamplerOptions};

/// The built-in model (committed under `weights/`, see `weights/README.md`).
pub const BUILTIN_WEIGHTS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../weights/tssr-tiny-v64.safetensors");
/// The built-in model's config (the default of the benchmarks that build random-weight networks).
pub const BUILTIN_CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/tiny-v64.toml");

/// Where the model runs.
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct DeviceArg {
    /// cpu, cuda, cuda:N, or auto (CUDA when this binary has it and a device answers, else cpu).
    #[arg(long, default_value = "auto")]
    pub device: DeviceChoice,
}

impl DeviceArg {
    /// Open the device and say in the log which it is.
    pub fn open(&self) -> Result<Device> {
        let opened = tssr_model::device::open(self.device)?;
        eprintln!("device: {}", opened.description);
        Ok(opened.device)
    }
}

#[derive(clap::Args, Clone, Debug)]
pub struct CheckpointArg {
    /// Model checkpoint (an inference or a training checkpoint). Default: the built-in model.
    #[arg(long, default_value = BUILTIN_WEIGHTS)]
    pub checkpoint: PathBuf,
    #[command(flatten)]
    pub device: DeviceArg,
}

impl CheckpointArg {
    pub fn load(&self) -> Result<Model> {
        load_model(&self.checkpoint, &self.device.open()?)
    }
}

/// Load a model with a hint when the built-in weights are missing.
pub fn load_model(path: &Path, device: &Device) -> Result<Model> {
    if !path.exists() {
        anyhow::bail!("{}: no such checkpoint (train one with `tssr train`, or pass --checkpoint)", path.display());
    }
    Model::load(path, device).with_context(|| format!("cannot load the model from {}", path.display()))
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum MethodArg {
    /// Algorithm 2: sculptor, refiner, φ re-masking.
    Hybrid,
    /// The sculptor alone (confidence-ordered unmasking).
    MaskOnly,
}

/// Sampler flags (method.md §5); the defaults are the settings tuned on the validation split.
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct SamplerArgs {
    /// T: denoising steps.
    #[arg(long, default_value_t = SamplerOptions::default().steps, value_parser = clap::builder::TypedValueParser::map(clap::value_parser!(u64).range(1..=10_000), |v| v as usize))]
    pub steps: usize,
    /// σ: re-mask the refiner's tokens whose φ confidence is below this.
    #[arg(long, default_value_t = SamplerOptions::default().sigma, allow_negative_numbers = true)]
    pub sigma: f64,
    /// τ: 0 is greedy; above 0 samples from softmax(logits/τ).
    #[arg(long, default_value_t = SamplerOptions::default().temperature, allow_negative_numbers = true)]
    pub temperature: f64,
    #[arg(long, value_enum, default_value_t = MethodArg::Hybrid)]
    pub method: MethodArg,
    /// Also re-mask faces that are degenerate or repeat an earlier face (hybrid; an addition to
    /// Algorithm 2): true or false.
    #[arg(long, default_value_t = SamplerOptions::default().remask_invalid, action = clap::ArgAction::Set)]
    pub remask_invalid: bool,
    /// Stop after a step that re-masks nothing (hybrid), before --steps: true or false.
    #[arg(long, default_value_t = SamplerOptions::default().early_stop, action = clap::ArgAction::Set)]
    pub early_stop: bool,
    /// The AR baseline: sample among the K most likely tokens (0: all; with --temperature 0, greedy).
    #[arg(long, default_value_t = 0)]
    pub top_k: usize,
    /// Weld vertices within this many bins after decoding (0: exact detokenizer).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(0..=8))]
    pub weld: u32,
}

impl SamplerArgs {
    pub fn options(&self, seed: u64) -> Result<SamplerOptions> {
        anyhow::ensure!(self.sigma.is_finite(), "--sigma must be a finite number, got {}", self.sigma);
        anyhow::ensure!(
            self.temperature.is_finite() && self.temperature >= 0.0,
            "--temperature must be a finite number ≥ 0, got {}",
            self.temperature
        );
        let method = match self.method {
            MethodArg::Hybrid => Method::Hybrid,
            MethodArg::MaskOnly => Method::MaskOnly,
        };
        Ok(SamplerOptions {
            method,
            steps: self.steps,
            sigma: self.sigma,
            temperature: self.temperature,
            remask_invalid: self.remask_invalid,
            early_stop: self.early_stop,
            top_k: self.top_k,
            seed,
        })
    }
}

//! `--checkpoint` and `--device`: which model, where it runs.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use candle_core::Device;
use tssr_model::DeviceChoice;
use tssr_model::Model;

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
        let opened = tssr_model::open_device(self.device)?;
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

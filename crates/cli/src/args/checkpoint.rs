//! `--checkpoint` and `--device`: which model, where it runs.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use candle_core::Device;
use tssr_model::DeviceChoice;
use tssr_model::Model;

/// `--config` of the benchmarks that build random-weight networks: the built-in model's config.
pub const BUILTIN_CONFIG: &str = "builtin";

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
    /// Model checkpoint: an inference or a training checkpoint, or the authors' released folder.
    /// Default: the built-in model (embedded in this binary).
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    #[command(flatten)]
    pub device: DeviceArg,
}

impl CheckpointArg {
    pub fn load(&self) -> Result<Model> {
        let device = self.device.open()?;
        match &self.checkpoint {
            Some(p) => load_model(p, &device),
            None => Ok(Model::builtin(&device)?),
        }
    }

    /// What the log calls the model.
    pub fn name(&self) -> String {
        match &self.checkpoint {
            Some(p) => p.display().to_string(),
            None => tssr_model::builtin::NAME.to_string(),
        }
    }
}

/// Load a model with a hint when the built-in weights are missing.
pub fn load_model(path: &Path, device: &Device) -> Result<Model> {
    if !path.exists() {
        anyhow::bail!("{}: no such checkpoint (train one with `tssr train`, or pass --checkpoint)", path.display());
    }
    Model::load(path, device).with_context(|| format!("cannot load the model from {}", path.display()))
}

//! `--config NAME|FILE`: a preset or a JSON/TOML config file.

use std::path::PathBuf;

use anyhow::{Context, Result};
use tssr_model::Config;

/// Resolve `--config NAME|FILE` (`builtin`: the built-in model's).
pub fn resolve_config(spec: &str) -> Result<Config> {
    if spec == super::checkpoint::BUILTIN_CONFIG {
        return Ok(tssr_model::Model::builtin(&candle_core::Device::Cpu)?.config().clone());
    }
    if let Some(c) = Config::preset(spec) {
        return Ok(c);
    }
    let path = PathBuf::from(spec);
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!("{spec}: not a preset ({}) and not a readable config file", Config::PRESETS.join(", "))
    })?;
    Config::from_str_any(&text).with_context(|| path.display().to_string())
}

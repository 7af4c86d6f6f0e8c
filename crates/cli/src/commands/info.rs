use std::path::PathBuf;

use anyhow::Result;
use tssr_model::describe_checkpoint;
use tssr_model::parameter_counts;

use crate::args::config::resolve_config;

#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("what").required(true).args(["config", "checkpoint"])))]
pub struct Args {
    /// A preset (tiny, small, paper) or a config file (JSON or TOML).
    #[arg(long)]
    config: Option<String>,
    /// A checkpoint to describe.
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> Result<()> {
    let (config, extra) = match (&a.config, &a.checkpoint) {
        (Some(spec), _) => (resolve_config(spec)?, serde_json::Value::Null),
        (None, Some(p)) => {
            let info = describe_checkpoint(p)?;
            let extra = serde_json::json!({ "file": p, "bytes": info.bytes, "tensors": info.tensors, "metadata": info.metadata });
            (info.config, extra)
        }
        (None, None) => unreachable!("clap requires one of --config, --checkpoint"),
    };
    let params = parameter_counts(&config)?;
    if a.json {
        let mut v = serde_json::json!({ "config": config, "params": params });
        if !extra.is_null() {
            v["checkpoint"] = extra;
        }
        return super::print_json(&v);
    }
    println!("config {}", if config.name.is_empty() { "(unnamed)" } else { &config.name });
    println!("{}", toml::to_string(&config)?);
    println!("parameters: {} total", params["total"]);
    for (k, v) in params.iter().filter(|(k, _)| *k != "total") {
        println!("  {k:<16} {v}");
    }
    if !extra.is_null() {
        println!("checkpoint: {}", serde_json::to_string_pretty(&extra)?);
    }
    Ok(())
}

//! `tssr average`: the element-wise mean of several checkpoints' weights (checkpoint averaging, a
//! uniform "model soup" of one lineage; weights/README.md measures it), an inference checkpoint.

use std::path::{Path, PathBuf};

use anyhow::Result;
use tssr_model::average_weights;

#[derive(clap::Args)]
pub struct Args {
    /// Checkpoints of one network config (training or inference; f16/bf16 exports too).
    #[arg(required = true, num_args = 2..)]
    checkpoints: Vec<PathBuf>,
    /// Inference checkpoint to write (f32; the metadata of the last input, and the inputs).
    #[arg(long)]
    out: PathBuf,
}

pub fn run(a: Args) -> Result<()> {
    let srcs: Vec<&Path> = a.checkpoints.iter().map(PathBuf::as_path).collect();
    let sources = average_weights(&srcs, &a.out)?;
    let named: Vec<String> = sources
        .iter()
        .map(|s| s.step.map_or_else(|| s.path.clone(), |step| format!("{} (step {step})", s.path)))
        .collect();
    eprintln!("the mean of {} checkpoints → {}: {}", sources.len(), a.out.display(), named.join(", "));
    Ok(())
}

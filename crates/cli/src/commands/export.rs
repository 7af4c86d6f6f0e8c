//! `tssr export`: a training checkpoint → a weights-only inference checkpoint (a third of the size).

use std::path::PathBuf;

use anyhow::Result;
use tssr_model::checkpoint::export_weights;
use tssr_model::diffusion::optim::AdamW;

#[derive(clap::Args)]
pub struct Args {
    /// Training (or inference) checkpoint.
    checkpoint: PathBuf,
    /// Inference checkpoint to write.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(a: Args) -> Result<()> {
    let bytes = export_weights(&a.checkpoint, &a.out, &[AdamW::PREFIX])?;
    eprintln!("{} → {} ({:.1} MB, weights only)", a.checkpoint.display(), a.out.display(), bytes as f64 / 1e6);
    Ok(())
}

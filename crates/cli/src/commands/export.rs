//! `tssr export`: a training checkpoint → a weights-only inference checkpoint (a third of the size).

use std::path::PathBuf;

use anyhow::Result;
use candle_core::DType;
use tssr_model::export_weights;

#[derive(clap::Args)]
pub struct Args {
    /// Training (or inference) checkpoint.
    checkpoint: PathBuf,
    /// Inference checkpoint to write.
    #[arg(long)]
    out: PathBuf,
    /// Store the weights as f32, f16 or bf16 (half the size; loading widens them to f32).
    #[arg(long, value_enum, default_value_t = Precision::F32)]
    precision: Precision,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    F32,
    F16,
    Bf16,
}

impl Precision {
    /// The candle dtype.
    pub fn dtype(self) -> DType {
        match self {
            Precision::F32 => DType::F32,
            Precision::F16 => DType::F16,
            Precision::Bf16 => DType::BF16,
        }
    }
}

pub fn run(a: Args) -> Result<()> {
    let bytes = export_weights(&a.checkpoint, &a.out, a.precision.dtype())?;
    eprintln!("{} → {} ({:.1} MB, weights only)", a.checkpoint.display(), a.out.display(), bytes as f64 / 1e6);
    Ok(())
}

//! `tssr import`: the authors' released checkpoint folder (`meshtron_net/`, `point_encoder/`,
//! `tokenizer/`) → a tssr checkpoint that every model command takes (they also take the folder itself).

use std::path::PathBuf;

use anyhow::{Context, Result};
use tssr_model::RopeSemantics;

use super::export::Precision;

#[derive(clap::Args)]
pub struct Args {
    /// The released checkpoint folder (as downloaded from the authors' Hugging Face repo).
    folder: PathBuf,
    /// The tssr checkpoint to write.
    #[arg(long)]
    out: PathBuf,
    /// Weights dtype to write [default: the dtype the released network was stored in].
    #[arg(long, value_enum)]
    precision: Option<Precision>,
    /// What the RoPE tables do: `rotation` (the module as written) or `released-eval` (the release's
    /// eval script casts the tables to bf16, keeping cos only: use it to reproduce their numbers).
    #[arg(long, value_enum, default_value_t = RopeArg::Rotation)]
    rope: RopeArg,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum RopeArg {
    Rotation,
    ReleasedEval,
}

pub fn run(a: Args) -> Result<()> {
    let semantics = match a.rope {
        RopeArg::Rotation => RopeSemantics::Rotation,
        RopeArg::ReleasedEval => RopeSemantics::ReleasedEval,
    };
    let done = tssr_model::official::import(&a.folder, &a.out, semantics, a.precision.map(Precision::dtype))
        .with_context(|| format!("cannot import {}", a.folder.display()))?;
    eprintln!(
        "{} → {} ({} tensors, {:.2} M parameters, {} → {}, {:.1} MB)",
        a.folder.display(),
        a.out.display(),
        done.tensors,
        done.parameters as f64 / 1e6,
        done.source_dtype,
        done.dtype,
        done.bytes as f64 / 1e6
    );
    Ok(())
}

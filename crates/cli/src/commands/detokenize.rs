use std::path::PathBuf;

use anyhow::Result;
use tssr_mesh::io::write_mesh;
use tssr_mesh::tokenizer::{detokenize, text::read_tokens, DecodeOptions, Vocab};

#[derive(clap::Args)]
pub struct Args {
    /// Token file (one face per line, 9 integers).
    tokens: PathBuf,
    /// Quantisation bins per axis (V).
    #[arg(long)]
    bins: u32,
    /// Merge vertices within this many bins before dropping degenerate faces (0 = exact).
    #[arg(long, default_value_t = 0)]
    weld: u32,
    /// With --weld: skip a merge that would give an edge a third face: true or false (as on
    /// `generate`, but off by default here, where the default is the exact detokenizer).
    #[arg(long, default_value_t = false, action = clap::ArgAction::Set)]
    manifold_weld: bool,
    /// Mesh to write (obj, ply, glb), in the normalised frame, z up.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(a: Args) -> Result<()> {
    let vocab = Vocab::new(a.bins)?;
    let seq = read_tokens(&a.tokens)?;
    let mesh = detokenize(seq.as_slice(), vocab, &DecodeOptions::welding(a.weld, a.manifold_weld));
    write_mesh(&a.out, &mesh)?;
    eprintln!(
        "{}: {} faces in, {} faces out → {}",
        a.tokens.display(),
        seq.num_faces(),
        mesh.num_faces(),
        a.out.display()
    );
    Ok(())
}

use std::path::PathBuf;

use anyhow::Result;
use tssr_mesh::tokenizer::{text::write_tokens, tokenize, TokenizerOptions, Vocab};

use crate::args::input::{MeshInput, Up};

#[derive(clap::Args)]
pub struct Args {
    /// Mesh file (obj, ply, stl, off, gltf, glb).
    mesh: PathBuf,
    /// Quantisation bins per axis (V).
    #[arg(long)]
    bins: u32,
    /// The input's up axis.
    #[arg(long, value_enum, default_value_t = Up::Y)]
    up: Up,
    /// The coordinates are already in the normalised [-0.5, 0.5] frame (as `detokenize` writes them).
    #[arg(long)]
    no_normalize: bool,
    /// Token file to write (one face per line, 9 integers).
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    input: MeshInput,
}

pub fn run(a: Args) -> Result<()> {
    let vocab = Vocab::new(a.bins)?;
    let mesh = a.input.read(&a.mesh)?;
    let opts = TokenizerOptions { vocab, up: a.up.into(), normalize: !a.no_normalize };
    let t = tokenize(&mesh, &opts).map_err(|e| e.at(&a.mesh))?;
    write_tokens(&a.out, &t.tokens)?;
    let r = t.report;
    eprintln!(
        "{}: {} faces → {} faces, {} tokens (merged {} vertices, dropped {} degenerate + {} duplicate faces, {} unreferenced vertices) → {}",
        a.mesh.display(),
        mesh.num_faces(),
        t.tokens.num_faces(),
        t.tokens.len(),
        r.merged_vertices,
        r.degenerate_faces,
        r.duplicate_faces,
        r.unreferenced_vertices,
        a.out.display()
    );
    Ok(())
}

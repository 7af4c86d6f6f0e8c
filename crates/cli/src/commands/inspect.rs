use std::path::PathBuf;

use anyhow::Result;
use tssr_mesh::topology::topology;

use crate::args::input::MeshInput;

#[derive(clap::Args)]
pub struct Args {
    /// Mesh file (obj, ply, stl, off, gltf, glb).
    mesh: PathBuf,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    input: MeshInput,
}

pub fn run(a: Args) -> Result<()> {
    let mesh = a.input.read(&a.mesh)?;
    let r = topology(&mesh);
    if a.json {
        return super::print_json(&r);
    }
    let b = mesh.bbox();
    println!("{}", a.mesh.display());
    println!("  faces              {}", r.faces);
    println!("  vertices           {}", r.vertices);
    println!("  components         {}", r.components);
    println!("  boundary edges     {}", r.boundary_edges);
    println!("  non-manifold edges {}", r.non_manifold_edges);
    println!("  degenerate faces   {}", r.degenerate_faces);
    println!("  misoriented edges  {}", r.misoriented_edges);
    println!("  watertight         {}", if r.watertight { "yes" } else { "no" });
    println!("  bounding box       {:.4?} .. {:.4?}", b.min, b.max);
    Ok(())
}

use std::path::PathBuf;

use anyhow::Result;
use tssr_mesh::io::read_points;
use tssr_mesh::render::{render_panels, Item, Panel, RenderOptions};

use tssr_mesh::tokenizer::UpAxis;

use crate::args::input::{MeshInput, Up};

#[derive(clap::Args)]
pub struct Args {
    /// Mesh file (obj, ply, stl, off, gltf, glb).
    mesh: PathBuf,
    /// Input points to show beside the mesh (.ply or .xyz), in the mesh's frame.
    #[arg(long)]
    points: Option<PathBuf>,
    /// Overlay the triangle edges.
    #[arg(long)]
    wire: bool,
    /// Number of views around the object (1-8).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=8))]
    views: u32,
    /// Panel size in pixels.
    #[arg(long, default_value_t = 512, value_parser = clap::value_parser!(u32).range(64..=4096))]
    size: u32,
    /// The input's up axis.
    #[arg(long, value_enum, default_value_t = Up::Y)]
    up: Up,
    /// PNG to write.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    input: MeshInput,
}

pub fn run(a: Args) -> Result<()> {
    let up = UpAxis::from(a.up);
    let mesh = up.mesh_to_internal(&a.input.read(&a.mesh)?)?;
    let points = match &a.points {
        Some(p) => Some(up.cloud_to_internal(&read_points(p)?)?),
        None => None,
    };
    let mut panels = Vec::new();
    if let Some(c) = &points {
        panels.push(Panel { item: Item::Points(c), caption: format!("input: {} points", c.len()) });
    }
    panels.push(Panel { item: Item::Mesh(&mesh), caption: format!("{} faces", mesh.num_faces()) });
    let opts = RenderOptions { width: a.size, height: a.size, wireframe: a.wire, views: a.views, ..Default::default() };
    render_panels(&panels, &opts).save_png(&a.out)?;
    eprintln!("{} → {}", a.mesh.display(), a.out.display());
    Ok(())
}

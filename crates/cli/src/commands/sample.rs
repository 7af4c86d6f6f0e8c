use std::path::PathBuf;

use anyhow::Result;
use tssr_mesh::io::write_points;
use tssr_mesh::pointcloud::{farthest_point_sample, sample_points};

use crate::args::input::MeshInput;

#[derive(clap::Args)]
pub struct Args {
    /// Mesh file (obj, ply, stl, off, gltf, glb).
    mesh: PathBuf,
    /// Number of points.
    #[arg(long)]
    points: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Farthest-point down-sampling from `--oversample` × points area-uniform samples.
    #[arg(long)]
    fps: bool,
    /// Oversampling factor for --fps.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u64).range(1..=64))]
    oversample: u64,
    /// Point file to write (.ply with normals, or .xyz text).
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    input: MeshInput,
}

pub fn run(a: Args) -> Result<()> {
    anyhow::ensure!(a.points > 0, "--points must be at least 1");
    let mesh = a.input.read(&a.mesh)?;
    let cloud = if a.fps {
        let dense = sample_points(&mesh, a.points * a.oversample as usize, a.seed).map_err(|e| e.at(&a.mesh))?;
        farthest_point_sample(&dense, a.points, a.seed)
    } else {
        sample_points(&mesh, a.points, a.seed).map_err(|e| e.at(&a.mesh))?
    };
    write_points(&a.out, &cloud)?;
    eprintln!("{}: {} points → {}", a.mesh.display(), cloud.len(), a.out.display());
    Ok(())
}

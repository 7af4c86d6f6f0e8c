use std::path::PathBuf;

use anyhow::Result;
use tssr_mesh::shapes::{write_dataset, Family, ShapeOptions, Yaw};

use crate::args::input::Up;

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum YawArg {
    None,
    Quarter,
    Free,
}

#[derive(clap::Args)]
pub struct Args {
    /// Number of shapes.
    #[arg(long)]
    count: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output directory (OBJ files and manifest.json).
    #[arg(long)]
    out: PathBuf,
    /// Comma-separated families (default: all). See the shapes module docs for the list.
    #[arg(long, value_delimiter = ',')]
    families: Vec<String>,
    #[arg(long, default_value_t = 12)]
    min_faces: usize,
    #[arg(long, default_value_t = 800)]
    max_faces: usize,
    /// Rotation about the up axis: none, quarter (multiples of 90°) or free.
    #[arg(long, value_enum, default_value_t = YawArg::Free)]
    yaw: YawArg,
    /// Up axis of the written files.
    #[arg(long, value_enum, default_value_t = Up::Y)]
    up: Up,
}

pub fn run(a: Args) -> Result<()> {
    anyhow::ensure!(a.min_faces <= a.max_faces, "--min-faces must not exceed --max-faces");
    let families = a.families.iter().map(|f| f.parse::<Family>()).collect::<Result<Vec<_>, _>>()?;
    let yaw = match a.yaw {
        YawArg::None => Yaw::None,
        YawArg::Quarter => Yaw::Quarter,
        YawArg::Free => Yaw::Free,
    };
    let opts = ShapeOptions { families, min_faces: a.min_faces, max_faces: a.max_faces, yaw };
    super::create_dir(&a.out)?;
    let manifest = write_dataset(&a.out, a.count, a.seed, &opts, a.up == Up::Y)?;
    eprintln!("wrote {} shapes to {} (manifest.json)", manifest.shapes.len(), a.out.display());
    Ok(())
}

use std::path::PathBuf;

use anyhow::Result;
use tssr_mesh::metrics::{compute, MetricOptions};

use crate::args::input::MeshInput;

#[derive(clap::Args)]
pub struct Args {
    /// Predicted mesh.
    pred: PathBuf,
    /// Ground-truth mesh (its bounding box defines the [-1, 1] frame).
    gt: PathBuf,
    /// Samples per surface.
    #[arg(long, default_value_t = 10_000)]
    points: usize,
    /// F1 threshold in the [-1, 1] frame.
    #[arg(long, default_value_t = 0.02)]
    tau: f64,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print JSON (keys hd cd_l1 cd_l2 nc f1).
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    input: MeshInput,
}

pub fn run(a: Args) -> Result<()> {
    anyhow::ensure!(a.points > 0, "--points must be at least 1");
    anyhow::ensure!(a.tau > 0.0 && a.tau.is_finite(), "--tau must be a positive number");
    let pred = a.input.read(&a.pred)?;
    let gt = a.input.read(&a.gt)?;
    let m = compute(&pred, &gt, &MetricOptions { points: a.points, tau: a.tau, seed: a.seed })
        .map_err(|e| anyhow::anyhow!("{} vs {}: {e}", a.pred.display(), a.gt.display()))?;
    if a.json {
        return super::print_json(&m);
    }
    println!(
        "HD {:.5}  CD-L1 {:.5}  CD-L2(x1e3) {:.5}  NC {:.4}  F1@{} {:.4}  facing {:.4}",
        m.hd, m.cd_l1, m.cd_l2, m.nc, a.tau, m.f1, m.facing
    );
    Ok(())
}

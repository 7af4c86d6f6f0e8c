//! The main job on built-in data, with no download: the built-in model (`weights/`) generates meshes
//! for held-out procedural shapes and the example meshes, written as OBJ, side-by-side PNGs
//! (input points | generated | ground truth), all of them on one page (sheet.png) and a metrics table — an `eval` report directory.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use tssr_mesh::io::read_mesh;
use tssr_mesh::tokenizer::UpAxis;
use tssr_model::{procedural_cases, trained_distribution, Case, EvalOptions, FaceStrategy, HeldOut};

use crate::args::{checkpoint::CheckpointArg, sampler::SamplerArgs};
use crate::report::Report;

#[derive(clap::Args)]
pub struct Args {
    /// Output directory.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    #[command(flatten)]
    checkpoint: CheckpointArg,
    /// Number of held-out procedural shapes.
    #[arg(long, default_value_t = 5)]
    shapes: usize,
    /// Directory of example meshes (.obj, y up; held out from training); skipped when absent.
    #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples"))]
    examples: PathBuf,
    #[command(flatten)]
    sampler: SamplerArgs,
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

pub fn run(a: Args) -> Result<()> {
    let start = Instant::now();
    let opts = EvalOptions {
        strategy: FaceStrategy::S1,
        sampler: a.sampler.options(a.seed)?,
        seed: a.seed,
        metric_points: 10_000,
    };
    let model = a.checkpoint.load()?;
    let (shapes, _) = trained_distribution(&model);
    let mut cases = procedural_cases(a.shapes, HeldOut::Test { first: 0 }, &shapes)?;
    if a.examples.is_dir() {
        for f in tssr_model::data::mesh_files(&a.examples)? {
            let name = f.file_stem().map(|s| s.to_string_lossy().replace("__", "_")).unwrap_or_default();
            cases.push(Case { name, mesh: read_mesh(&f)?, up: UpAxis::Y });
        }
    } else {
        eprintln!("note: {} not found; only procedural shapes are used", a.examples.display());
    }
    eprintln!(
        "built-in model {} ({} training steps), T = {}, σ = {}: {} inputs",
        a.checkpoint.name(),
        model.trained_steps().map_or("?".into(), |s| s.to_string()),
        opts.sampler.steps,
        opts.sampler.sigma,
        cases.len()
    );
    let mut report = Report::new(&a.out, true, cases.len())?;
    report.evaluate_all(&model, &cases, &opts)?;
    let (_, md) = report.finish("TSSR tiny (built-in)", &opts, "tssr demo: the built-in model on held-out inputs")?;
    println!("{md}");
    println!(
        "wrote {}/{{*.obj, *.png, sheet.png, report.md, report.json, report.csv, index.html}} in {:.0} s",
        a.out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

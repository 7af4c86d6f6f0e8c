//! `tssr eval`: a model on held-out procedural shapes or a folder of meshes, measured as in
//! method.md §6 and written as a report directory (CSV, JSON, Markdown, HTML with renders).

use std::path::PathBuf;

use anyhow::{Context, Result};
use tssr_mesh::shapes::ShapeOptions;
use tssr_mesh::tokenizer::Vocab;
use tssr_model::data::Split;
use tssr_model::TrainSettings;
use tssr_model::{folder_cases, procedural_cases, trained_distribution, Case, EvalOptions, FaceStrategy, HeldOut};
use tssr_model::{EditTask, Model};

use crate::args::input::Up;
use crate::args::{checkpoint::CheckpointArg, sampler::SamplerArgs};
use crate::report::edit::EditReport;
use crate::report::Report;

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum StrategyArg {
    /// The ground truth's face count.
    S1,
    /// The ground truth's count ± up to 5%.
    S2,
    /// One constant count (--constant-faces).
    S3,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum TaskArg {
    /// Generate each mesh from its point cloud (method.md §6).
    Generate,
    /// Regenerate a random box of 10–40 % of the faces, the rest kept (method.md §5.3).
    Inpaint,
    /// Generate the faces beyond a random plane from their side's points, the rest kept.
    Complete,
}

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    checkpoint: CheckpointArg,
    /// What is evaluated: generation, or an edit (then the report is edit.md, edit.csv, edit.json,
    /// an OBJ and a PNG per case; the face-count strategy does not apply).
    #[arg(long, value_enum, default_value_t = TaskArg::Generate)]
    task: TaskArg,
    /// `procedural:N[:FIRST]` (N held-out test shapes from index FIRST, drawn like the run's training
    /// shapes), `validation:N` (N held-out validation shapes, for tuning: disjoint from the test
    /// shapes) or a directory of meshes (its held-out split unless --split all).
    #[arg(long, default_value = "procedural:100")]
    data: String,
    /// Report directory.
    #[arg(long)]
    out: PathBuf,
    #[arg(long, value_enum, default_value_t = StrategyArg::S1)]
    strategy: StrategyArg,
    /// The count of strategy s3 (default: the model's training face limit).
    #[arg(long)]
    constant_faces: Option<usize>,
    #[command(flatten)]
    sampler: SamplerArgs,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// For a directory: which files (the split the training run used, 1 in --holdout-every).
    #[arg(long, value_enum, default_value_t = SplitArg::HeldOut)]
    split: SplitArg,
    /// For a directory: the split's modulus (default: the checkpoint's, else 10).
    #[arg(long)]
    holdout_every: Option<u64>,
    /// For a directory: the meshes' up axis.
    #[arg(long, value_enum, default_value_t = Up::Y)]
    up: Up,
    /// Samples per surface for the metrics.
    #[arg(long, default_value_t = 10_000)]
    metric_points: usize,
    /// Skip the PNG renders (the sheet too).
    #[arg(long)]
    no_renders: bool,
    /// Also put the first N cases' renders (input points | generated | ground truth, one view
    /// each) on one page, sheet.png (0: none).
    #[arg(long, value_name = "N", default_value_t = 16)]
    sheet: usize,
    /// Name of the method in the tables.
    #[arg(long, default_value = "TSSR (tssr)")]
    label: String,
    /// Procedural and validation shapes (and a directory's meshes): at most this many faces
    /// (default: the run's training limit), e.g. to compare models trained to different limits on
    /// the same shapes. At most the model's max_faces.
    #[arg(long)]
    max_faces: Option<usize>,
    /// Procedural and validation shapes: yaw none, quarter or free (default: the run's).
    #[arg(long)]
    yaw: Option<tssr_mesh::shapes::Yaw>,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum SplitArg {
    HeldOut,
    All,
}

pub fn run(a: Args) -> Result<()> {
    let opts_sampler = a.sampler.options(a.seed)?;
    anyhow::ensure!(a.metric_points > 0, "--metric-points must be at least 1");
    let model = a.checkpoint.load()?;
    let (mut shapes, settings) = trained_distribution(&model);
    if let Some(m) = a.max_faces {
        model.check_faces(tssr_mesh::tokenizer::FaceCount::new(m)?).map_err(|e| anyhow::anyhow!("--max-faces: {e}"))?;
        shapes.max_faces = m;
    }
    if let Some(y) = a.yaw {
        shapes.yaw = y;
    }
    let strategy = match a.strategy {
        StrategyArg::S1 => FaceStrategy::S1,
        StrategyArg::S2 => FaceStrategy::S2,
        StrategyArg::S3 => {
            let n = a.constant_faces.unwrap_or(shapes.max_faces);
            anyhow::ensure!(n >= 1, "--constant-faces must be at least 1");
            model
                .check_faces(tssr_mesh::tokenizer::FaceCount::new(n)?)
                .map_err(|e| anyhow::anyhow!("--constant-faces: {e}"))?;
            FaceStrategy::S3(n)
        }
    };
    let cases = cases(&a, &model, &shapes, settings.as_ref())?;
    anyhow::ensure!(!cases.is_empty(), "{}: no meshes to evaluate", a.data);

    let opts = EvalOptions { strategy, sampler: opts_sampler, seed: a.seed, metric_points: a.metric_points };
    let steps = model.trained_steps().map_or(String::new(), |s| format!(", {s} training steps"));
    let edit = match a.task {
        TaskArg::Generate => None,
        TaskArg::Inpaint => Some((EditTask::Inpaint, "in-painting")),
        TaskArg::Complete => Some((EditTask::Complete, "completion")),
    };
    if let Some((task, name)) = edit {
        let title = format!("{} {name} on {}{steps}", a.label, a.data);
        let md = crate::report::edit::evaluate_edits(
            &model,
            &cases,
            task,
            &opts,
            &EditReport { dir: &a.out, renders: !a.no_renders, label: &a.label, title: &title },
        )?;
        println!("{md}");
        eprintln!("wrote {}/{{edit.md, edit.csv, edit.json, *.obj, *.png}}", a.out.display());
        return Ok(());
    }
    let mut report = Report::new(&a.out, !a.no_renders, a.sheet)?;
    report.evaluate_all(&model, &cases, &opts)?;
    let title = format!("{} on {}{steps}", a.label, a.data);
    let (_, md) = report.finish(&a.label, &opts, &title)?;
    println!("{md}");
    eprintln!("wrote {}/{{report.md, report.csv, report.json, index.html, *.obj, *.png, sheet.png}}", a.out.display());
    Ok(())
}

fn cases(a: &Args, model: &Model, shapes: &ShapeOptions, settings: Option<&TrainSettings>) -> Result<Vec<Case>> {
    if let Some(n) = a.data.strip_prefix("validation:") {
        let n: usize = n.parse().with_context(|| format!("--data {}: {n:?} is not a number", a.data))?;
        anyhow::ensure!(n >= 1, "--data {}: N must be at least 1", a.data);
        return Ok(procedural_cases(n, HeldOut::Validation, shapes)?);
    }
    if let Some(spec) = a.data.strip_prefix("procedural:") {
        let parts: Vec<&str> = spec.split(':').collect();
        let parse = |s: &str| s.parse::<u64>().with_context(|| format!("--data {}: {s:?} is not a number", a.data));
        let (n, first) = match parts.as_slice() {
            [n] => (parse(n)?, 0),
            [n, f] => (parse(n)?, parse(f)?),
            _ => anyhow::bail!("--data {}: expected procedural:N or procedural:N:FIRST", a.data),
        };
        anyhow::ensure!(n >= 1, "--data {}: N must be at least 1", a.data);
        return Ok(procedural_cases(n as usize, HeldOut::Test { first }, shapes)?);
    }
    let dir = PathBuf::from(&a.data);
    let every = a.holdout_every.or(settings.map(|s| s.data.holdout_every)).unwrap_or(10);
    let split = match a.split {
        SplitArg::HeldOut => Split::HeldOut { every },
        SplitArg::All => Split::Training { every: 0 },
    };
    let vocab = Vocab::new(model.config().bins)?;
    let (cases, scan) = folder_cases(&dir, a.up.into(), vocab, shapes.max_faces, split)?;
    eprintln!(
        "{}: {} meshes kept, {} over {} faces skipped, {} in the other part of the split, {} unreadable",
        dir.display(),
        cases.len(),
        scan.over_limit,
        shapes.max_faces,
        scan.held_out,
        scan.unreadable.len()
    );
    for u in scan.unreadable.iter().take(5) {
        eprintln!("  unreadable: {u}");
    }
    Ok(cases)
}

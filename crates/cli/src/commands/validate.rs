//! `tssr validate`: a checkpoint's held-out masked-token loss and accuracy (the training log's
//! validation score, on the run's own validation items), and the same with every shape's point
//! cloud swapped for another shape's: the quality issue's "is the point cloud used?" diagnostic. A
//! model that reads its input loses accuracy on the swapped clouds; one whose conditioning is the
//! bottleneck barely does.

use anyhow::Result;
use serde::Serialize;
use tssr_model::data::{with_clouds_shifted, DataOptions};
use tssr_model::{trained_distribution, TrainSettings, Validation};

use crate::args::checkpoint::CheckpointArg;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    checkpoint: CheckpointArg,
    /// Validation shapes, at least 2 (default: as many as the run validated on).
    #[arg(long)]
    items: Option<usize>,
    /// Draw the shapes' clouds, augmentation and masks from this seed instead of the run's: scores
    /// checkpoints of different runs (or an average, which carries its last input's settings) on
    /// the same shapes, those of the run with this seed.
    #[arg(long, value_name = "SEED")]
    run_seed: Option<u64>,
    /// Print the result as JSON.
    #[arg(long)]
    json: bool,
}

/// What `--json` prints.
#[derive(Serialize)]
struct Scores {
    items: usize,
    /// Whether the items are the training run's (its seed, face limit and augmentation), read from
    /// the checkpoint; else default settings at the model's face limit.
    from_run: bool,
    /// The seed the shapes and masks were drawn from (the run's, or `--run-seed`).
    seed: u64,
    own_clouds: Validation,
    swapped_clouds: Validation,
}

pub fn run(a: Args) -> Result<()> {
    let model = a.checkpoint.load()?;
    let (_, settings) = trained_distribution(&model);
    let from_run = settings.is_some();
    let mut settings = settings.unwrap_or_else(|| TrainSettings {
        data: DataOptions { max_faces: model.config().max_faces, ..Default::default() },
        ..Default::default()
    });
    let run_seed = settings.seed;
    settings.seed = a.run_seed.unwrap_or(run_seed);
    let n = a.items.unwrap_or(settings.validation_items);
    anyhow::ensure!(n >= 2, "--items must be at least 2 (the swap needs another shape's cloud), got {n}");
    let items = settings.validation_items(model.config(), n)?;
    let net = model.network();
    let own = net.validation(&items, settings.seed, net.device())?;
    let swapped = net.validation(&with_clouds_shifted(&items), settings.seed, net.device())?;
    let scores = Scores { items: n, from_run, seed: settings.seed, own_clouds: own, swapped_clouds: swapped };
    if a.json {
        return super::print_json(&scores);
    }
    let seed = match a.run_seed {
        Some(s) if s != run_seed => format!("seed {s} given, the run's {run_seed}"),
        _ => format!("seed {}", settings.seed),
    };
    let whose = match from_run {
        true => format!("the run's ({seed}, at most {} faces)", settings.data.max_faces),
        false => {
            format!("default settings, at most {} faces: the checkpoint holds no run settings", settings.data.max_faces)
        }
    };
    println!("{}: {n} validation shapes, {whose}", a.checkpoint.name());
    println!("  own point clouds      loss {:.4}  accuracy {:.4}", own.mask_loss, own.masked_accuracy);
    println!(
        "  clouds swapped        loss {:.4}  accuracy {:.4}  ({:+.4})",
        swapped.mask_loss,
        swapped.masked_accuracy,
        swapped.masked_accuracy - own.masked_accuracy
    );
    Ok(())
}

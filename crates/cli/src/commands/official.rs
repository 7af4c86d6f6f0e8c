//! `tssr official …`: tools for the authors' released checkpoint (official-format.md): `replay`
//! computes a fixture's official outputs and compares them with the recorded ones; `random` writes a
//! random-weight checkpoint in the released layout (the 2B size by default) for tests and benchmarks.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use tssr_model::official::compare::compare;
use tssr_model::official::fixture::Store;
use tssr_model::official::replay::{replay, Forcing};

#[derive(clap::Subcommand)]
pub enum Official {
    /// Compute every output of a fixture folder (`official/`, `inputs.safetensors`, `manifest.json`)
    /// and, where `outputs.safetensors` is there, compare with it (official-format.md §8; exit 1 outside
    /// the tolerances).
    Replay(ReplayArgs),
    /// Write a random-weight checkpoint in the released layout: the 2B network (with an assumed point
    /// encoder: the release's encoder config is unknown) or the configs of a given released folder.
    Random(RandomArgs),
}

#[derive(clap::Args)]
pub struct RandomArgs {
    /// The folder to write (`meshtron_net/`, `point_encoder/`, `tokenizer/`).
    out: PathBuf,
    /// Take the three config files from this released folder instead of the 2B ones.
    #[arg(long)]
    configs_from: Option<PathBuf>,
    /// Weights dtype on disk.
    #[arg(long, value_enum, default_value_t = RandomPrecision::Bf16)]
    precision: RandomPrecision,
    /// Seed of the weights.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum RandomPrecision {
    Bf16,
    F32,
}

#[derive(clap::Args)]
pub struct ReplayArgs {
    /// The fixture folder.
    fixture: PathBuf,
    /// The safetensors file to write the computed outputs to (same names, shapes and dtypes).
    #[arg(long)]
    out: PathBuf,
    /// How the recorded sampler runs are replayed: `teacher` (each step from the recorded previous
    /// one, official-format.md §6.2) or `free` (our own steps with the recorded re-mask draws).
    /// Default: teacher where the recorded trajectory is there, else free.
    #[arg(long, value_enum)]
    forcing: Option<ForcingArg>,
    /// Print the comparison as JSON instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum ForcingArg {
    Teacher,
    Free,
}

pub fn run(o: Official) -> Result<()> {
    match o {
        Official::Replay(a) => run_replay(a),
        Official::Random(a) => run_random(a),
    }
}

fn run_random(a: RandomArgs) -> Result<()> {
    use tssr_model::official::random::{write, ReleasedConfigs};
    let configs = match &a.configs_from {
        Some(dir) => ReleasedConfigs::from_folder(dir)?,
        None => ReleasedConfigs::released_2b(),
    };
    let dtype = match a.precision {
        RandomPrecision::Bf16 => candle_core::DType::BF16,
        RandomPrecision::F32 => candle_core::DType::F32,
    };
    let started = std::time::Instant::now();
    let w = write(&a.out, &configs, dtype, a.seed).with_context(|| format!("cannot write {}", a.out.display()))?;
    eprintln!(
        "{}: {} tensors, {} parameters ({dtype:?}) + {} complex RoPE entries, {:.2} GB in {:.1} s",
        a.out.display(),
        w.tensors,
        w.parameters,
        w.complex,
        w.bytes as f64 / 1e9,
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

fn run_replay(a: ReplayArgs) -> Result<()> {
    let forcing = a.forcing.map(|f| match f {
        ForcingArg::Teacher => Forcing::Teacher,
        ForcingArg::Free => Forcing::Free,
    });
    let started = std::time::Instant::now();
    let r = replay(&a.fixture, forcing).with_context(|| format!("cannot replay {}", a.fixture.display()))?;
    r.write(&a.out)?;
    eprintln!(
        "{}: {} outputs computed in {:.1} s → {} ({} left out by official-format.md §8: *_inter_*, *_rope_*, *_gap, samp_h)",
        a.fixture.display(),
        r.tensors.len(),
        started.elapsed().as_secs_f64(),
        a.out.display(),
        r.excluded.len()
    );
    if let Some(f) = r.forcing {
        eprintln!("sampler replayed {}", if f == Forcing::Teacher { "teacher-forced" } else { "free-running" });
    }
    if !r.read_from_outputs.is_empty() {
        let names: Vec<&str> = r.read_from_outputs.iter().map(String::as_str).collect();
        eprintln!("recorded tensors read from outputs.safetensors as inputs: {}", names.join(", "));
    }
    let outputs = a.fixture.join(tssr_model::official::fixture::OUTPUTS);
    let comparisons = if outputs.exists() { compare(&r, &Store::open(&outputs)?) } else { Vec::new() };
    if a.json {
        let json = serde_json::json!({
            "computed": r.tensors.len(),
            "unknown": r.unknown,
            "comparisons": comparisons,
        });
        println!("{}", serde_json::to_string_pretty(&json)?);
    } else if !comparisons.is_empty() {
        println!("| output | rule | max abs diff | compared | near ties | mismatched | |");
        println!("|---|---|---:|---:|---:|---:|---|");
        for c in &comparisons {
            let verdict = match (&c.problem, c.ok) {
                (Some(p), _) => format!("FAIL: {p}"),
                (None, true) => "ok".into(),
                (None, false) => "FAIL".into(),
            };
            println!(
                "| {} | {} | {:.2e} | {} | {} | {} | {verdict} |",
                c.name, c.rule, c.max_abs, c.compared, c.near_ties, c.mismatched
            );
        }
    }
    let failed: Vec<&str> = comparisons.iter().filter(|c| !c.ok).map(|c| c.name.as_str()).collect();
    let not_recorded = r.tensors.keys().filter(|n| !comparisons.iter().any(|c| &c.name == *n)).count();
    if outputs.exists() {
        eprintln!(
            "{} of {} compared outputs within official-format.md §8's tolerances{}",
            comparisons.len() - failed.len(),
            comparisons.len(),
            if not_recorded > 0 {
                format!(" ({not_recorded} computed outputs not in outputs.safetensors)")
            } else {
                String::new()
            }
        );
    } else {
        eprintln!("no outputs.safetensors in {}: nothing compared", a.fixture.display());
    }
    if !r.unknown.is_empty() {
        bail!("the manifest lists outputs the replay cannot compute: {}", r.unknown.join(", "));
    }
    if !failed.is_empty() {
        bail!("outside the tolerances: {}", failed.join(", "));
    }
    Ok(())
}

//! `tssr train`: decoupled training (method.md §4, Algorithm 1) on procedural shapes and/or folders of
//! meshes, with a progress bar, a JSONL log, a loss-curve PNG and atomic checkpoints every K steps and
//! on Ctrl-C / SIGTERM; `--resume` continues a run bit-identically.
//!
//! A run directory holds `checkpoint.safetensors` (weights + AdamW state + step + settings),
//! `snapshots/step-NNNNNNNN.safetensors` (weights only), `log.jsonl`, `loss.png` and `run.json`.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use tssr_mesh::shapes::{Family, Yaw};
use tssr_model::data::{Curriculum, DataOptions, Source};
use tssr_model::TrainOptions;
use tssr_model::{AdamWConfig, Cooldown};
use tssr_model::{LogLine, RunDir, Schedule, ScheduleChange};
use tssr_model::{TrainSettings, Trainer};

use crate::args::config::resolve_config;
use crate::args::input::Up;

#[derive(clap::Args)]
pub struct Args {
    /// Run directory (created; holds checkpoints, snapshots, log and plot).
    #[arg(long)]
    out: PathBuf,
    /// Continue the run in --out from its checkpoint, with its stored settings and schedule.
    #[arg(long)]
    resume: bool,
    // The schedule: stored with the run; with --resume each flag given changes it (said in the log).
    /// Train until this many steps in total (a resumed run counts its earlier steps). Default: 10000.
    #[arg(long)]
    steps: Option<u64>,
    /// Write the checkpoint every this many steps (and on Ctrl-C / SIGTERM, and at the end): a crash
    /// loses at most this many steps. Default: 100.
    #[arg(long)]
    checkpoint_every: Option<u64>,
    /// Keep a weights-only snapshot every this many steps (0: none). Default: 1000.
    #[arg(long)]
    snapshot_every: Option<u64>,
    /// Score the held-out validation shapes every this many steps (0: never). Default: 250.
    #[arg(long)]
    val_every: Option<u64>,
    /// Print a plain log line every this many steps when stderr is not a terminal. Default: 25.
    #[arg(long)]
    log_every: Option<u64>,
    /// Stop (with a checkpoint) after this many minutes of training in each invocation, even
    /// before --steps; `--resume` continues.
    #[arg(long)]
    minutes: Option<f64>,
    /// Decay the learning rate linearly over the last STEPS steps before --steps, to FRACTION of it
    /// (default 0.1): `STEPS[:FRACTION]`. Allowed with --resume (it changes no earlier step).
    #[arg(long)]
    cooldown: Option<String>,
    #[command(flatten)]
    device: crate::args::checkpoint::DeviceArg,
    #[command(flatten)]
    settings: SettingsArgs,
}

/// Which network to train.
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ModelKind {
    /// The TSSR denoiser of --config.
    #[default]
    Tssr,
    /// The autoregressive baseline, sized to --config's parameter count (within 10 %).
    Ar,
}

/// The settings of a new run. With `--resume` they come from the checkpoint, so none may be given
/// (each conflicts with `--resume`: clap refuses it by name).
#[derive(clap::Args, Default)]
struct SettingsArgs {
    /// Model config: a preset name (tiny, small, paper) or a JSON/TOML file. Default: tiny.
    #[arg(long, conflicts_with = "resume")]
    config: Option<String>,
    /// The network: tssr, or ar (the autoregressive baseline matched to --config). Default: tssr.
    #[arg(long, value_enum, conflicts_with = "resume")]
    model: Option<ModelKind>,
    /// Data: `procedural`, one or more folders of meshes (comma-separated), or both.
    #[arg(long, conflicts_with = "resume")]
    data: Option<String>,
    /// Seed of the run (weights, data, noise). Default: 0.
    #[arg(long, conflicts_with = "resume")]
    seed: Option<u64>,
    /// Items per batch. Default: 4.
    #[arg(long, conflicts_with = "resume")]
    batch: Option<usize>,
    /// Most faces per training item (≤ the config's max_faces). Default: 100.
    #[arg(long, conflicts_with = "resume")]
    max_faces: Option<usize>,
    /// Fewest faces per procedural shape. Default: 12.
    #[arg(long, conflicts_with = "resume")]
    min_faces: Option<usize>,
    /// Face-limit curriculum START:STEPS: the limit grows from START to --max-faces over STEPS steps.
    #[arg(long, conflicts_with = "resume")]
    curriculum: Option<String>,
    /// Procedural families (comma-separated names; default all).
    #[arg(long, conflicts_with = "resume")]
    families: Option<String>,
    /// Yaw augmentation: none, quarter (90° steps) or free. Default: quarter.
    #[arg(long, conflicts_with = "resume")]
    yaw: Option<Yaw>,
    /// Per-axis scale augmentation: factors in [1 − J, 1 + J]. Default: 0.05.
    #[arg(long, conflicts_with = "resume")]
    scale_jitter: Option<f64>,
    /// Share of items from folders when procedural shapes are mixed in. Default: 0.25.
    #[arg(long, conflicts_with = "resume")]
    folder_share: Option<f64>,
    /// Up axis of the folder meshes. Default: y.
    #[arg(long, value_enum, conflicts_with = "resume")]
    up: Option<Up>,
    /// Hold about 1 in N folder files out of training (0: none). Default: 10.
    #[arg(long, conflicts_with = "resume")]
    holdout_every: Option<u64>,
    /// Peak learning rate. Default: 1e-4 (method.md §4.7).
    #[arg(long, conflicts_with = "resume")]
    lr: Option<f64>,
    /// Linear warm-up steps. Default: 500.
    #[arg(long, conflicts_with = "resume")]
    warmup: Option<u64>,
    /// AdamW weight decay. Default: 0.01.
    #[arg(long, conflicts_with = "resume")]
    weight_decay: Option<f64>,
    /// Turn L_connection off.
    #[arg(long, conflicts_with = "resume")]
    no_connection_loss: bool,
    /// λ_conn, the weight of L_connection. Default: 1.
    #[arg(long, conflicts_with = "resume")]
    lambda_connection: Option<f64>,
    /// Train a mask-only model (no refiner pass, no L_uniform, no L_φ).
    #[arg(long, conflicts_with = "resume")]
    no_refiner: bool,
    /// Share of items (drawn per item) given region mask noise instead of the paper's i.i.d. mask
    /// noise: whole faces around a random point are masked, to learn filling a hole bounded by kept
    /// faces (tssr's addition, docs/method.md §2). Default: 0.
    #[arg(long, conflicts_with = "resume")]
    region_mask_share: Option<f64>,
    /// Held-out validation shapes. Default: 16.
    #[arg(long, conflicts_with = "resume")]
    validation_items: Option<usize>,
    /// Start the new run's weights from this checkpoint (weights only: a fresh optimiser, step 0);
    /// weights --config has and the checkpoint lacks are drawn from the seed (zeros for new
    /// position signals), and the log names them.
    #[arg(long, conflicts_with = "resume")]
    init_from: Option<PathBuf>,
    /// Add the absolute position signals to the network (face fraction, slot, face count; tssr's
    /// addition, see docs/method.md), whatever --config says.
    #[arg(long, conflicts_with = "resume")]
    position_signals: bool,
}

impl SettingsArgs {
    fn build(&self) -> Result<(tssr_model::Config, TrainSettings)> {
        let mut config = resolve_config(self.config.as_deref().unwrap_or("tiny"))?;
        config.position_signals |= self.position_signals;
        let config = match self.model.unwrap_or_default() {
            ModelKind::Tssr => config,
            ModelKind::Ar => tssr_model::matched_config(&config)?,
        };
        let d = TrainSettings::default();
        let mut data = DataOptions {
            sources: Source::parse_list(self.data.as_deref().unwrap_or("procedural"))?,
            ..d.data.clone()
        };
        if let Some(b) = self.batch {
            data.batch = b;
        }
        if let Some(m) = self.max_faces {
            data.max_faces = m;
        }
        if let Some(m) = self.min_faces {
            data.min_faces = m;
        }
        if let Some(c) = &self.curriculum {
            let (a, b) = c.split_once(':').with_context(|| format!("--curriculum {c:?}: expected START:STEPS"))?;
            let start_faces = a.trim().parse().with_context(|| format!("--curriculum {c:?}: bad START"))?;
            let steps = b.trim().parse().with_context(|| format!("--curriculum {c:?}: bad STEPS"))?;
            data.curriculum = Some(Curriculum { start_faces, steps });
        }
        if let Some(f) = &self.families {
            data.families = f.split(',').map(|s| s.parse::<Family>()).collect::<Result<_, _>>()?;
        }
        if let Some(y) = self.yaw {
            data.augmentation.yaw = y;
        }
        if let Some(j) = self.scale_jitter {
            if !(0.0..=0.5).contains(&j) {
                bail!("--scale-jitter {j}: expected a value in [0, 0.5]");
            }
            data.augmentation.scale_jitter = j;
        }
        if let Some(s) = self.folder_share {
            data.folder_share = s;
        }
        if let Some(u) = self.up {
            data.up = u.into();
        }
        if let Some(h) = self.holdout_every {
            data.holdout_every = h;
        }
        let mut optim = AdamWConfig { ..d.optim };
        if let Some(lr) = self.lr {
            if !(lr.is_finite() && lr > 0.0) {
                bail!("--lr {lr}: expected a positive number");
            }
            optim.lr = lr;
        }
        if let Some(w) = self.warmup {
            optim.warmup = w;
        }
        if let Some(w) = self.weight_decay {
            optim.weight_decay = w;
        }
        let losses = TrainOptions {
            connection_loss: !self.no_connection_loss,
            lambda_connection: self.lambda_connection.unwrap_or(d.losses.lambda_connection),
            refiner: !self.no_refiner,
            region_mask_share: self.region_mask_share.unwrap_or(d.losses.region_mask_share),
        };
        losses.validate().context("--region-mask-share")?;
        let settings = TrainSettings {
            seed: self.seed.unwrap_or(d.seed),
            data,
            optim,
            losses,
            validation_items: self.validation_items.unwrap_or(d.validation_items),
        };
        Ok((config, settings))
    }
}

/// `STEPS[:FRACTION]` → a cool-down ending at `end`.
fn parse_cooldown(spec: &str, end: u64) -> Result<Cooldown> {
    let (n, f) = match spec.split_once(':') {
        Some((n, f)) => (n, f.trim().parse::<f64>().with_context(|| format!("--cooldown {spec:?}: bad FRACTION"))?),
        None => (spec, 0.1),
    };
    let n: u64 = n.trim().parse().with_context(|| format!("--cooldown {spec:?}: expected STEPS[:FRACTION]"))?;
    if !(0.0..=1.0).contains(&f) {
        bail!("--cooldown {spec:?}: FRACTION must be in [0, 1]");
    }
    if n == 0 || n > end {
        bail!("--cooldown {spec:?}: STEPS must be in 1..={end} (--steps)");
    }
    Ok(Cooldown { start: end - n, end, final_fraction: f })
}

pub fn run(a: Args) -> Result<()> {
    let change = ScheduleChange {
        steps: a.steps,
        checkpoint_every: a.checkpoint_every,
        snapshot_every: a.snapshot_every,
        val_every: a.val_every,
        log_every: a.log_every,
        minutes: a.minutes,
    };
    Schedule::default().with(&change)?; // refuse a bad flag before any work
    let mut run = RunDir::open(&a.out)?;
    for p in run.removed_temps() {
        eprintln!("removed {} (a temporary file left by a writer that was killed)", p.display());
    }
    let ckpt = run.checkpoint();
    let device = a.device.open()?;
    let mut trainer = if a.resume {
        if !ckpt.exists() {
            bail!("{}: no checkpoint to resume from", ckpt.display());
        }
        Trainer::resume(&ckpt, &device)?
    } else {
        if ckpt.exists() {
            bail!("{}: a run is already here (use --resume to continue it, or another --out)", ckpt.display());
        }
        let (config, settings) = a.settings.build()?;
        match &a.settings.init_from {
            None => Trainer::new(config, settings, &device)?,
            Some(init) => {
                let (trainer, new) = Trainer::init_from(config, settings, init, &device)?;
                match new.len() {
                    0 => eprintln!("init: every weight from {}", init.display()),
                    n => eprintln!("init: weights from {}; {n} new, drawn fresh: {}", init.display(), new.join(", ")),
                }
                trainer
            }
        }
    };
    let (schedule, changed) = trainer.schedule().with(&change)?;
    if a.resume {
        for c in &changed {
            eprintln!("schedule: {c}");
        }
    }
    trainer.set_schedule(schedule)?;
    if let Some(spec) = &a.cooldown {
        let c = parse_cooldown(spec, schedule.steps)?;
        // A cool-down may not rewrite steps already taken (resuming with the same one is fine).
        if c.start < trainer.step_count() && trainer.settings().optim.cooldown != Some(c) {
            bail!(
                "--cooldown {spec:?} would start at step {}, before the run's step {}",
                c.start,
                trainer.step_count()
            );
        }
        trainer.set_cooldown(Some(c));
    }
    if let Some(c) = trainer.settings().optim.cooldown.filter(|c| c.end < schedule.steps) {
        eprintln!(
            "note: the run's cool-down ended at step {}, before --steps {}: the learning rate stays at {} of its peak \
             (give --cooldown to plan another)",
            c.end, schedule.steps, c.final_fraction
        );
    }
    run.describe(&trainer)?;
    for (dir, scan) in trainer.scans() {
        eprintln!(
            "data {}: {} meshes kept, {} over {} faces skipped, {} held out, {} unreadable",
            dir.display(),
            scan.items.len(),
            scan.over_limit,
            trainer.settings().data.max_faces,
            scan.held_out,
            scan.unreadable.len()
        );
        for e in scan.unreadable.iter().take(5) {
            eprintln!("  skipped {e}");
        }
    }
    let start = trainer.step_count();
    run.start_log(start)?;

    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        // A second signal while the first is being handled exits at once.
        signal_hook::flag::register_conditional_shutdown(sig, 130, Arc::clone(&stop))?;
        signal_hook::flag::register(sig, Arc::clone(&stop))?;
    }

    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let bar =
        super::progress_bar(schedule.steps, "{bar:30} {pos}/{len} steps  {msg}  [{elapsed_precise} < {eta_precise}]");
    bar.set_position(start);
    eprintln!(
        "training {} ({} params, {} matmuls) from step {start} to {}: {}",
        trainer.config().name,
        trainer.varmap().all_vars().iter().map(|v| v.elem_count()).sum::<usize>(),
        tssr_kernels::matmul::precision(),
        schedule.steps,
        serde_json::to_string(&trainer.settings().data.sources)?
    );
    let session = Instant::now();
    let wall = |trainer: &Trainer| trainer.wall_before() + session.elapsed().as_secs_f64();
    // A failed checkpoint write (a full disk, an I/O error) stops the run: the previous checkpoint
    // is intact (writes are atomic), and training on without checkpoints would lose ever more work
    // to the next crash, silently.
    let mut saved_at = start;
    let save = |run: &RunDir, trainer: &Trainer, saved_at: &mut u64| -> Result<()> {
        run.save(trainer, session.elapsed().as_secs_f64()).with_context(|| {
            let kept = match ckpt.exists() {
                true => format!("{} still holds step {saved_at}", ckpt.display()),
                false => "no checkpoint was written before".to_string(),
            };
            format!("cannot save step {}; {kept} (free space or fix the error, then --resume)", trainer.step_count())
        })?;
        *saved_at = trainer.step_count();
        Ok(())
    };
    let mut tok_rate = 0.0;
    let budget = schedule.minutes.map(|m| m * 60.0);
    let out_of_time = || budget.is_some_and(|b| session.elapsed().as_secs_f64() >= b);
    while trainer.step_count() < schedule.steps && !stop.load(Ordering::Relaxed) && !out_of_time() {
        let face_limit = trainer.face_limit();
        let t0 = Instant::now();
        let l = trainer.step()?;
        let dt = t0.elapsed().as_secs_f64();
        let step = trainer.step_count();
        let rate = l.tokens as f64 / dt.max(1e-9);
        tok_rate = if tok_rate == 0.0 { rate } else { 0.9 * tok_rate + 0.1 * rate };
        let mut line = LogLine {
            step,
            wall_s: wall(&trainer),
            loss: Some(l.total),
            mask: Some(l.mask),
            uniform: Some(l.uniform),
            phi: Some(l.phi),
            connection: Some(l.connection),
            masked_accuracy: Some(l.masked_accuracy),
            refined_accuracy: Some(l.refined_accuracy),
            grad_norm: Some(l.grad_norm),
            lr: Some(l.lr),
            tokens_per_s: Some(rate),
            face_limit: Some(face_limit),
            ..Default::default()
        };
        if schedule.val_every > 0 && step % schedule.val_every == 0 {
            let v = trainer.validation()?;
            line.val_mask_loss = Some(v.mask_loss);
            line.val_masked_accuracy = Some(v.masked_accuracy);
        }
        let validated = (line.val_mask_loss, line.val_masked_accuracy);
        run.log(line)?;
        let msg = format!(
            "loss {:.3} (mask {:.3} uni {:.3} φ {:.3} conn {:.3}) acc {:.2}/{:.2} {:.0} tok/s",
            l.total, l.mask, l.uniform, l.phi, l.connection, l.masked_accuracy, l.refined_accuracy, tok_rate
        );
        bar.set_position(step);
        bar.set_message(msg.clone());
        if !tty && (step % schedule.log_every == 0 || validated.0.is_some()) {
            let val = match validated {
                (Some(vl), Some(va)) => format!("  val {vl:.3} acc {va:.3}"),
                _ => String::new(),
            };
            eprintln!("step {step}/{} {msg} faces≤{face_limit} {:.0}s{val}", schedule.steps, wall(&trainer));
        }
        if step % schedule.checkpoint_every == 0 {
            save(&run, &trainer, &mut saved_at)?;
        }
        if schedule.snapshot_every > 0 && step % schedule.snapshot_every == 0 {
            run.snapshot(&trainer, session.elapsed().as_secs_f64())?;
        }
    }
    save(&run, &trainer, &mut saved_at)?;
    bar.finish_and_clear();
    let why = if stop.load(Ordering::Relaxed) {
        "interrupted"
    } else if trainer.step_count() < schedule.steps {
        "out of --minutes"
    } else {
        "done"
    };
    eprintln!(
        "{why} at step {} ({:.0} s this session); checkpoint {} — continue with: tssr train --out {} --resume --steps N",
        trainer.step_count(),
        session.elapsed().as_secs_f64(),
        ckpt.display(),
        a.out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use clap::{Args as _, Parser};

    use super::*;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    /// Every setting of a new run is refused with `--resume`, by clap, naming it: a flag added to
    /// [`SettingsArgs`] without `conflicts_with = "resume"` fails here.
    #[test]
    fn every_new_run_setting_conflicts_with_resume() {
        let settings = SettingsArgs::augment_args(clap::Command::new("settings"));
        let mut checked = 0;
        for arg in settings.get_arguments() {
            let long = format!("--{}", arg.get_long().expect("settings are long flags"));
            let mut argv = vec!["tssr".to_string(), "--out".into(), "r".into(), "--resume".into(), long.clone()];
            if arg.get_action().takes_values() {
                // A value each parser accepts (strings are checked later, in `build`).
                let value = match arg.get_id().as_str() {
                    "yaw" => "quarter".to_string(),
                    _ => arg.get_possible_values().first().map_or("1".to_string(), |v| v.get_name().to_string()),
                };
                argv.push(value);
            }
            let err = Cli::try_parse_from(&argv).err().unwrap_or_else(|| panic!("{long} accepted with --resume"));
            assert_eq!(err.kind(), clap::error::ErrorKind::ArgumentConflict, "{long}: {err}");
            assert!(err.to_string().contains(&long), "{err}");
            checked += 1;
        }
        assert!(checked >= 20, "{checked}");
        // Without --resume they parse.
        assert!(Cli::try_parse_from(["tssr", "--out", "r", "--lr", "0.1"]).is_ok());
    }

    /// `--region-mask-share` lands in the run's settings (default 0, the paper's noise); a share
    /// outside [0, 1] is refused naming the flag.
    #[test]
    fn region_mask_share_is_a_checked_setting() {
        let share = |s: Option<f64>| SettingsArgs { region_mask_share: s, ..Default::default() }.build();
        assert_eq!(share(None).unwrap().1.losses.region_mask_share, 0.0);
        assert_eq!(share(Some(0.3)).unwrap().1.losses.region_mask_share, 0.3);
        let e = format!("{:#}", share(Some(1.5)).err().unwrap());
        assert!(e.contains("--region-mask-share") && e.contains("[0, 1]"), "{e}");
    }
}

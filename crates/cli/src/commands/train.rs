//! `tssr train`: decoupled training (method.md §4, Algorithm 1) on procedural shapes and/or folders of
//! meshes, with a progress bar, a JSONL log, a loss-curve PNG and atomic checkpoints every K steps and
//! on Ctrl-C / SIGTERM; `--resume` continues a run bit-identically.
//!
//! A run directory holds `checkpoint.safetensors` (weights + AdamW state + step + settings),
//! `snapshots/step-NNNNNNNN.safetensors` (weights only), `log.jsonl`, `loss.png` and `run.json`.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use tssr_mesh::atomic::write_bytes_atomic;
use tssr_mesh::render::{line_chart, Series};
use tssr_mesh::shapes::{Family, Yaw};
use tssr_model::data::{Curriculum, DataOptions, Source};
use tssr_model::train::optim::{AdamWConfig, Cooldown};
use tssr_model::train::trainer::{TrainSettings, Trainer};
use tssr_model::tssr::TrainOptions;

use crate::args::config::resolve_config;
use crate::args::input::Up;

#[derive(clap::Args)]
pub struct Args {
    /// Run directory (created; holds checkpoints, snapshots, log and plot).
    #[arg(long)]
    out: PathBuf,
    /// Train until this many steps in total (a resumed run counts its earlier steps).
    #[arg(long, default_value_t = 10_000)]
    steps: u64,
    /// Continue the run in --out from its checkpoint, with its stored settings.
    #[arg(long)]
    resume: bool,
    /// Write the checkpoint every this many steps (and on Ctrl-C / SIGTERM, and at the end).
    #[arg(long, default_value_t = 100)]
    checkpoint_every: u64,
    /// Keep a weights-only snapshot every this many steps (0: none).
    #[arg(long, default_value_t = 1000)]
    snapshot_every: u64,
    /// Score the held-out validation shapes every this many steps (0: never).
    #[arg(long, default_value_t = 250)]
    val_every: u64,
    /// Decay the learning rate linearly over the last STEPS steps before --steps, to FRACTION of it
    /// (default 0.1): `STEPS[:FRACTION]`. Allowed with --resume (it changes no earlier step).
    #[arg(long)]
    cooldown: Option<String>,
    /// Print a plain log line every this many steps when stderr is not a terminal.
    #[arg(long, default_value_t = 25)]
    log_every: u64,
    /// Stop (with a checkpoint) after this many minutes of training in this invocation, even
    /// before --steps; `--resume` continues.
    #[arg(long)]
    minutes: Option<f64>,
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

/// The settings of a new run. With `--resume` they come from the checkpoint, so none may be given.
#[derive(clap::Args, Default)]
struct SettingsArgs {
    /// Model config: a preset name (tiny, small, paper) or a JSON/TOML file. Default: tiny.
    #[arg(long)]
    config: Option<String>,
    /// The network: tssr, or ar (the autoregressive baseline matched to --config). Default: tssr.
    #[arg(long, value_enum)]
    model: Option<ModelKind>,
    /// Data: `procedural`, one or more folders of meshes (comma-separated), or both.
    #[arg(long)]
    data: Option<String>,
    /// Seed of the run (weights, data, noise). Default: 0.
    #[arg(long)]
    seed: Option<u64>,
    /// Items per batch. Default: 4.
    #[arg(long)]
    batch: Option<usize>,
    /// Most faces per training item (≤ the config's max_faces). Default: 100.
    #[arg(long)]
    max_faces: Option<usize>,
    /// Fewest faces per procedural shape. Default: 12.
    #[arg(long)]
    min_faces: Option<usize>,
    /// Face-limit curriculum START:STEPS: the limit grows from START to --max-faces over STEPS steps.
    #[arg(long)]
    curriculum: Option<String>,
    /// Procedural families (comma-separated names; default all).
    #[arg(long)]
    families: Option<String>,
    /// Yaw augmentation: none, quarter (90° steps) or free. Default: quarter.
    #[arg(long)]
    yaw: Option<Yaw>,
    /// Per-axis scale augmentation: factors in [1 − J, 1 + J]. Default: 0.05.
    #[arg(long)]
    scale_jitter: Option<f64>,
    /// Share of items from folders when procedural shapes are mixed in. Default: 0.25.
    #[arg(long)]
    folder_share: Option<f64>,
    /// Up axis of the folder meshes. Default: y.
    #[arg(long, value_enum)]
    up: Option<Up>,
    /// Hold about 1 in N folder files out of training (0: none). Default: 10.
    #[arg(long)]
    holdout_every: Option<u64>,
    /// Peak learning rate. Default: 1e-4 (method.md §4.7).
    #[arg(long)]
    lr: Option<f64>,
    /// Linear warm-up steps. Default: 500.
    #[arg(long)]
    warmup: Option<u64>,
    /// AdamW weight decay. Default: 0.01.
    #[arg(long)]
    weight_decay: Option<f64>,
    /// Turn L_connection off.
    #[arg(long)]
    no_connection_loss: bool,
    /// λ_conn, the weight of L_connection. Default: 1.
    #[arg(long)]
    lambda_connection: Option<f64>,
    /// Train a mask-only model (no refiner pass, no L_uniform, no L_φ).
    #[arg(long)]
    no_refiner: bool,
    /// Held-out validation shapes. Default: 16.
    #[arg(long)]
    validation_items: Option<usize>,
    /// Start the new run's weights from this checkpoint (weights only: a fresh optimiser, step 0);
    /// weights --config has and the checkpoint lacks are drawn from the seed (zeros for new
    /// position signals), and the log names them.
    #[arg(long)]
    init_from: Option<PathBuf>,
    /// Add the absolute position signals to the network (face fraction, slot, face count; tssr's
    /// addition, see docs/method.md), whatever --config says.
    #[arg(long)]
    position_signals: bool,
}

impl SettingsArgs {
    fn any_given(&self) -> bool {
        let s = self;
        s.config.is_some()
            || s.model.is_some()
            || s.data.is_some()
            || s.seed.is_some()
            || s.batch.is_some()
            || s.max_faces.is_some()
            || s.min_faces.is_some()
            || s.curriculum.is_some()
            || s.families.is_some()
            || s.yaw.is_some()
            || s.scale_jitter.is_some()
            || s.folder_share.is_some()
            || s.up.is_some()
            || s.holdout_every.is_some()
            || s.lr.is_some()
            || s.warmup.is_some()
            || s.weight_decay.is_some()
            || s.no_connection_loss
            || s.lambda_connection.is_some()
            || s.no_refiner
            || s.validation_items.is_some()
            || s.init_from.is_some()
            || s.position_signals
    }

    fn build(&self) -> Result<(tssr_model::Config, TrainSettings)> {
        let mut config = resolve_config(self.config.as_deref().unwrap_or("tiny"))?;
        config.position_signals |= self.position_signals;
        let config = match self.model.unwrap_or_default() {
            ModelKind::Tssr => config,
            ModelKind::Ar => tssr_model::arch::matched_config(&config)?,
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
        };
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

/// One line of `log.jsonl`.
#[derive(serde::Serialize, serde::Deserialize, Default, Clone)]
struct LogLine {
    step: u64,
    /// Training wall time of the run so far (all sessions), seconds.
    wall_s: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    loss: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mask: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    uniform: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    phi: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    connection: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    masked_accuracy: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    refined_accuracy: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    grad_norm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    lr: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    tokens_per_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    face_limit: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    val_mask_loss: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    val_masked_accuracy: Option<f64>,
}

/// Keep the log lines of steps ≤ `step` (the ones the checkpoint resumed from has seen).
fn truncate_log(path: &Path, step: u64) -> Result<Vec<LogLine>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let f = std::fs::File::open(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let mut kept = Vec::new();
    let mut text = String::new();
    for line in std::io::BufReader::new(f).lines() {
        let line = line.with_context(|| format!("{}: cannot read", path.display()))?;
        match serde_json::from_str::<LogLine>(&line) {
            Ok(l) if l.step <= step => {
                text.push_str(&line);
                text.push('\n');
                kept.push(l);
            }
            _ => {}
        }
    }
    write_bytes_atomic(path, text.as_bytes()).with_context(|| format!("{}: cannot write", path.display()))?;
    Ok(kept)
}

fn ema(points: &[(f64, f64)], alpha: f64) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(points.len());
    let mut acc: Option<f64> = None;
    for &(x, y) in points {
        let v = match acc {
            Some(a) => a + alpha * (y - a),
            None => y,
        };
        acc = Some(v);
        out.push((x, v));
    }
    out
}

fn plot(log: &[LogLine], path: &Path) -> Result<()> {
    let pick = |f: fn(&LogLine) -> Option<f64>| -> Vec<(f64, f64)> {
        log.iter().filter_map(|l| f(l).map(|v| (l.step as f64, v))).collect()
    };
    let series = vec![
        Series { name: "total".into(), colour: [30, 30, 30], points: ema(&pick(|l| l.loss), 0.05) },
        Series { name: "L_mask".into(), colour: [200, 40, 40], points: ema(&pick(|l| l.mask), 0.05) },
        Series { name: "L_uniform".into(), colour: [40, 90, 200], points: ema(&pick(|l| l.uniform), 0.05) },
        Series { name: "L_phi".into(), colour: [40, 150, 60], points: ema(&pick(|l| l.phi), 0.05) },
        Series { name: "L_conn".into(), colour: [190, 120, 20], points: ema(&pick(|l| l.connection), 0.05) },
        Series { name: "val L_mask".into(), colour: [150, 40, 160], points: pick(|l| l.val_mask_loss) },
    ];
    let img = line_chart(&series, "training losses (EMA 0.05)", "step", 900, 420);
    img.save_png(path)?;
    Ok(())
}

pub fn run(a: Args) -> Result<()> {
    super::create_dir(&a.out)?;
    let ckpt = a.out.join("checkpoint.safetensors");
    if let Some(m) = a.minutes {
        if !(m.is_finite() && m > 0.0) {
            bail!("--minutes {m}: expected a positive number");
        }
    }
    let device = a.device.open()?;
    let mut trainer = if a.resume {
        if a.settings.any_given() {
            bail!(
                "--resume takes every setting from {}; give only --steps, --cooldown and the cadence flags",
                ckpt.display()
            );
        }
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
    if let Some(spec) = &a.cooldown {
        let c = parse_cooldown(spec, a.steps)?;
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
    let run_json = serde_json::json!({ "config": trainer.config(), "settings": trainer.settings() });
    write_bytes_atomic(&a.out.join("run.json"), serde_json::to_string_pretty(&run_json)?.as_bytes())
        .with_context(|| format!("{}: cannot write", a.out.display()))?;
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
    let log_path = a.out.join("log.jsonl");
    let start = trainer.step_count();
    let mut log = truncate_log(&log_path, start)?;
    let mut log_file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .with_context(|| format!("{}: cannot open", log_path.display()))?;
    let snapshots = a.out.join("snapshots");
    if a.snapshot_every > 0 {
        super::create_dir(&snapshots)?;
    }

    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        // A second signal while the first is being handled exits at once.
        signal_hook::flag::register_conditional_shutdown(sig, 130, Arc::clone(&stop))?;
        signal_hook::flag::register(sig, Arc::clone(&stop))?;
    }

    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let bar = super::progress_bar(a.steps, "{bar:30} {pos}/{len} steps  {msg}  [{elapsed_precise} < {eta_precise}]");
    bar.set_position(start);
    eprintln!(
        "training {} ({} params) from step {start} to {}: {}",
        trainer.config().name,
        trainer.varmap().all_vars().iter().map(|v| v.elem_count()).sum::<usize>(),
        a.steps,
        serde_json::to_string(&trainer.settings().data.sources)?
    );
    let session = Instant::now();
    let wall = |trainer: &Trainer| trainer.wall_before() + session.elapsed().as_secs_f64();
    let save = |trainer: &Trainer, log: &[LogLine]| -> Result<()> {
        trainer.save(&ckpt, session.elapsed().as_secs_f64())?;
        plot(log, &a.out.join("loss.png"))
    };
    let mut tok_rate = 0.0;
    let budget = a.minutes.map(|m| m * 60.0);
    let out_of_time = || budget.is_some_and(|b| session.elapsed().as_secs_f64() >= b);
    while trainer.step_count() < a.steps && !stop.load(Ordering::Relaxed) && !out_of_time() {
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
        if a.val_every > 0 && step % a.val_every == 0 {
            let v = trainer.validation()?;
            line.val_mask_loss = Some(v.mask_loss);
            line.val_masked_accuracy = Some(v.masked_accuracy);
        }
        writeln!(log_file, "{}", serde_json::to_string(&line)?)
            .with_context(|| format!("{}: cannot write", log_path.display()))?;
        log.push(line.clone());
        let msg = format!(
            "loss {:.3} (mask {:.3} uni {:.3} φ {:.3} conn {:.3}) acc {:.2}/{:.2} {:.0} tok/s",
            l.total, l.mask, l.uniform, l.phi, l.connection, l.masked_accuracy, l.refined_accuracy, tok_rate
        );
        bar.set_position(step);
        bar.set_message(msg.clone());
        if !tty && (step % a.log_every == 0 || line.val_mask_loss.is_some()) {
            let val = match (line.val_mask_loss, line.val_masked_accuracy) {
                (Some(vl), Some(va)) => format!("  val {vl:.3} acc {va:.3}"),
                _ => String::new(),
            };
            eprintln!("step {step}/{} {msg} faces≤{face_limit} {:.0}s{val}", a.steps, wall(&trainer));
        }
        if step % a.checkpoint_every == 0 {
            save(&trainer, &log)?;
        }
        if a.snapshot_every > 0 && step % a.snapshot_every == 0 {
            trainer.save_weights(
                &snapshots.join(format!("step-{step:08}.safetensors")),
                session.elapsed().as_secs_f64(),
            )?;
        }
    }
    save(&trainer, &log)?;
    bar.finish_and_clear();
    let why = if stop.load(Ordering::Relaxed) {
        "interrupted"
    } else if trainer.step_count() < a.steps {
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

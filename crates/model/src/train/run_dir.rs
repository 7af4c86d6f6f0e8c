//! The run directory of `tssr train` and what it holds:
//! - `checkpoint.safetensors`: weights, AdamW state, step, settings ([`Trainer::save`]);
//! - `snapshots/step-NNNNNNNN.safetensors`: weights only, every K steps;
//! - `log.jsonl`: one [`LogLine`] per step, cut back to the checkpoint's step on resume, so a step is
//!   logged once however often the run was interrupted;
//! - `loss.png`: the loss curves, redrawn at every checkpoint;
//! - `run.json`: the config and settings, for people;
//! - `lock`: locked (`flock`) by the process training in it, with its pid: a second `tssr train` on
//!   the same directory is refused while the first runs; the kernel drops the lock when it dies.
//!
//! Opening it also removes the temporary files that a writer killed mid-write left behind.

use std::fs::File;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use tssr_mesh::atomic::{remove_stale_temps, write_bytes_atomic};
use tssr_mesh::render::{line_chart, Series};

use crate::error::{ModelError, Result};
use crate::train::trainer::Trainer;

/// An I/O error about `path`, its kind kept (a full disk stays `StorageFull`).
fn io_err(path: &Path, error: impl Into<std::io::Error>) -> ModelError {
    ModelError::Io { path: path.display().to_string(), error: error.into() }
}

/// An open run directory, locked for this process until dropped.
pub struct RunDir {
    dir: PathBuf,
    log: Vec<LogLine>,
    log_file: Option<File>,
    /// Temporary files of dead writers removed when it was opened.
    removed: Vec<PathBuf>,
    /// The locked `lock` file (unlocked when this closes it).
    _lock: File,
}

impl RunDir {
    /// Create (or open) the directory `dir` and lock it; remove dead writers' temporary files. A
    /// directory locked by a live process is refused, naming it.
    pub fn open(dir: &Path) -> Result<RunDir> {
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
        let _lock = lock(&dir.join("lock"))?;
        let mut run = RunDir { dir: dir.to_path_buf(), log: Vec::new(), log_file: None, removed: Vec::new(), _lock };
        for d in [dir.to_path_buf(), dir.join("snapshots")] {
            if d.is_dir() {
                run.removed.extend(remove_stale_temps(&d).map_err(|e| io_err(&d, e))?);
            }
        }
        Ok(run)
    }

    /// The temporary files of dead writers that [`RunDir::open`] removed.
    pub fn removed_temps(&self) -> &[PathBuf] {
        &self.removed
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.dir
    }

    /// The run's checkpoint (which may not exist yet).
    pub fn checkpoint(&self) -> PathBuf {
        self.dir.join("checkpoint.safetensors")
    }

    /// Write `run.json` (the config and settings of `trainer`).
    pub fn describe(&self, trainer: &Trainer) -> Result<()> {
        let run = serde_json::json!({ "config": trainer.config(), "settings": trainer.settings() });
        let path = self.dir.join("run.json");
        let text = serde_json::to_string_pretty(&run).map_err(|e| io_err(&path, e))?;
        write_bytes_atomic(&path, text.as_bytes()).map_err(|e| io_err(&path, e))
    }

    /// Start logging after step `step` (the checkpoint's): the lines of later steps, written by a
    /// session that died before its next checkpoint, are dropped; new lines are appended.
    pub fn start_log(&mut self, step: u64) -> Result<()> {
        let path = self.dir.join("log.jsonl");
        self.log = truncate_log(&path, step)?;
        self.log_file =
            Some(std::fs::OpenOptions::new().create(true).append(true).open(&path).map_err(|e| io_err(&path, e))?);
        Ok(())
    }

    /// Append one step's line to `log.jsonl`.
    pub fn log(&mut self, line: LogLine) -> Result<()> {
        let path = self.dir.join("log.jsonl");
        let file =
            self.log_file.as_mut().ok_or_else(|| io_err(&path, std::io::Error::other("the log is not started")))?;
        let text = serde_json::to_string(&line).map_err(|e| io_err(&path, e))?;
        writeln!(file, "{text}").map_err(|e| io_err(&path, e))?;
        self.log.push(line);
        Ok(())
    }

    /// Save the checkpoint and redraw `loss.png`.
    pub fn save(&self, trainer: &Trainer, wall_this_session: f64) -> Result<()> {
        trainer.save(&self.checkpoint(), wall_this_session)?;
        plot(&self.log, &self.dir.join("loss.png"))
    }

    /// Keep a weights-only snapshot of the current step.
    pub fn snapshot(&self, trainer: &Trainer, wall_this_session: f64) -> Result<()> {
        let dir = self.dir.join("snapshots");
        std::fs::create_dir_all(&dir).map_err(|e| io_err(&dir, e))?;
        trainer.save_weights(&dir.join(format!("step-{:08}.safetensors", trainer.step_count())), wall_this_session)
    }
}

/// Lock the file `path` for this process (an advisory `flock`, which the kernel releases when the
/// process ends, however it ends: no stale lock after a crash) and write our pid into it for the
/// message a second process gets. The file itself stays (removing it would let a waiting process
/// lock a file that is no longer the lock).
fn lock(path: &Path) -> Result<File> {
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(|e| io_err(path, e))?;
    match f.try_lock() {
        Ok(()) => {
            f.set_len(0).map_err(|e| io_err(path, e))?;
            writeln!(f, "{}", std::process::id()).map_err(|e| io_err(path, e))?;
            Ok(f)
        }
        Err(std::fs::TryLockError::WouldBlock) => {
            let holder = std::fs::read_to_string(path).unwrap_or_default();
            let holder = holder.trim();
            let who = if holder.is_empty() { "another process".to_string() } else { format!("process {holder}") };
            Err(ModelError::Input(format!(
                "{}: the run is in use by {who} (another `tssr train` on this directory); wait for it or stop it",
                path.display()
            )))
        }
        Err(std::fs::TryLockError::Error(e)) => Err(io_err(path, e)),
    }
}

/// One line of `log.jsonl`.
#[derive(serde::Serialize, serde::Deserialize, Default, Clone, Debug, PartialEq)]
pub struct LogLine {
    /// Steps completed.
    pub step: u64,
    /// Training wall time of the run so far (all sessions), seconds.
    pub wall_s: f64,
    /// The step's total loss.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loss: Option<f64>,
    /// L_mask.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mask: Option<f64>,
    /// L_uniform.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uniform: Option<f64>,
    /// L_φ.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phi: Option<f64>,
    /// L_connection.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub connection: Option<f64>,
    /// The sculptor's accuracy on masked tokens.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub masked_accuracy: Option<f64>,
    /// The refiner's accuracy on real tokens.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refined_accuracy: Option<f64>,
    /// Gradient norm before clipping.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grad_norm: Option<f64>,
    /// Learning rate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lr: Option<f64>,
    /// Real tokens per second of the step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tokens_per_s: Option<f64>,
    /// The data's face limit at the step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub face_limit: Option<usize>,
    /// Validation loss, on validation steps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub val_mask_loss: Option<f64>,
    /// Validation accuracy, on validation steps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub val_masked_accuracy: Option<f64>,
}

/// Keep the log lines of steps ≤ `step` (the ones the checkpoint resumed from has seen).
fn truncate_log(path: &Path, step: u64) -> Result<Vec<LogLine>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let f = std::fs::File::open(path).map_err(|e| io_err(path, e))?;
    let mut kept = Vec::new();
    let mut text = String::new();
    for line in std::io::BufReader::new(f).lines() {
        let line = line.map_err(|e| io_err(path, e))?;
        match serde_json::from_str::<LogLine>(&line) {
            Ok(l) if l.step <= step => {
                text.push_str(&line);
                text.push('\n');
                kept.push(l);
            }
            _ => {}
        }
    }
    write_bytes_atomic(path, text.as_bytes()).map_err(|e| io_err(path, e))?;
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
    Ok(img.save_png(path)?) // the error names the file already
}

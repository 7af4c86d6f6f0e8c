//! Crash soak: a micro model trains to a fixed step count while this driver kills it at random
//! moments (SIGKILL, and SIGTERM one time in four), many of them inside checkpoint writes,
//! restarting it with `--resume` each time. At the end the weights and the
//! optimiser state are bit-identical to an uninterrupted run of the same steps, the log has every
//! step exactly once, no temporary file is left, and no kill lost more than `--checkpoint-every`
//! steps.
//!
//! `cargo test` runs a short version (8 kills, 300 steps); `scripts/soak.sh` runs it with
//! `TSSR_SOAK_KILLS` (≥ 50) and `TSSR_SOAK_STEPS` and prints the report.

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{micro_run_args, s, stderr, tssr};

/// A checkpoint every 3 steps: kills land inside writes and between them.
const CHECKPOINT_EVERY: u64 = 3;

/// Every tensor of a checkpoint (weights and optimiser moments) as raw bytes, and its step.
fn tensors(ckpt: &Path) -> (BTreeMap<String, Vec<u8>>, String) {
    let bytes = std::fs::read(ckpt).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    let step = meta.metadata().as_ref().unwrap()["step"].clone();
    (st.tensors().into_iter().map(|(k, v)| (k, v.data().to_vec())).collect(), step)
}

/// The steps in `log.jsonl`, in order.
fn logged_steps(run: &Path) -> Vec<u64> {
    let text = std::fs::read_to_string(run.join("log.jsonl")).unwrap_or_default();
    text.lines().map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["step"].as_u64().unwrap()).collect()
}

/// xorshift64*: the driver's own seeded randomness (the seed is printed).
struct Rng(u64);

impl Rng {
    fn below(&mut self, n: u64) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) % n
    }
}

#[test]
fn training_survives_random_kills_bit_identically() {
    let kills: usize = std::env::var("TSSR_SOAK_KILLS").ok().and_then(|v| v.parse().ok()).unwrap_or(8);
    let seed: u64 = std::env::var("TSSR_SOAK_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(0x5eed);
    let steps: u64 = std::env::var("TSSR_SOAK_STEPS").ok().and_then(|v| v.parse().ok()).unwrap_or(300);
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let base = micro_run_args(d);
    let schedule =
        ["--steps", &steps.to_string(), "--checkpoint-every", &CHECKPOINT_EVERY.to_string(), "--val-every", "0"]
            .map(str::to_string);
    let args = |run: &Path, resume: bool| -> Vec<String> {
        let mut a = vec!["train".to_string(), "--out".into(), s(run).into(), "--threads".into(), "1".into()];
        a.extend(schedule.iter().cloned());
        a.extend(["--snapshot-every".to_string(), "7".to_string()]);
        if resume {
            a.push("--resume".into());
        } else {
            a.extend(base.iter().cloned());
        }
        a
    };

    // The reference: the same run, uninterrupted.
    let reference = d.join("reference");
    let t0 = Instant::now();
    let o = tssr(&args(&reference, false).iter().map(String::as_str).collect::<Vec<_>>());
    assert!(o.status.success(), "{}", stderr(&o));
    let uninterrupted = t0.elapsed();

    let run = d.join("soaked");
    let mut rng = Rng(seed | 1);
    let (mut done, mut killed, mut terms, mut in_write, mut max_lost, mut lost_total) = (false, 0, 0, 0, 0u64, 0u64);
    let t1 = Instant::now();
    let mut starts = 0;
    while !done {
        let resume = run.join("checkpoint.safetensors").exists();
        let mut child = Command::new(env!("CARGO_BIN_EXE_tssr"))
            .args(args(&run, resume))
            .stderr(Stdio::null())
            .spawn()
            .expect("start tssr");
        starts += 1;
        if killed >= kills {
            assert!(child.wait().unwrap().success(), "the last run failed");
            done = true;
            continue;
        }
        // A moment anywhere in start-up, training or a checkpoint write.
        std::thread::sleep(Duration::from_millis(100 + rng.below(900)));
        let term = rng.below(4) == 0;
        if term {
            Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
        } else {
            let _ = child.kill();
        }
        let status = child.wait().unwrap();
        if status.success() && !term {
            done = true; // it finished before the kill
            continue;
        }
        killed += 1;
        terms += term as usize;
        let names: Vec<String> = std::fs::read_dir(&run)
            .unwrap()
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into())
            .collect();
        in_write += names.iter().any(|n| n.starts_with(".checkpoint.safetensors.") && n.ends_with(".tmp")) as usize;
        // Steps lost: the last step logged before the kill against the checkpoint it resumes from.
        let last_logged = logged_steps(&run).last().copied().unwrap_or(0);
        let saved = match run.join("checkpoint.safetensors").exists() {
            true => tensors(&run.join("checkpoint.safetensors")).1.parse::<u64>().unwrap(),
            false => 0,
        };
        let lost = last_logged.saturating_sub(saved);
        assert!(lost <= CHECKPOINT_EVERY, "kill {killed}: logged step {last_logged}, checkpoint at {saved}");
        max_lost = max_lost.max(lost);
        lost_total += lost;
        if saved >= steps {
            done = true;
        }
    }
    let soaked = t1.elapsed();

    let (want, want_step) = tensors(&reference.join("checkpoint.safetensors"));
    let (got, got_step) = tensors(&run.join("checkpoint.safetensors"));
    assert_eq!((got_step.as_str(), want_step.as_str()), (steps.to_string().as_str(), steps.to_string().as_str()));
    assert_eq!(got.keys().collect::<Vec<_>>(), want.keys().collect::<Vec<_>>());
    assert!(got.keys().any(|k| k.starts_with("optim.")), "the optimiser state is compared too");
    for (k, v) in &want {
        assert!(got[k] == *v, "{k} differs from the uninterrupted run");
    }
    assert_eq!(logged_steps(&run), (1..=steps).collect::<Vec<_>>(), "every step logged exactly once");
    for sub in [run.clone(), run.join("snapshots")] {
        let temps: Vec<String> = std::fs::read_dir(&sub)
            .unwrap()
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".tmp"))
            .collect();
        assert!(temps.is_empty(), "temporary files left in {}: {temps:?}", sub.display());
    }
    eprintln!(
        "soak: {killed} kills ({terms} SIGTERM, {} SIGKILL; {in_write} left a checkpoint write unfinished), {starts} starts, \
         steps lost per kill: max {max_lost}, mean {:.2} (checkpoint every {CHECKPOINT_EVERY}); {steps} steps \
         bit-identical to the uninterrupted run; {:.1} s soaked vs {:.1} s uninterrupted; seed {seed}",
        killed - terms,
        lost_total as f64 / killed.max(1) as f64,
        soaked.as_secs_f64(),
        uninterrupted.as_secs_f64()
    );
    assert!(killed >= kills.min(1), "no kill happened");
}

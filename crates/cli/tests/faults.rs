//! Faults a long training run must survive, each tried for real: a resume keeps the run's schedule,
//! a second trainer on the same run is refused, a dead writer's temporary files are removed, and a
//! full disk stops the run with the previous checkpoint intact (generate's output too: nothing
//! half-written).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{micro_run_args, s, stderr, tssr};

fn train(run: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["train", "--out", s(run)];
    args.extend_from_slice(extra);
    tssr(&args)
}

fn new_run(d: &Path, run: &Path, extra: &[&str]) -> std::process::Output {
    let base = micro_run_args(d);
    let mut args: Vec<&str> = extra.to_vec();
    args.extend(base.iter().map(String::as_str));
    train(run, &args)
}

/// The metadata of a checkpoint, from `tssr info --json`.
fn metadata(ckpt: &Path) -> serde_json::Value {
    let o = tssr(&["info", "--checkpoint", s(ckpt), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    v["checkpoint"]["metadata"].clone()
}

fn schedule(ckpt: &Path) -> serde_json::Value {
    serde_json::from_str(metadata(ckpt)["train_schedule"].as_str().expect("a stored schedule")).unwrap()
}

#[test]
fn a_resume_keeps_the_schedule_and_says_what_changed() {
    let dir = tempfile::tempdir().unwrap();
    let (d, run) = (dir.path(), dir.path().join("run"));
    let o = new_run(d, &run, &["--steps", "4", "--checkpoint-every", "2", "--val-every", "0", "--snapshot-every", "0"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let ckpt = run.join("checkpoint.safetensors");
    assert_eq!(schedule(&ckpt)["checkpoint_every"], 2);
    // A resume without flags keeps --steps 4: nothing left to do (it used to train on to 10,000).
    let o = train(&run, &["--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("from step 4 to 4"), "{}", stderr(&o));
    // --steps given with --resume changes the plan, and the log says so; the cadence is kept.
    let o = train(&run, &["--resume", "--steps", "6"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("schedule: --steps 4 → 6"), "{}", stderr(&o));
    let sch = schedule(&ckpt);
    assert_eq!((sch["steps"].as_u64(), sch["checkpoint_every"].as_u64()), (Some(6), Some(2)));
    assert_eq!(metadata(&ckpt)["step"], "6");
    // A setting of the run itself cannot change.
    let o = train(&run, &["--resume", "--batch", "3"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--batch"), "{}", stderr(&o));
}

#[test]
fn a_second_trainer_on_the_same_run_is_refused_and_a_dead_ones_files_are_cleared() {
    let dir = tempfile::tempdir().unwrap();
    let (d, run) = (dir.path(), dir.path().join("run"));
    let mut args: Vec<String> = ["train", "--out", s(&run), "--steps", "1000000", "--checkpoint-every", "1"]
        .iter()
        .map(|a| a.to_string())
        .collect();
    args.extend(micro_run_args(d));
    let mut first = Command::new(env!("CARGO_BIN_EXE_tssr"))
        .args(&args)
        .stderr(Stdio::null())
        .spawn()
        .expect("start the first trainer");
    let ckpt = run.join("checkpoint.safetensors");
    let start = Instant::now();
    while !ckpt.exists() {
        assert!(start.elapsed() < Duration::from_secs(120), "no checkpoint after 2 minutes");
        std::thread::sleep(Duration::from_millis(50));
    }
    let o = train(&run, &["--resume"]);
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(e.contains("in use by process") && e.contains(&first.id().to_string()), "{e}");
    // SIGKILL: the kernel drops its lock; the next trainer takes the run over.
    first.kill().unwrap();
    first.wait().unwrap();
    // A temporary file as a writer killed mid-checkpoint leaves it (a pid above the kernel's limit
    // is never alive), and one that is not ours.
    let stale = run.join(".checkpoint.safetensors.4194305.tmp");
    let foreign = run.join(".notes.tmp");
    std::fs::write(&stale, b"half a checkpoint").unwrap();
    std::fs::write(&foreign, b"x").unwrap();
    let step: u64 = metadata(&ckpt)["step"].as_str().unwrap().parse().unwrap();
    let o = train(&run, &["--resume", "--steps", &(step + 1).to_string()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("removed") && !stale.exists() && foreign.exists(), "{}", stderr(&o));
}

/// A tmpfs of `kib` KiB at a fresh mount point, unmounted on drop; `None` where mounting is not
/// allowed (not root, or no mount namespace rights).
struct SmallDisk(PathBuf);

impl SmallDisk {
    fn mount(parent: &Path, kib: u64) -> Option<SmallDisk> {
        let at = parent.join("disk");
        std::fs::create_dir_all(&at).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={kib}k"), "tmpfs", s(&at)])
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|st| st.success());
        ok.then_some(SmallDisk(at))
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn a_full_disk_stops_the_run_with_the_last_checkpoint_intact_and_writes_nothing_half() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // The size of a checkpoint of this run, measured off the small disk.
    let probe = d.join("probe");
    let o = new_run(d, &probe, &["--steps", "1", "--val-every", "0", "--snapshot-every", "0"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let size = std::fs::metadata(probe.join("checkpoint.safetensors")).unwrap().len();
    // Room for one checkpoint, the log and the plot, not for a second checkpoint beside the first
    // (an atomic write needs both at once).
    let kib = (size + size / 2) / 1024 + 256;
    let Some(disk) = SmallDisk::mount(d, kib) else {
        eprintln!("SKIPPED: the disk-full test needs to mount a tmpfs (run as root)");
        return;
    };
    let run = disk.0.join("run");
    let o =
        new_run(d, &run, &["--steps", "50", "--checkpoint-every", "2", "--val-every", "0", "--snapshot-every", "0"]);
    assert_eq!(o.status.code(), Some(1), "the run must stop: {}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("cannot save step 4") && e.contains("still holds step 2"), "{e}");
    assert!(e.contains("No space left on device"), "{e}");
    let ckpt = run.join("checkpoint.safetensors");
    assert_eq!(metadata(&ckpt)["step"], "2", "the previous checkpoint is intact and loads");
    let left: Vec<_> = std::fs::read_dir(&run).unwrap().filter_map(|e| e.ok()).map(|e| e.file_name()).collect();
    assert!(left.iter().all(|n| !n.to_string_lossy().ends_with(".tmp")), "temporary files left: {left:?}");

    // generate onto the full disk: an error naming the file, no file.
    let fill = disk.0.join("fill");
    let _ = std::fs::write(&fill, vec![0u8; (kib * 1024) as usize]); // fails once full: that is the point
    let out = disk.0.join("out.obj");
    let input = d.join("tetra.obj");
    std::fs::write(&input, "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n").unwrap();
    let o = tssr(&["generate", "--input", s(&input), "--faces", "8", "--checkpoint", s(&ckpt), "--out", s(&out)]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("out.obj"), "{}", stderr(&o));
    assert!(!out.exists(), "a half-written output");
    let left: Vec<_> = std::fs::read_dir(&disk.0).unwrap().filter_map(|e| e.ok()).map(|e| e.file_name()).collect();
    assert!(left.iter().all(|n| !n.to_string_lossy().ends_with(".tmp")), "temporary files left: {left:?}");
}

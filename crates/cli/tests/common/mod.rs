//! What the CLI's integration tests share: running the binary, and a micro model to train.
#![allow(dead_code)] // each test file uses its own part

use std::path::Path;
use std::process::{Command, Output};

/// Run `tssr` with `args` to completion.
pub fn tssr(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tssr")).args(args).output().expect("run tssr")
}

/// A path as a `&str` argument.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The process's stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A micro config: the whole train → generate → eval path in seconds.
pub const MICRO: &str = r#"
name = "micro-test"
bins = 32
d_model = 32
heads = 2
depth = [2, 2, 2]
condition_interval = 1
ctx_dim = 32
latents = 8
points = 256
encoder_layers = 1
fourier_octaves = 4
rope = "multi_level"
rope_theta = 10000.0
level_cross_attention = true
max_faces = 30
norm_eps = 1e-6

[windows]
token = 8
vertex = 16
"#;

/// The arguments of a new micro run (config written into `d`), to which a test adds its own.
pub fn micro_run_args(d: &Path) -> Vec<String> {
    let cfg = d.join("micro.toml");
    std::fs::write(&cfg, MICRO).unwrap();
    ["--config", s(&cfg), "--data", "procedural", "--max-faces", "20", "--batch", "2", "--validation-items", "2"]
        .iter()
        .map(|a| a.to_string())
        .collect()
}

/// Train the micro model for `steps` steps into `run`.
pub fn train_micro(d: &Path, run: &Path, steps: &str, extra: &[&str]) -> Output {
    let mut args: Vec<String> =
        ["train", "--out", s(run), "--steps", steps, "--checkpoint-every", "1", "--val-every", "2"]
            .iter()
            .map(|a| a.to_string())
            .collect();
    args.extend(extra.iter().map(|a| a.to_string()));
    if !extra.contains(&"--resume") {
        args.extend(micro_run_args(d));
    }
    tssr(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

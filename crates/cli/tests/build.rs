//! The default build has no CUDA dependency: CUDA comes only with `--features cuda`
//! (scripts/build-cuda.sh), so a user's plain `cargo build` needs no CUDA toolkit.

use std::process::Command;

/// The packages `cargo tree` lists for the CLI with `features` (normal and build dependencies).
fn packages(features: &[&str]) -> Vec<String> {
    let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/../../Cargo.toml");
    let mut cmd = Command::new(env!("CARGO"));
    cmd.args(["tree", "--locked", "--manifest-path", manifest, "-p", "tssr-cli", "-e", "normal,build"]);
    cmd.args(["--prefix", "none", "--format", "{p}"]);
    cmd.args(features);
    let out = cmd.output().expect("cargo runs");
    assert!(out.status.success(), "cargo tree failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout)
        .expect("utf-8")
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect()
}

#[test]
fn the_default_build_has_no_cuda_dependency() {
    const CUDA: [&str; 3] = ["cudarc", "candle-kernels", "cudaforge"];
    let default = packages(&[]);
    assert!(default.iter().any(|p| p == "candle-core"), "the tree lists the dependencies: {default:?}");
    for p in CUDA {
        assert!(!default.iter().any(|d| d == p), "the default build depends on {p}");
    }
    // The check can fail: the CUDA feature does bring them in.
    let cuda = packages(&["--features", "cuda"]);
    assert!(cuda.iter().any(|p| p == "cudarc"), "--features cuda should depend on cudarc");
}

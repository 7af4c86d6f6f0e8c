//! `tssr bench ...`: benchmarks whose numbers go into the notes (never timed tests).

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use tssr_mesh::metrics::{compute, MetricOptions};
use tssr_mesh::pointcloud::{farthest_point_sample, sample_surface};
use tssr_mesh::tokenizer::{tokenize, TokenizerOptions, UpAxis, Vocab};
use tssr_mesh::Mesh;

#[derive(clap::Subcommand)]
pub enum Bench {
    /// Geometry pipeline: tokenize, sample, FPS, metrics, reading; peak memory.
    Mesh(MeshArgs),
    /// The network: forward (sculptor + refiner) and train-step times, GFLOP/s against the matmul peak.
    Model(super::bench_model::Args),
    /// Generation cost: hybrid TSSR (T steps) vs the KV-cached AR baseline of matched size, per N.
    Generate(super::bench_generate::Args),
    /// A device against the CPU: ops and a forward pass (max abs difference), train-step times.
    Device(super::bench_device::Args),
}

#[derive(clap::Args)]
pub struct MeshArgs {
    /// Repeats per measurement (the median is reported).
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// A folder of meshes to time reading and tokenizing on (skipped when absent).
    #[arg(long, default_value = "../shared/data/meshes")]
    data: PathBuf,
    #[arg(long)]
    json: bool,
}

pub fn run(b: Bench) -> Result<()> {
    match b {
        Bench::Mesh(a) => mesh(a),
        Bench::Model(a) => super::bench_model::run(a),
        Bench::Generate(a) => super::bench_generate::run(a),
        Bench::Device(a) => super::bench_device::run(a),
    }
}

/// Median wall time of `f` over `n` runs (at least one), in seconds; the first error stops it.
pub fn median_s(n: usize, mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    let t: Vec<f64> = (0..n.max(1))
        .map(|_| {
            let s = Instant::now();
            f().map(|()| s.elapsed().as_secs_f64())
        })
        .collect::<Result<_>>()?;
    Ok(middle(t))
}

/// The middle value of `v` (the upper one of the two for an even count; 0 for none): the median the
/// benches report.
pub fn middle(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// A UV sphere with `rings × segs` quads (≈ 2·rings·segs faces), radially perturbed by `bump`.
pub fn dense_sphere(rings: u32, segs: u32, bump: f32) -> Mesh {
    let mut v = vec![[0.0, 0.0, 1.0]];
    for r in 1..rings {
        let th = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..segs {
            let ph = std::f32::consts::TAU * s as f32 / segs as f32;
            let rad = 1.0 + bump * (3.0 * th).sin() * (5.0 * ph).cos();
            v.push([rad * th.sin() * ph.cos(), rad * th.sin() * ph.sin(), rad * th.cos()]);
        }
    }
    v.push([0.0, 0.0, -1.0]);
    let at = |r: u32, s: u32| 1 + (r - 1) * segs + s % segs;
    let south = v.len() as u32 - 1;
    let mut f = Vec::new();
    for s in 0..segs {
        f.push([0, at(1, s), at(1, s + 1)]);
        f.push([south, at(rings - 1, s + 1), at(rings - 1, s)]);
    }
    for r in 1..rings - 1 {
        for s in 0..segs {
            f.push([at(r, s), at(r + 1, s), at(r + 1, s + 1)]);
            f.push([at(r, s), at(r + 1, s + 1), at(r, s + 1)]);
        }
    }
    Mesh::new(v, f).expect("finite sphere")
}

/// Peak resident memory of this process (Linux `VmHWM`), in MiB.
pub fn peak_rss_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

fn mesh(a: MeshArgs) -> Result<()> {
    let n = a.repeats;
    let sphere = dense_sphere(51, 100, 0.05); // 10,000 faces
    let other = dense_sphere(51, 100, 0.08);
    let faces = sphere.num_faces();
    let topts = TokenizerOptions { vocab: Vocab::new(1024)?, up: UpAxis::Z, normalize: true };
    let t_tok = median_s(n, || {
        black_box(tokenize(&sphere, &topts)?);
        Ok(())
    })?;
    let n_pts = 1_000_000;
    let t_sample = median_s(n, || {
        black_box(sample_surface(&sphere, n_pts, 0)?);
        Ok(())
    })?;
    let dense = sample_surface(&sphere, 16_384, 0)?;
    let t_fps = median_s(n, || {
        black_box(farthest_point_sample(&dense, 4096, 0));
        Ok(())
    })?;
    let t_metrics = median_s(n, || {
        black_box(compute(&other, &sphere, &MetricOptions::default())?);
        Ok(())
    })?;

    // Reading and tokenizing a folder of real meshes.
    let mut folder = serde_json::Value::Null;
    if a.data.is_dir() {
        let mut files: Vec<PathBuf> = std::fs::read_dir(&a.data)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| tssr_mesh::io::Format::from_path(p).is_ok())
            .collect();
        files.sort();
        let s = Instant::now();
        let meshes: Vec<Mesh> = files.iter().filter_map(|f| tssr_mesh::io::read_mesh(f).ok()).collect();
        let t_read = s.elapsed().as_secs_f64();
        let total_faces: usize = meshes.iter().map(Mesh::num_faces).sum();
        let s = Instant::now();
        for m in &meshes {
            black_box(tokenize(m, &TokenizerOptions { up: UpAxis::Y, ..topts }).ok());
        }
        let t_tok_all = s.elapsed().as_secs_f64();
        folder = serde_json::json!({
            "dir": a.data, "files": meshes.len(), "faces": total_faces,
            "read_s": t_read, "tokenize_s": t_tok_all, "tokenize_faces_per_s": total_faces as f64 / t_tok_all,
        });
    }

    let report = serde_json::json!({
        "threads": rayon::current_num_threads(),
        "tokenize": { "faces": faces, "median_s": t_tok, "faces_per_s": faces as f64 / t_tok, "bins": 1024 },
        "sample": { "points": n_pts, "median_s": t_sample, "points_per_s": n_pts as f64 / t_sample },
        "fps": { "from": 16_384, "to": 4096, "median_s": t_fps },
        "metrics": { "points": 10_000, "faces": [other.num_faces(), faces], "median_s": t_metrics },
        "folder": folder,
        "peak_rss_mib": peak_rss_mib(),
    });
    if a.json {
        return super::print_json(&report);
    }
    println!("tokenize  {faces} faces: {:.2} ms ({:.2} M faces/s)", t_tok * 1e3, faces as f64 / t_tok / 1e6);
    println!("sample    {n_pts} points: {:.1} ms ({:.1} M points/s)", t_sample * 1e3, n_pts as f64 / t_sample / 1e6);
    println!("fps       16384 → 4096 points: {:.1} ms", t_fps * 1e3);
    println!("metrics   10k points, {} vs {faces} faces: {:.1} ms", other.num_faces(), t_metrics * 1e3);
    if !folder.is_null() {
        println!("folder    {folder}");
    }
    if let Some(p) = peak_rss_mib() {
        println!("peak RSS  {p:.1} MiB");
    }
    Ok(())
}

//! `tssr bench mesh`: the geometry pipeline (tokenize, sample, FPS, metrics, reading a folder).

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use tssr_mesh::metrics::{compute, MetricOptions};
use tssr_mesh::pointcloud::{farthest_point_sample, sample_points};
use tssr_mesh::tokenizer::{tokenize, TokenizerOptions, UpAxis, Vocab};
use tssr_mesh::Mesh;

use super::util::{dense_sphere, median_s, peak_rss_mib};

#[derive(clap::Args)]
pub struct Args {
    /// Repeats per measurement (the median is reported).
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// A folder of meshes to time reading and tokenizing on (skipped when absent).
    #[arg(long, default_value = "../shared/data/meshes")]
    data: PathBuf,
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> Result<()> {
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
        black_box(sample_points(&sphere, n_pts, 0)?);
        Ok(())
    })?;
    let dense = sample_points(&sphere, 16_384, 0)?;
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
        return crate::commands::print_json(&report);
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

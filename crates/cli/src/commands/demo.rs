//! The main job on built-in data, with no download: held-out procedural shapes and the example
//! meshes go through the whole pipeline (tokenize → detokenize → sample → render → measure).
//!
//! Until a trained model ships, the "output" of each item is the tokenizer round trip: the mesh as the
//! model would see and emit it at V bins. That is the ceiling a perfect model could reach.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result};
use tssr_mesh::atomic::write_bytes_atomic;
use tssr_mesh::io::{read_mesh, write_mesh};
use tssr_mesh::metrics::{compute, MetricOptions, Metrics};
use tssr_mesh::pointcloud::sample_surface;
use tssr_mesh::render::{render_panels, Item, Panel, RenderOptions};
use tssr_mesh::shapes::{generate, ShapeOptions};
use tssr_mesh::tokenizer::{detokenize, tokenize, DecodeOptions, TokenizerOptions, UpAxis, Vocab};
use tssr_mesh::topology::{topology, TopologyReport};
use tssr_mesh::Mesh;

use crate::input::to_z_up;

/// Seeds of the demo's procedural shapes. Training uses seeds below this base, so these are held out.
pub const HELD_OUT_SEED_BASE: u64 = 1 << 40;

#[derive(clap::Args)]
pub struct Args {
    /// Output directory.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Quantisation bins per axis.
    #[arg(long, default_value_t = 128)]
    bins: u32,
    /// Number of procedural shapes.
    #[arg(long, default_value_t = 5)]
    shapes: usize,
    /// Directory of example meshes (y up); skipped when absent.
    #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples"))]
    examples: PathBuf,
    /// Points of the input cloud shown in the renders.
    #[arg(long, default_value_t = 4096)]
    points: usize,
}

#[derive(serde::Serialize)]
struct Row {
    name: String,
    gt_faces: usize,
    out_faces: usize,
    metrics: Metrics,
    topology: TopologyReport,
}

pub fn run(a: Args) -> Result<()> {
    let vocab = Vocab::new(a.bins)?;
    super::create_dir(&a.out)?;
    // Inputs as files store them: y up.
    let mut items: Vec<(String, Mesh)> = Vec::new();
    for k in 0..a.shapes {
        let s = generate(HELD_OUT_SEED_BASE + k as u64, &ShapeOptions { max_faces: 300, ..Default::default() });
        let y_up = s.mesh.map_vertices(|v| tssr_mesh::geom::to32(UpAxis::Y.from_internal(tssr_mesh::geom::to64(v))))?;
        items.push((format!("shape{k}_{}", s.family.name()), y_up));
    }
    if a.examples.is_dir() {
        let mut files: Vec<PathBuf> = std::fs::read_dir(&a.examples)
            .with_context(|| format!("{}: cannot list", a.examples.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "obj"))
            .collect();
        files.sort();
        for f in files {
            let name = f.file_stem().map(|s| s.to_string_lossy().replace("__", "_")).unwrap_or_default();
            items.push((name, read_mesh(&f)?));
        }
    } else {
        eprintln!("note: {} not found; only procedural shapes are used", a.examples.display());
    }

    let mut rows = Vec::new();
    for (i, (name, gt)) in items.iter().enumerate() {
        let row = run_one(name, gt, vocab, &a, i as u64)?;
        eprintln!("  {name}: {} → {} faces, F1 {:.3}", row.gt_faces, row.out_faces, row.metrics.f1);
        rows.push(row);
    }
    let table = markdown_table(&rows, a.bins);
    write_bytes_atomic(&a.out.join("metrics.md"), table.as_bytes())
        .with_context(|| format!("{}: cannot write", a.out.display()))?;
    write_bytes_atomic(&a.out.join("metrics.json"), serde_json::to_string_pretty(&rows)?.as_bytes())
        .with_context(|| format!("{}: cannot write", a.out.display()))?;
    println!("{table}");
    println!("no trained model is built in yet: each output is the tokenizer round trip at V = {} (the best a model can emit)", a.bins);
    println!("wrote {}/{{*.obj, *.png, metrics.md, metrics.json}}", a.out.display());
    Ok(())
}

fn run_one(name: &str, gt: &Mesh, vocab: Vocab, a: &Args, seed: u64) -> Result<Row> {
    let t = tokenize(gt, &TokenizerOptions { vocab, up: UpAxis::Y, normalize: true })?;
    let unit = detokenize(t.tokens.as_slice(), vocab, &DecodeOptions::exact());
    let out = t.frame.mesh_from_unit(&unit)?; // back in the input's frame: lands on the input
    write_mesh(&a.out.join(format!("{name}.obj")), &out)?;

    let metrics = compute(&out, gt, &MetricOptions { seed, ..Default::default() })?;
    let topology = topology(&out);

    let (gt_z, out_z) = (to_z_up(gt, UpAxis::Y)?, to_z_up(&out, UpAxis::Y)?);
    let cloud = sample_surface(&gt_z, a.points, seed)?;
    let panels = [
        Panel { item: Item::Points(&cloud), caption: format!("input: {} points", cloud.len()) },
        Panel { item: Item::Mesh(&out_z), caption: format!("tokenized V={}: {} faces", vocab.bins(), out.num_faces()) },
        Panel { item: Item::Mesh(&gt_z), caption: format!("ground truth: {} faces", gt.num_faces()) },
    ];
    let opts = RenderOptions { width: 384, height: 384, wireframe: true, views: 2, ..Default::default() };
    render_panels(&panels, &opts).save_png(&a.out.join(format!("{name}.png")))?;
    Ok(Row { name: name.to_string(), gt_faces: gt.num_faces(), out_faces: out.num_faces(), metrics, topology })
}

fn markdown_table(rows: &[Row], bins: u32) -> String {
    let mut s = format!("# tssr demo (tokenizer round trip, V = {bins})\n\n");
    s.push_str("| mesh | GT faces | out faces | HD | CD-L1 | CD-L2 (×10³) | NC | F1@0.02 | watertight |\n");
    s.push_str("|---|---:|---:|---:|---:|---:|---:|---:|:---:|\n");
    for r in rows {
        let m = &r.metrics;
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {} |",
            r.name,
            r.gt_faces,
            r.out_faces,
            m.hd,
            m.cd_l1,
            m.cd_l2,
            m.nc,
            m.f1,
            if r.topology.watertight { "yes" } else { "no" }
        );
    }
    s
}

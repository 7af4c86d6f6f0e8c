//! `tssr generate`: a mesh or a point cloud in, an N-face mesh out (method.md §5, Algorithm 2),
//! landing on the input in its own frame.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use tssr_mesh::io::{read_points, write_mesh};
use tssr_mesh::render::{render_panels, Item, Panel, RenderOptions};
use tssr_mesh::tokenizer::FaceCount;
use tssr_mesh::topology::topology;
use tssr_mesh::{Mesh, PointCloud};
use tssr_model::arch::Network;
use tssr_model::infer::Condition;

use crate::args::input::{MeshInput, Up};
use crate::args::{checkpoint::CheckpointArg, sampler::SamplerArgs};

#[derive(clap::Args)]
pub struct Args {
    /// Input: a mesh (obj, ply, stl, off, gltf, glb) or a point cloud with normals (.ply without
    /// faces, .xyz, .txt).
    #[arg(long)]
    input: PathBuf,
    /// N: faces to generate (at most the model's limit). Welding can merge a few away; the log says.
    #[arg(long)]
    faces: usize,
    #[command(flatten)]
    checkpoint: CheckpointArg,
    #[command(flatten)]
    sampler: SamplerArgs,
    /// Seed of the sampler and of the point sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The input's up axis (the output keeps it).
    #[arg(long, value_enum, default_value_t = Up::Y)]
    up: Up,
    /// Mesh to write (.obj, .ply or .glb).
    #[arg(long)]
    out: PathBuf,
    /// Also write a PNG: input points | generated | input mesh.
    #[arg(long)]
    render: Option<PathBuf>,
    /// Also write the mesh after every step (step-KKK.obj) into this directory.
    #[arg(long)]
    save_steps: Option<PathBuf>,
    #[command(flatten)]
    input_limits: MeshInput,
}

/// What the user gave: a mesh, or points.
pub enum Input {
    Mesh(Mesh),
    Points(PointCloud),
}

impl Input {
    /// `.xyz`/`.txt` are points; a `.ply` with faces is a mesh and without faces a point cloud; any
    /// other extension is a mesh.
    pub fn read(path: &Path, limits: &MeshInput) -> Result<Input> {
        let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
        match ext.as_str() {
            "xyz" | "txt" => Ok(Input::Points(read_points(path)?)),
            "ply" => match limits.read(path) {
                Ok(m) => Ok(Input::Mesh(m)),
                Err(mesh_err) => match read_points(path) {
                    Ok(c) if is_faceless_ply(path) => Ok(Input::Points(c)),
                    _ => Err(mesh_err),
                },
            },
            _ => Ok(Input::Mesh(limits.read(path)?)),
        }
    }

    pub fn condition(&self, up: Up, points: usize, seed: u64) -> tssr_model::Result<Condition> {
        match self {
            Input::Mesh(m) => Condition::from_mesh(m, up.into(), points, seed),
            Input::Points(c) => Condition::from_points(c, up.into(), points, seed),
        }
    }
}

/// A PLY whose header declares no faces (or zero of them).
fn is_faceless_ply(path: &Path) -> bool {
    let Ok(bytes) = std::fs::read(path) else { return false };
    let head = String::from_utf8_lossy(&bytes[..bytes.len().min(4096)]);
    let header = head.split("end_header").next().unwrap_or("");
    !header.lines().any(|l| {
        let w: Vec<&str> = l.split_whitespace().collect();
        w.len() == 3 && w[0] == "element" && w[1] == "face" && w[2] != "0"
    })
}

pub fn run(a: Args) -> Result<()> {
    // Everything that can be refused is checked before the model runs, and nothing is written
    // before the sampler has finished.
    let faces = FaceCount::new(a.faces).map_err(|e| anyhow::anyhow!("--faces: {e}"))?;
    let opts = a.sampler.options(a.seed)?;
    let model = a.checkpoint.load()?;
    model.check_faces(faces).map_err(|e| anyhow::anyhow!("--faces: {e}"))?;
    let input = Input::read(&a.input, &a.input_limits)?;
    let cond = input
        .condition(a.up, model.config().points, a.seed)
        .map_err(|e| anyhow::anyhow!("{}: {e}", a.input.display()))?;

    // The AR baseline reports once, when its token-by-token decoding ends.
    let bar_len = match model.network() {
        Network::Tssr(_) => opts.steps,
        Network::Ar(_) => 1,
    };
    let bar = super::progress_bar(bar_len as u64, "{bar:30} step {pos}/{len}  {msg}  [{elapsed_precise}]");
    let mut steps: Vec<Vec<u32>> = Vec::new();
    let mut ran = 0;
    let keep_steps = a.save_steps.is_some();
    let start = Instant::now();
    let generation = model.generate(&cond, faces, &opts, a.sampler.weld, |r| {
        bar.set_position(r.step as u64 + 1);
        bar.set_message(format!("{} re-masked", r.masked));
        ran += 1;
        if keep_steps {
            steps.push(r.tokens.to_vec());
        }
    })?;
    bar.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();

    let out = &generation.mesh;
    anyhow::ensure!(
        !out.is_empty(),
        "all {} generated faces collapsed when decoded (welding {} bins); nothing written — try --weld 0 or more --steps",
        faces.get(),
        a.sampler.weld
    );
    if let Some(dir) = &a.save_steps {
        super::create_dir(dir)?;
        for (k, tokens) in steps.iter().enumerate() {
            let m = cond.frame.mesh_from_unit(&model.decode(tokens, a.sampler.weld))?;
            if !m.is_empty() {
                write_mesh(&dir.join(format!("step-{k:03}.obj")), &m)?;
            }
        }
    }
    write_mesh(&a.out, out)?;
    if let Some(png) = &a.render {
        render(&cond, &input, &generation.unit, png)?;
    }
    let topo = topology(out);
    eprintln!(
        "{} → {}: {} faces generated in {} step{} ({seconds:.1} s), {} after welding within {} bin(s) \
         ({} vertices, {} non-manifold edges, {} boundary edges{})",
        a.input.display(),
        a.out.display(),
        generation.tokens.num_faces(),
        ran,
        if ran == 1 { "" } else { "s" },
        out.num_faces(),
        a.sampler.weld,
        out.num_vertices(),
        topo.non_manifold_edges,
        topo.boundary_edges,
        if topo.watertight { ", watertight" } else { "" }
    );
    Ok(())
}

/// Render in the unit frame (z up), where the model's cloud and output live, so all panels share a camera.
fn render(cond: &Condition, input: &Input, out_unit: &Mesh, png: &Path) -> Result<()> {
    let mut panels = vec![
        Panel { item: Item::Points(&cond.cloud), caption: format!("input: {} points", cond.cloud.len()) },
        Panel { item: Item::Mesh(out_unit), caption: format!("generated: {} faces", out_unit.num_faces()) },
    ];
    let gt;
    if let Input::Mesh(m) = input {
        gt = cond.frame.mesh_to_unit(m)?;
        panels.push(Panel { item: Item::Mesh(&gt), caption: format!("input mesh: {} faces", m.num_faces()) });
    }
    let opts = RenderOptions { width: 384, height: 384, wireframe: true, views: 2, ..Default::default() };
    render_panels(&panels, &opts).save_png(png).with_context(|| format!("{}: cannot write", png.display()))?;
    Ok(())
}

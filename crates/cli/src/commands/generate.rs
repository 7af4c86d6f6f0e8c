//! `tssr generate`: a mesh or a point cloud in, an N-face mesh out (method.md §5, Algorithm 2),
//! landing on the input in its own frame.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use tssr_mesh::io::{write_mesh, Input};
use tssr_mesh::tokenizer::FaceCount;
use tssr_mesh::topology::topology;
use tssr_model::Condition;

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

pub fn run(a: Args) -> Result<()> {
    // Everything that can be refused is checked before the model runs, and nothing is written
    // before the sampler has finished.
    let faces = FaceCount::new(a.faces).map_err(|e| anyhow::anyhow!("--faces: {e}"))?;
    let opts = a.sampler.options(a.seed)?;
    let loading = std::time::Instant::now();
    let model = a.checkpoint.load()?;
    if loading.elapsed().as_secs_f64() >= 1.0 {
        // Only a large checkpoint takes long enough to be worth a line (the released 2B one: minutes).
        eprintln!("model {} loaded in {:.1} s", a.checkpoint.name(), loading.elapsed().as_secs_f64());
    }
    model.check_faces(faces).map_err(|e| anyhow::anyhow!("--faces: {e}"))?;
    let input = a.input_limits.read_input(&a.input)?;
    let cond = Condition::for_model(&input, a.up.into(), model.config(), a.seed)
        .map_err(|e| anyhow::anyhow!("{}: {e}", a.input.display()))?;

    let bar_len = model.network().step_reports(&opts);
    let bar = super::progress_bar(bar_len as u64, "{bar:30} step {pos}/{len}  {msg}  [{elapsed_precise}]");
    let mut steps: Vec<Vec<u32>> = Vec::new();
    let mut ran = 0;
    let keep_steps = a.save_steps.is_some();
    let start = Instant::now();
    let generation = model.generate(&cond, faces, &opts, |r| {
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
        opts.weld
    );
    if let Some(dir) = &a.save_steps {
        super::create_dir(dir)?;
        for (k, tokens) in steps.iter().enumerate() {
            let m = cond.frame.mesh_from_unit(&model.decode(tokens, opts.weld))?;
            if !m.is_empty() {
                write_mesh(&dir.join(format!("step-{k:03}.obj")), &m)?;
            }
        }
    }
    write_mesh(&a.out, out)?;
    if let Some(png) = &a.render {
        let generated = format!("generated: {} faces", generation.unit.num_faces());
        let reference = match &input {
            Input::Mesh(m) => Some((m, format!("input mesh: {} faces", m.num_faces()))),
            Input::Points(_) => None,
        };
        crate::report::render_sheet(&cond, &generation.unit, generated, reference, 384, png)?;
    }
    let topo = topology(out);
    eprintln!(
        "{} → {}: {} faces generated in {} step{} ({seconds:.1} s), {} after welding within {} bin(s){} \
         ({} vertices, {} non-manifold edges, {} boundary edges{})",
        a.input.display(),
        a.out.display(),
        generation.tokens.num_faces(),
        ran,
        if ran == 1 { "" } else { "s" },
        out.num_faces(),
        opts.weld,
        match opts.manifold {
            true => format!(" and {} dropped to keep edges manifold", generation.non_manifold_dropped),
            false => String::new(),
        },
        out.num_vertices(),
        topo.non_manifold_edges,
        topo.boundary_edges,
        if topo.watertight { ", watertight" } else { "" }
    );
    Ok(())
}

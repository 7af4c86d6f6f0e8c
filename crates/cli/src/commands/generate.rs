//! `tssr generate`: a mesh or a point cloud in, an N-face mesh out (method.md §5, Algorithm 2),
//! landing on the input in its own frame.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use tssr_mesh::io::{write_mesh, Input};
use tssr_mesh::render::{Item, Panel};
use tssr_mesh::tokenizer::FaceCount;
use tssr_mesh::topology::topology;
use tssr_model::{Condition, EditOptions};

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
    /// Completion: keep this partial mesh (same coordinates as the input) face for face and generate
    /// N new faces for the rest of the input (method.md §5.3); the output is both.
    #[arg(long, value_name = "MESH", conflicts_with = "save_steps")]
    keep: Option<PathBuf>,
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
    /// Also write the mesh after every step (step-KKK.obj) into this directory; with several
    /// candidates, every candidate's steps in turn (candidate k's step j is step k·T + j).
    #[arg(long)]
    save_steps: Option<PathBuf>,
    #[command(flatten)]
    input_limits: MeshInput,
}

/// `--keep`: completion of the kept mesh to fit the input.
fn complete(
    a: &Args,
    keep: &std::path::Path,
    input: &Input,
    faces: FaceCount,
    opts: &tssr_model::SamplerOptions,
    model: &tssr_model::Model,
) -> Result<()> {
    let kept = a.input_limits.read(keep)?;
    // The points the model completes to (`Model::complete` samples a mesh input the same way), kept
    // here for the render.
    let scan = match input {
        Input::Points(c) => c.clone(),
        Input::Mesh(m) => tssr_mesh::pointcloud::sample_points(m, 4 * model.config().points, a.seed)?,
    };
    let (bar, start) = (super::step_bar(model, opts), Instant::now());
    let edit = model
        .complete(
            &Input::Points(scan.clone()),
            &kept,
            faces,
            &EditOptions { up: a.up.into(), sampler: *opts, point_seed: a.seed },
            |r| super::advance(&bar, r),
        )
        .map_err(|e| anyhow::anyhow!("{} with {}: {e}", a.input.display(), keep.display()))?;
    bar.finish_and_clear();
    write_mesh(&a.out, &edit.mesh)?;
    if let Some(png) = &a.render {
        let frame = edit.frame;
        let unit_scan = tssr_mesh::PointCloud::new(
            scan.points().iter().map(|&p| tssr_mesh::geom::to32(frame.to_unit(tssr_mesh::geom::to64(p)))).collect(),
            None,
        )?;
        let unit_kept = frame.mesh_to_unit(&kept)?;
        let panels = [
            Panel::new(Item::Points(&unit_scan), format!("input: {} points", scan.len())),
            Panel::new(Item::Mesh(&unit_kept), format!("kept: {} faces", kept.num_faces())),
        ];
        super::inpaint::save_edit_render(&panels, &edit, png)?;
    }
    super::inpaint::summarize(&a.input, &a.out, &edit, start.elapsed().as_secs_f64());
    Ok(())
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
    if let Some(keep) = &a.keep {
        return complete(&a, keep, &input, faces, &opts, &model);
    }
    let cond = Condition::for_model(&input, a.up.into(), model.config(), a.seed)
        .map_err(|e| anyhow::anyhow!("{}: {e}", a.input.display()))?;

    let bar = super::step_bar(&model, &opts);
    let mut steps: Vec<(usize, Vec<u32>)> = Vec::new(); // (step across the candidates, tokens)
    let mut ran = 0;
    let keep_steps = a.save_steps.is_some();
    let start = Instant::now();
    let generation = model.generate(&cond, faces, &opts, |r| {
        super::advance(&bar, r);
        ran += 1;
        if keep_steps {
            steps.push((r.step, r.tokens.to_vec()));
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
        // A candidate that saw the input turned (--turn) has its steps turned back.
        let turned = cond.turned_view(opts.turn)?;
        let per_candidate = model.network().step_reports(&opts);
        for (k, (step, tokens)) in steps.iter().enumerate() {
            let unit = model.decode(tokens, opts.decode_options());
            let unit = match &turned {
                Some(t) if opts.turn.turns(step / per_candidate) => t.back(&unit)?,
                _ => unit,
            };
            let m = cond.frame.mesh_from_unit(&unit)?;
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
        "{} → {}: {} faces generated in {} step{} ({seconds:.1} s), {} after welding within {} bin(s){}{}{}{}{} \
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
        match generation.fit {
            Some(fit) => format!(
                ", {} vertices fitted to the input points (largest move {:.2} bins)",
                fit.vertices_moved,
                fit.largest_move * f64::from(model.config().bins)
            ),
            None => String::new(),
        },
        super::orient_note(generation.orient.as_ref()),
        super::choice_note(generation.choice.as_ref()),
        match generation.turn {
            0.0 => String::new(),
            t => format!(", sampled turned {:.1}° about the up axis (square to its footprint)", t.to_degrees()),
        },
        out.num_vertices(),
        topo.non_manifold_edges,
        topo.boundary_edges,
        if topo.watertight { ", watertight" } else { "" }
    );
    Ok(())
}

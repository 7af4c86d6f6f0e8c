//! `tssr inpaint`: regenerate a region of a mesh with the rest kept face for face (method.md §5.3).
//! Also the summary line and the render that completion (`tssr generate --keep`) shares.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use tssr_mesh::geom::Aabb;
use tssr_mesh::io::write_mesh;
use tssr_mesh::render::{Item, Panel};
use tssr_mesh::tokenizer::FaceCount;
use tssr_mesh::topology::topology;
use tssr_model::{Edit, EditOptions, Region};

use crate::args::input::{MeshInput, Up};
use crate::args::{checkpoint::CheckpointArg, sampler::SamplerArgs};

#[derive(clap::Args)]
#[command(group = clap::ArgGroup::new("region_source").required(true).args(["region", "faces_from"]))]
pub struct Args {
    /// The mesh to edit (obj, ply, stl, off, gltf, glb).
    #[arg(long)]
    input: PathBuf,
    /// The box to regenerate, in the input's own coordinates: the faces with a vertex inside it.
    #[arg(long, value_name = "MINX,MINY,MINZ,MAXX,MAXY,MAXZ")]
    region: Option<String>,
    /// Regenerate the faces listed in this file instead (0-based face indices, separated by spaces,
    /// commas or new lines; `#` starts a comment).
    #[arg(long, value_name = "FILE")]
    faces_from: Option<PathBuf>,
    /// K: new faces for the region (the model's limit counts the kept faces too).
    #[arg(long)]
    new_faces: usize,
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
    /// Mesh to write (.obj, .ply or .glb): the kept faces first, as the input had them.
    #[arg(long)]
    out: PathBuf,
    /// Also write a PNG: before | the region | after (new faces in amber).
    #[arg(long)]
    render: Option<PathBuf>,
    #[command(flatten)]
    input_limits: MeshInput,
}

/// `MINX,MINY,MINZ,MAXX,MAXY,MAXZ` as a box, each min at most its max.
fn parse_box(s: &str) -> Result<Aabb> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>().ok().filter(|c| c.is_finite()))
        .collect::<Option<_>>()
        .with_context(|| format!("--region {s:?}: expected six finite numbers MINX,MINY,MINZ,MAXX,MAXY,MAXZ"))?;
    if v.len() != 6 {
        bail!("--region {s:?}: expected six numbers MINX,MINY,MINZ,MAXX,MAXY,MAXZ, got {}", v.len());
    }
    let (min, max) = ([v[0], v[1], v[2]], [v[3], v[4], v[5]]);
    if let Some(a) = (0..3).find(|&a| min[a] > max[a]) {
        bail!("--region {s:?}: the {} minimum {} is above its maximum {}", ["x", "y", "z"][a], min[a], max[a]);
    }
    Ok(Aabb { min, max })
}

/// The face indices listed in `path`.
fn read_face_list(path: &Path) -> Result<Vec<usize>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let mut faces = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let data = line.split('#').next().unwrap_or("");
        for t in data.split(|c: char| c == ',' || c.is_whitespace()).filter(|t| !t.is_empty()) {
            faces.push(t.parse::<usize>().with_context(|| {
                format!("{}:{}: {t:?} is not a face index (a whole number ≥ 0)", path.display(), n + 1)
            })?);
        }
    }
    if faces.is_empty() {
        bail!("{}: lists no face index", path.display());
    }
    Ok(faces)
}

pub fn run(a: Args) -> Result<()> {
    // Everything that can be refused is checked before the model runs; nothing is written before
    // the sampler has finished.
    let k = FaceCount::new(a.new_faces).map_err(|e| anyhow::anyhow!("--new-faces: {e}"))?;
    let opts = a.sampler.options(a.seed)?;
    let region = match (&a.region, &a.faces_from) {
        (Some(b), _) => Region::Box(parse_box(b)?),
        (None, Some(f)) => Region::Faces(read_face_list(f)?),
        (None, None) => unreachable!("clap requires one of them"),
    };
    let mesh = a.input_limits.read(&a.input)?;
    let selected = region.select(&mesh).map_err(|e| anyhow::anyhow!("{}: {e}", a.input.display()))?;
    let model = a.checkpoint.load()?;

    let (bar, start) = (super::step_bar(&model, &opts), Instant::now());
    let edit = model
        .inpaint(&mesh, &region, k, &EditOptions { up: a.up.into(), sampler: opts, point_seed: a.seed }, |r| {
            super::advance(&bar, r)
        })
        .map_err(|e| anyhow::anyhow!("{}: {e}", a.input.display()))?;
    bar.finish_and_clear();
    write_mesh(&a.out, &edit.mesh)?;
    if let Some(png) = &a.render {
        let before = edit.frame.mesh_to_unit(&mesh)?;
        let caption = format!("region: {} of {} faces", selected.iter().filter(|&&s| s).count(), mesh.num_faces());
        let panels = [
            Panel::new(Item::Mesh(&before), format!("before: {} faces", mesh.num_faces())),
            Panel::new(Item::Marked(&before, &selected), caption),
        ];
        save_edit_render(&panels, &edit, png)?;
    }
    summarize(&a.input, &a.out, &edit, start.elapsed().as_secs_f64());
    Ok(())
}

/// `panels`, then the edit's result with its new faces marked, as a PNG.
pub(super) fn save_edit_render(panels: &[Panel<'_>], edit: &Edit, png: &Path) -> Result<()> {
    let new: Vec<bool> = (0..edit.unit.num_faces()).map(|f| f >= edit.kept_faces).collect();
    let caption = format!("after: {} kept + {} new", edit.kept_faces, edit.new_faces());
    let mut all = panels.to_vec();
    all.push(Panel::new(Item::Marked(&edit.unit, &new), caption));
    crate::report::save_panels(&all, 384, png)
}

/// The edit's one-line summary on stderr.
pub(super) fn summarize(input: &Path, out: &Path, edit: &Edit, seconds: f64) {
    let topo = topology(&edit.mesh);
    eprintln!(
        "{} → {}: {} faces kept, {} new of {} asked ({} collapsed when decoded, {} dropped to keep edges \
         manifold{}{}{}) in {seconds:.1} s ({} vertices, {} non-manifold edges, {} boundary edges{})",
        input.display(),
        out.display(),
        edit.kept_faces,
        edit.new_faces(),
        edit.new_asked,
        edit.collapsed,
        edit.non_manifold_dropped,
        match edit.fit {
            Some(fit) => format!("; {} new vertices fitted to the input points", fit.vertices_moved),
            None => String::new(),
        },
        super::orient_note(edit.orient.as_ref()),
        super::choice_note(edit.choice.as_ref()),
        edit.mesh.num_vertices(),
        topo.non_manifold_edges,
        topo.boundary_edges,
        if topo.watertight { ", watertight" } else { "" }
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boxes_and_face_lists_parse_or_say_why_not() {
        let b = parse_box("0, -1.5,2,1,0,3e0").unwrap();
        assert_eq!((b.min, b.max), ([0.0, -1.5, 2.0], [1.0, 0.0, 3.0]));
        for (bad, why) in [("1,2,3", "got 3"), ("a,0,0,1,1,1", "six finite"), ("0,2,0,1,1,1", "the y minimum 2")] {
            let e = parse_box(bad).unwrap_err().to_string();
            assert!(e.contains(why), "{bad}: {e}");
        }
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("faces.txt");
        std::fs::write(&p, "# region\n1, 2 3\n\n7 # the handle\n").unwrap();
        assert_eq!(read_face_list(&p).unwrap(), [1, 2, 3, 7]);
        std::fs::write(&p, "1\n2 -3\n").unwrap();
        let e = read_face_list(&p).unwrap_err().to_string();
        assert!(e.contains("faces.txt:2: \"-3\" is not a face index"), "{e}");
        std::fs::write(&p, "# nothing\n").unwrap();
        assert!(read_face_list(&p).unwrap_err().to_string().contains("lists no face index"));
    }
}

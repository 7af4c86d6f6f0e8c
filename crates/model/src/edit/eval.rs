//! The editing evaluation (`tssr eval --task inpaint|complete`): on held-out shapes, remove a part of
//! the ground truth, let the model fill it with the rest kept, and measure the filled part against
//! the removed one and the whole against the ground truth, beside regenerating the whole mesh from
//! the full point cloud with the same model.
//!
//! - In-painting: a box around a random vertex, grown until it holds 10–40 % of the faces (uniform);
//!   K = the faces it selects; the condition is the whole shape's cloud.
//! - Completion: a random plane through the shape at a 30–70 % quantile of the face centroids; the
//!   faces on its lower side are kept, the scan is the other side's surface (4 points per model point),
//!   K = the faces there.

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tssr_mesh::geom::{self, Aabb};
use tssr_mesh::io::Input;
use tssr_mesh::metrics::Metrics;
use tssr_mesh::tokenizer::{tokenize, FaceCount, TokenizerOptions, Vocab};
use tssr_mesh::topology::{topology, TopologyReport};
use tssr_mesh::Mesh;

use super::{split, Edit, EditOptions, Region};
use crate::data::derive;
use crate::error::{ModelError, Result};
use crate::eval::{measure, Case, EvalOptions};
use crate::infer::{Condition, Model};
use crate::tssr::SamplerOptions;

/// Which edit is evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EditTask {
    /// Regenerate a box of the shape, the rest kept.
    Inpaint,
    /// Generate one side of the shape from its points, the other side kept.
    Complete,
}

/// The measures of one edited case.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EditRow {
    /// The case's name.
    pub name: String,
    /// Faces of the ground truth.
    pub gt_faces: usize,
    /// Faces removed (K, the new faces asked for).
    pub removed: usize,
    /// New faces in the output.
    pub new_faces: usize,
    /// The new faces against the removed part of the ground truth (None: no new face with area).
    pub region: Option<Metrics>,
    /// The whole output against the ground truth.
    pub whole: Option<Metrics>,
    /// Topology of the whole output.
    pub topology: TopologyReport,
    /// Regenerating the whole mesh (N = the ground truth's tokenized count) from the full cloud: its
    /// faces in the region (in-painting: with a vertex in the box; completion: centroid beyond the
    /// plane) against the removed part.
    pub regen_region: Option<Metrics>,
    /// The whole regenerated mesh against the ground truth.
    pub regen_whole: Option<Metrics>,
    /// Seconds for the edit (the sampler and the assembly).
    pub seconds: f64,
}

/// A case's edit: the output and the regions that produced it (for renders).
pub struct EditOutcome {
    /// The measures.
    pub row: EditRow,
    /// Which ground-truth faces were removed.
    pub removed: Vec<bool>,
    /// The edit.
    pub edit: Edit,
}

/// `mesh`'s faces that `keep` flags, with their vertices.
fn faces_where(mesh: &Mesh, keep: impl Fn(usize) -> bool) -> Result<Mesh> {
    let flag: Vec<bool> = (0..mesh.num_faces()).map(|f| !keep(f)).collect();
    Ok(split(mesh, &flag)?.0)
}

/// The centroid of face `f`.
fn centroid(mesh: &Mesh, f: usize) -> geom::V3 {
    let t = mesh.triangle(f);
    geom::scale(geom::add(geom::add(t[0], t[1]), t[2]), 1.0 / 3.0)
}

/// The in-painting box of case `i`: around a random vertex, the smallest cube (Chebyshev radius) that
/// holds a uniform 10–40 % of the faces by their nearest vertex.
fn inpaint_box(mesh: &Mesh, rng: &mut impl Rng) -> Aabb {
    let v = mesh.vertices();
    let c = geom::to64(v[rng.random_range(0..v.len())]);
    let share: f64 = rng.random_range(0.1..=0.4);
    let cheb = |i: u32| (0..3).map(|a| (v[i as usize][a] as f64 - c[a]).abs()).fold(0.0, f64::max);
    let mut radius: Vec<f64> =
        mesh.faces().iter().map(|f| f.iter().map(|&i| cheb(i)).fold(f64::MAX, f64::min)).collect();
    radius.sort_by(f64::total_cmp);
    let m = ((share * radius.len() as f64).round() as usize).clamp(1, radius.len() - 1);
    let r = radius[m - 1];
    Aabb { min: c.map(|x| x - r), max: c.map(|x| x + r) }
}

/// The completion plane of case `i`: a random unit normal and the offset at a uniform 30–70 %
/// quantile of the face centroids along it. Returns per face whether it is beyond (removed).
fn complete_side(mesh: &Mesh, rng: &mut impl Rng) -> Vec<bool> {
    let d = loop {
        let d: geom::V3 = std::array::from_fn(|_| rng.random_range(-1.0..=1.0));
        let n = geom::norm(d);
        if n > 0.1 && n <= 1.0 {
            break geom::scale(d, 1.0 / n);
        }
    };
    let along: Vec<f64> = (0..mesh.num_faces()).map(|f| geom::dot(centroid(mesh, f), d)).collect();
    let mut sorted = along.clone();
    sorted.sort_by(f64::total_cmp);
    let q: f64 = rng.random_range(0.3..=0.7);
    let offset = sorted[((q * sorted.len() as f64) as usize).min(sorted.len() - 1)];
    along.iter().map(|&a| a > offset).collect()
}

/// Whether face `f` of a mesh lies in the edited region.
type InRegion = Box<dyn Fn(&Mesh, usize) -> bool>;

/// Evaluate `task` on case `i` (seeded by `opts.seed` and `i`).
pub fn evaluate_edit(model: &Model, case: &Case, i: u64, task: EditTask, opts: &EvalOptions) -> Result<EditOutcome> {
    let vocab = Vocab::new(model.config().bins)?;
    let gt = &case.mesh;
    let gt_tokens = tokenize(gt, &TokenizerOptions { vocab, up: case.up, normalize: true })?.tokens;
    if gt_tokens.is_empty() {
        return Err(ModelError::Input(format!("{}: no face survives quantisation", case.name)));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(derive(opts.seed, 5, i));
    let sampler = SamplerOptions { seed: derive(opts.sampler.seed, 3, i), ..opts.sampler };
    let point_seed = derive(opts.seed, 2, i);
    let how = EditOptions { up: case.up, sampler, point_seed };
    let (removed, edit, seconds, in_region): (Vec<bool>, Edit, f64, InRegion) = match task {
        EditTask::Inpaint => {
            let b = inpaint_box(gt, &mut rng);
            let region = Region::Box(b);
            let removed = region.select(gt)?;
            let k = FaceCount::new(removed.iter().filter(|&&r| r).count())?;
            let start = Instant::now();
            let edit = model.inpaint(gt, &region, k, &how, |_| {})?;
            let inside = move |m: &Mesh, f: usize| {
                m.faces()[f].iter().any(|&v| {
                    let p = m.vertices()[v as usize];
                    (0..3).all(|a| (b.min[a]..=b.max[a]).contains(&(p[a] as f64)))
                })
            };
            (removed, edit, start.elapsed().as_secs_f64(), Box::new(inside))
        }
        EditTask::Complete => {
            let removed = complete_side(gt, &mut rng);
            if removed.iter().all(|&r| r) || !removed.iter().any(|&r| r) {
                return Err(ModelError::Input(format!("{}: the plane left one side empty", case.name)));
            }
            let (kept, beyond) = split(gt, &removed)?;
            let k = FaceCount::new(beyond.num_faces())?;
            let start = Instant::now();
            let edit = model.complete(&Input::Mesh(beyond.clone()), &kept, k, &how, |_| {})?;
            // The regenerated faces on the removed side: nearer the removed part than the kept one.
            let (near_removed, near_kept) = (tssr_mesh::bvh::Bvh::new(&beyond), tssr_mesh::bvh::Bvh::new(&kept));
            let beyond_plane = move |m: &Mesh, f: usize| {
                let c = centroid(m, f);
                let d = |b: &tssr_mesh::bvh::Bvh| b.closest(c).map_or(f64::MAX, |h| h.distance);
                d(&near_removed) < d(&near_kept)
            };
            (removed, edit, start.elapsed().as_secs_f64(), Box::new(beyond_plane))
        }
    };
    let removed_gt = faces_where(gt, |f| removed[f])?;
    let new_part = faces_where(&edit.mesh, |f| f >= edit.kept_faces)?;

    let cond = Condition::for_model(&Input::Mesh(gt.clone()), case.up, model.config(), point_seed)?;
    let n = FaceCount::new(gt_tokens.num_faces().min(model.config().max_faces))?;
    let regen = model.generate(&cond, n, &sampler, |_| {})?.mesh;
    let regen_part = faces_where(&regen, |f| in_region(&regen, f))?;

    let row = EditRow {
        name: case.name.clone(),
        gt_faces: gt.num_faces(),
        removed: edit.new_asked,
        new_faces: edit.new_faces(),
        region: measure(&new_part, &removed_gt, opts, i)?,
        whole: measure(&edit.mesh, gt, opts, i)?,
        topology: topology(&edit.mesh),
        regen_region: measure(&regen_part, &removed_gt, opts, i)?,
        regen_whole: measure(&regen, gt, opts, i)?,
        seconds,
    };
    Ok(EditOutcome { row, removed, edit })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::{procedural_cases, FaceStrategy, HeldOut};
    use crate::nn::init::seeded_network;
    use crate::Config;
    use tssr_mesh::shapes::ShapeOptions;

    #[test]
    fn both_tasks_remove_a_part_and_measure_it() {
        let cfg = Config { max_faces: 60, ..Config::micro() };
        let net = seeded_network(&cfg, 2, &candle_core::Device::Cpu).unwrap().1;
        let model = Model::from_network(crate::arch::Network::Tssr(net));
        let cases =
            procedural_cases(2, HeldOut::Validation, &ShapeOptions { max_faces: 40, ..Default::default() }).unwrap();
        let opts = EvalOptions {
            strategy: FaceStrategy::S1,
            sampler: SamplerOptions { steps: 2, ..Default::default() },
            seed: 0,
            metric_points: 500,
        };
        for task in [EditTask::Inpaint, EditTask::Complete] {
            for (i, case) in cases.iter().enumerate() {
                let o = evaluate_edit(&model, case, i as u64, task, &opts).unwrap();
                let removed = o.removed.iter().filter(|&&r| r).count();
                assert_eq!(o.row.removed, removed, "{task:?}: K is the removed count");
                assert!(removed > 0 && removed < case.mesh.num_faces());
                if task == EditTask::Inpaint {
                    let share = removed as f64 / case.mesh.num_faces() as f64;
                    assert!((0.05..=0.6).contains(&share), "{share}");
                }
                assert_eq!(o.edit.kept_faces, case.mesh.num_faces() - removed);
                assert!(o.row.whole.is_some(), "the kept part alone has area");
                // Seeded: the same case gives the same row.
                let again = evaluate_edit(&model, case, i as u64, task, &opts).unwrap();
                assert_eq!(o.edit.mesh, again.edit.mesh);
            }
        }
    }
}

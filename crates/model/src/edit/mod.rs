//! Editing with the diffusion model (method.md §5.3; an addition to the paper, which names it as
//! future work): regenerate a region of a mesh with the rest kept face for face (in-painting), or
//! generate what a partial mesh lacks to fit a point cloud (completion). Both run the sampler on a
//! [`Canvas`]: the kept faces as fixed tokens in the whole shape's frame, K new slots as [MASK]
//! where faces of the missing part would sort.

mod assemble;
mod eval;
mod region;

pub use eval::{evaluate_edit, EditOutcome, EditRow, EditTask};
pub use region::Region;

use tssr_mesh::bvh::Bvh;
use tssr_mesh::fit::{fit_vertices_after, FitOptions, FitReport};
use tssr_mesh::io::Input;
use tssr_mesh::orient::OrientReport;
use tssr_mesh::pointcloud::sample_points;
use tssr_mesh::tokenizer::{tokenize_in, Convention, FaceCount, Frame, TokenSeq, UpAxis, Vocab};
use tssr_mesh::{geom, Mesh, PointCloud};

use crate::candidates::{best_of, Choice};
use crate::error::{ModelError, Result};
use crate::infer::{orient_after_choice, Condition, Model};
use crate::tssr::canvas::{Canvas, FaceTokens};
use crate::tssr::sampler::{SamplerOptions, StepReport};

/// What an edit produced.
#[derive(Clone, Debug)]
pub struct Edit {
    /// The result in the input's frame: the kept faces first, exactly as the input had them (vertex
    /// positions bit for bit, face and corner order), then the new faces.
    pub mesh: Mesh,
    /// The same mesh in the unit frame (z up).
    pub unit: Mesh,
    /// The frame of the edit: the input's unit frame (in-painting: the whole mesh's; completion: the
    /// points' and the kept mesh's together).
    pub frame: Frame,
    /// The result re-tokenized by the tokenizer's rules (the canvas re-sorted).
    pub tokens: TokenSeq,
    /// Kept faces (the first `kept_faces` of `mesh`).
    pub kept_faces: usize,
    /// K: new faces asked for.
    pub new_asked: usize,
    /// New faces dropped because they collapsed: their corners merged (welding, or onto one kept
    /// vertex) or lie on a line of the grid.
    pub collapsed: usize,
    /// New faces dropped because they would give an edge a third face or repeat a face.
    pub non_manifold_dropped: usize,
    /// What fitting the new vertices to the input points did (with [`SamplerOptions::fit`]; the
    /// kept vertices never move).
    pub fit: Option<FitReport>,
    /// What orienting the new faces did (with [`SamplerOptions::orient`]; the kept faces keep their
    /// winding and count as the new faces' neighbours).
    pub orient: Option<OrientReport>,
    /// Which candidate was kept (with [`SamplerOptions::candidates`] > 1): the one whose whole mesh,
    /// kept faces and new, is closest to the input points.
    pub choice: Option<Choice>,
}

/// How an edit reads its input and samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EditOptions {
    /// The input's up axis (the output keeps it).
    pub up: UpAxis,
    /// The sampler (its own seed included).
    pub sampler: SamplerOptions,
    /// The seed of the condition's point sampling.
    pub point_seed: u64,
}

impl Edit {
    /// New faces in the result.
    pub fn new_faces(&self) -> usize {
        self.mesh.num_faces() - self.kept_faces
    }
}

/// A mesh split by a per-face flag: (faces where it is false, faces where it is true), each with only
/// its own vertices, in the input's order and coordinates.
fn split(mesh: &Mesh, flag: &[bool]) -> Result<(Mesh, Mesh)> {
    let part = |want: bool| -> Result<Mesh> {
        let faces = mesh.faces().iter().zip(flag).filter(|(_, &f)| f == want).map(|(f, _)| *f).collect();
        Ok(Mesh::new(mesh.vertices().to_vec(), faces)?.without_unreferenced())
    };
    Ok((part(false)?, part(true)?))
}

/// Keys for `k` new slots from grid cells `[x, y, z]` of the missing part: `k` evenly spaced
/// quantiles of the cells in (z, y, x) order, each as the key of a face whose first vertex is that
/// cell, so that the slot sorts with the faces that start there.
fn slot_keys(cells: &[[u32; 3]], k: usize) -> Vec<FaceTokens> {
    let mut zyx: Vec<[u32; 3]> = cells.iter().map(|&[x, y, z]| [z, y, x]).collect();
    if zyx.is_empty() {
        return vec![[0; 9]; k]; // nothing known of the missing part: the slots lead the sequence
    }
    zyx.sort_unstable();
    (0..k)
        .map(|j| {
            let [z, y, x] = zyx[((2 * j + 1) * zyx.len()) / (2 * k)];
            [z, y, x, 0, 0, 0, 0, 0, 0]
        })
        .collect()
}

/// The surface area a point cloud samples, from its spacing: with density ρ the k-th nearest
/// neighbour lies at r_k with ρπr_k² ≈ k, so the area n/ρ ≈ n·π·mean(r_k²)/k (on at most 4,096 of
/// the points, queried at 256).
fn sampled_area(points: &[[f32; 3]]) -> f64 {
    const K: usize = 8;
    let stride = points.len().div_ceil(4096).max(1);
    let pts: Vec<geom::V3> = points.iter().step_by(stride).map(|&p| geom::to64(p)).collect();
    if pts.len() <= K {
        return 0.0;
    }
    let queries: Vec<&geom::V3> = pts.iter().step_by(pts.len().div_ceil(256)).collect();
    let mean_r2 = queries
        .iter()
        .map(|&&q| {
            let mut d: Vec<f64> = pts.iter().map(|&p| geom::dot(geom::sub(p, q), geom::sub(p, q))).collect();
            // d[0] after selection is the query itself (0): the K-th neighbour is at index K.
            d.select_nth_unstable_by(K, f64::total_cmp);
            d[K]
        })
        .sum::<f64>()
        / queries.len() as f64;
    pts.len() as f64 * std::f64::consts::PI * mean_r2 / K as f64
}

impl Model {
    /// In-paint: regenerate the faces of `mesh` that `region` selects as `new_faces` new ones, the
    /// others kept. The condition is the whole input's point cloud; the new slots sit where the
    /// selected faces sorted.
    pub fn inpaint(
        &self,
        mesh: &Mesh,
        region: &Region,
        new_faces: FaceCount,
        opts: &EditOptions,
        on_step: impl FnMut(&StepReport<'_>),
    ) -> Result<Edit> {
        let selected = region.select(mesh)?;
        let (kept, removed) = split(mesh, &selected)?;
        let cond = Condition::for_model(&Input::Mesh(mesh.clone()), opts.up, self.config(), opts.point_seed)?;
        let vocab = Vocab::new(self.config().bins)?;
        let cells: Vec<[u32; 3]> = removed
            .faces()
            .iter()
            .map(|f| {
                let q = f
                    .map(|i| Convention::Tssr.quantize(&cond.frame, vocab, geom::to64(removed.vertices()[i as usize])));
                *q.iter().min_by_key(|&&[x, y, z]| (z, y, x)).expect("three corners")
            })
            .collect();
        self.edit(&cond, &kept, &cells, new_faces, &opts.sampler, on_step)
    }

    /// Complete: generate `new_faces` faces that, with `kept` (kept face for face), fit `scan` (the
    /// same coordinates as `kept`): a point cloud with normals, or a mesh standing for its surface
    /// (4 area-uniform samples per model point). The condition is the scan with the kept mesh's
    /// surface sampled at the scan's density (so the network sees the whole shape); the new slots sit
    /// where faces through the scan points off the kept surface would sort.
    pub fn complete(
        &self,
        scan: &Input,
        kept: &Mesh,
        new_faces: FaceCount,
        opts: &EditOptions,
        on_step: impl FnMut(&StepReport<'_>),
    ) -> Result<Edit> {
        let (up, point_seed) = (opts.up, opts.point_seed);
        let sampled;
        let scan = match scan {
            Input::Points(c) => c,
            Input::Mesh(m) => {
                sampled = sample_points(m, 4 * self.config().points, point_seed)?;
                &sampled
            }
        };
        if scan.is_empty() {
            return Err(ModelError::Input("the point cloud is empty".into()));
        }
        if kept.num_faces() == 0 {
            return Err(ModelError::Input("the mesh to keep has no faces".into()));
        }
        let kept = kept.without_unreferenced();
        let all: Vec<[f32; 3]> = scan.points().iter().chain(kept.vertices()).copied().collect();
        let frame = Frame::fit_points(&all, up)?;

        let area = sampled_area(scan.points());
        let n = scan.len();
        let extra = match area > 0.0 {
            true => ((n as f64 * kept.total_area() / area).round() as usize).clamp(1, 4 * n),
            false => n,
        };
        let samples = sample_points(&kept, extra, point_seed)?;
        let merged = PointCloud::new(
            all[..n].iter().chain(samples.points()).copied().collect(),
            scan.has_normals().then(|| scan.normals().iter().chain(samples.normals()).copied().collect()),
        )?;
        let cond = Condition::from_points_in(&merged, frame, self.config().points, point_seed)?;

        let vocab = Vocab::new(self.config().bins)?;
        let kept_unit = frame.mesh_to_unit(&kept)?;
        let bvh = Bvh::new(&kept_unit);
        let off = 1.5 / vocab.bins() as f64; // 1.5 bins in the unit frame
        let stride = n.div_ceil(4096).max(1);
        let cell = |p: [f32; 3]| Convention::Tssr.quantize(&frame, vocab, geom::to64(p));
        let mut cells: Vec<[u32; 3]> = scan
            .points()
            .iter()
            .step_by(stride)
            .filter(|&&p| bvh.closest(frame.to_unit(geom::to64(p))).is_none_or(|c| c.distance > off))
            .map(|&p| cell(p))
            .collect();
        if cells.is_empty() {
            // The scan lies on the kept surface: spread the new slots over all of it.
            cells = scan.points().iter().step_by(stride).map(|&p| cell(p)).collect();
        }
        self.edit(&cond, &kept, &cells, new_faces, &opts.sampler, on_step)
    }

    /// The shared part of an edit: the canvas of `kept` and `new_faces` slots keyed by `cells`, the
    /// sampler, the assembly; with `opts.candidates` > 1, the best of that many.
    fn edit(
        &self,
        cond: &Condition,
        kept: &Mesh,
        cells: &[[u32; 3]],
        new_faces: FaceCount,
        opts: &SamplerOptions,
        on_step: impl FnMut(&StepReport<'_>),
    ) -> Result<Edit> {
        let each = self.network().step_reports(opts);
        let once = |_: usize, o: &SamplerOptions, hook: &mut dyn FnMut(&StepReport<'_>)| {
            self.edit_once(cond, kept, cells, new_faces, o, hook)
        };
        let (edit, choice) = best_of(opts, each, &cond.cloud, on_step, once, |e: &Edit| &e.unit)?;
        // Orienting moves no vertex, so it comes after the choice (which samples the surfaces); the
        // kept faces keep their winding.
        if !opts.orient {
            return Ok(Edit { choice, ..edit });
        }
        let (unit, mesh, orient) = orient_after_choice(&edit.unit, &edit.mesh, &cond.cloud, kept.num_faces())?;
        let tokens = tokenize_in(&mesh, edit.frame, Vocab::new(self.config().bins)?).tokens;
        Ok(Edit { tokens, mesh, unit, orient: Some(orient), choice, ..edit })
    }

    /// One run of [`Model::edit`] with `opts`' own seed.
    fn edit_once(
        &self,
        cond: &Condition,
        kept: &Mesh,
        cells: &[[u32; 3]],
        new_faces: FaceCount,
        opts: &SamplerOptions,
        on_step: impl FnMut(&StepReport<'_>),
    ) -> Result<Edit> {
        let vocab = Vocab::new(self.config().bins)?;
        let kept_tokens = tokenize_in(kept, cond.frame, vocab).tokens;
        let k = new_faces.get();
        let canvas = Canvas::place(kept_tokens.faces().copied().collect(), slot_keys(cells, k))?;
        self.check_faces(canvas.faces()).map_err(|e| {
            ModelError::Input(format!(
                "{} kept faces ({} on the model's grid) and {k} new ones: {e}",
                kept.num_faces(),
                canvas.kept_faces()
            ))
        })?;
        let tokens = self.network().sample_canvas(&cond.cloud, &canvas, opts, on_step)?;
        let a = assemble::assemble(kept, &cond.frame, vocab, &tokens, &canvas, opts.decode_options())?;
        let unit = cond.frame.mesh_to_unit(&a.mesh)?;
        let (mesh, unit, fit) = match opts.fit > 0.0 {
            true => {
                let (mesh, fitted, report) =
                    fit_new_vertices(&a.mesh, &unit, kept.num_vertices(), cond, vocab, opts.fit)?;
                (mesh, fitted, Some(report))
            }
            false => (a.mesh, unit, None),
        };
        Ok(Edit {
            tokens: tokenize_in(&mesh, cond.frame, vocab).tokens,
            unit,
            frame: cond.frame,
            mesh,
            kept_faces: kept.num_faces(),
            new_asked: k,
            collapsed: a.collapsed,
            non_manifold_dropped: a.non_manifold_dropped,
            fit,
            orient: None,
            choice: None,
        })
    }
}

/// `mesh` (in the input's frame, its first `kept` vertices the kept ones; `unit` the same in the
/// unit frame) with the other vertices moved by up to `shift` bins to fit `cond`'s points, in both
/// frames; the kept vertices stay bit for bit (they are not mapped to the unit frame and back).
fn fit_new_vertices(
    mesh: &Mesh,
    unit: &Mesh,
    kept: usize,
    cond: &Condition,
    vocab: Vocab,
    shift: f64,
) -> Result<(Mesh, Mesh, FitReport)> {
    let (fitted, report) = fit_vertices_after(unit, &cond.cloud, kept, &FitOptions::for_bins(vocab.bins(), shift));
    let vertices = mesh.vertices()[..kept]
        .iter()
        .copied()
        .chain(fitted.vertices()[kept..].iter().map(|&u| geom::to32(cond.frame.from_unit(geom::to64(u)))))
        .collect();
    Ok((Mesh::new(vertices, mesh.faces().to_vec())?, fitted, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arch::Network;
    use crate::config::Config;
    use crate::nn::init::seeded_network;
    use rand::{Rng, SeedableRng};
    use tssr_mesh::geom::Aabb;
    use tssr_mesh::shapes::{procedural, ShapeOptions};
    use tssr_mesh::tokenizer::DecodeOptions;
    use tssr_mesh::topology::topology;

    fn model() -> Model {
        let cfg = Config { max_faces: 120, ..Config::micro() };
        Model::from_network(Network::Tssr(seeded_network(&cfg, 7, &candle_core::Device::Cpu).unwrap().1))
    }

    fn shape(seed: u64) -> Mesh {
        let opts = ShapeOptions { max_faces: 60, ..Default::default() };
        // Off the unit box, y up: the kept faces must come back in these coordinates.
        procedural(seed, &opts).mesh.map_vertices(|[x, y, z]| [3.0 * x - 7.25, 3.0 * z + 0.1, 3.0 * y]).unwrap()
    }

    /// Every kept face of `input` (those not `selected`) is in `edit.mesh`, in input order, its
    /// corners bit-identical positions; every new face is a proper triangle, no face repeats and no
    /// edge has three faces.
    fn check(input: &Mesh, selected: &[bool], edit: &Edit) {
        let kept: Vec<[u32; 3]> = input.faces().iter().zip(selected).filter(|(_, &s)| !s).map(|(f, _)| *f).collect();
        assert_eq!(edit.kept_faces, kept.len());
        let bits = |m: &Mesh, i: u32| m.vertices()[i as usize].map(f32::to_bits);
        for (out, inp) in edit.mesh.faces().iter().zip(&kept) {
            assert_eq!(out.map(|i| bits(&edit.mesh, i)), inp.map(|i| bits(input, i)));
        }
        for f in &edit.mesh.faces()[edit.kept_faces..] {
            assert!(f[0] != f[1] && f[1] != f[2] && f[0] != f[2], "{f:?}");
        }
        assert_eq!(topology(&edit.mesh).degenerate_faces, topology(input).degenerate_faces, "no new face without area");
        let mut sets = std::collections::HashSet::new();
        assert!(edit.mesh.faces().iter().all(|f| {
            let mut s = *f;
            s.sort_unstable();
            sets.insert(s)
        }));
        assert_eq!(topology(&edit.mesh).non_manifold_edges, 0);
        assert_eq!(edit.new_faces() + edit.collapsed + edit.non_manifold_dropped, edit.new_asked);
    }

    #[test]
    fn inpainting_keeps_every_other_face_bit_for_bit() {
        let m = model();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut edited = 0;
        for seed in 0..8u64 {
            let input = shape(seed);
            assert_eq!(topology(&input).non_manifold_edges, 0);
            // A box around a random vertex, or a random face list.
            let region = if seed % 2 == 0 {
                let c = geom::to64(input.vertices()[rng.random_range(0..input.num_vertices())]);
                let r = rng.random_range(0.3..1.2);
                Region::Box(Aabb { min: c.map(|v| v - r), max: c.map(|v| v + r) })
            } else {
                Region::Faces((0..rng.random_range(1..6)).map(|_| rng.random_range(0..input.num_faces())).collect())
            };
            let Ok(selected) = region.select(&input) else { continue };
            let k = FaceCount::new(rng.random_range(1..12)).unwrap();
            // Half of the edits fit the new vertices to the points: the kept ones must not move.
            let fit = if seed % 4 < 2 { 1.5 } else { 0.0 };
            let sampler = SamplerOptions { steps: 3, seed, fit, ..Default::default() };
            let opts = EditOptions { up: UpAxis::Y, sampler, point_seed: seed };
            let edit = m.inpaint(&input, &region, k, &opts, |_| {}).unwrap();
            check(&input, &selected, &edit);
            assert_eq!(edit.fit.is_some(), fit > 0.0);
            edited += 1;
            let again = tokenize_in(&edit.mesh, edit.frame, Vocab::new(m.config().bins).unwrap()).tokens;
            assert_eq!(edit.tokens, again, "the result's tokens are its re-sorted tokenization");
        }
        assert!(edited >= 6, "only {edited} of 8 regions selected part of their shape");
    }

    #[test]
    fn completion_keeps_the_partial_mesh_and_adds_faces_where_the_points_are() {
        let m = model();
        let input = shape(3);
        // Keep the faces below the middle height (y up); the scan is the surface above it.
        let mid = input.bbox().center()[1];
        let selected: Vec<bool> =
            (0..input.num_faces()).map(|f| input.triangle(f).iter().all(|v| v[1] > mid)).collect();
        let (kept, above) = split(&input, &selected).unwrap();
        let scan = sample_points(&above, 2000, 1).unwrap();
        let sampler = SamplerOptions { steps: 3, fit: 1.5, ..Default::default() };
        let opts = EditOptions { up: UpAxis::Y, sampler, point_seed: 0 };
        let k = FaceCount::new(above.num_faces()).unwrap();
        let edit = m.complete(&Input::Points(scan.clone()), &kept, k, &opts, |_| {}).unwrap();
        assert_eq!(&edit.mesh.vertices()[..kept.num_vertices()], kept.vertices());
        assert_eq!(&edit.mesh.faces()[..kept.num_faces()], kept.faces());
        assert_eq!(edit.new_faces() + edit.collapsed + edit.non_manifold_dropped, above.num_faces());
        let e = m.complete(&Input::Points(PointCloud::default()), &kept, k, &opts, |_| {}).unwrap_err();
        assert!(e.to_string().contains("empty"), "{e}");
        let e = m.complete(&Input::Points(scan.clone()), &Mesh::empty(), k, &opts, |_| {}).unwrap_err();
        assert!(e.to_string().contains("no faces"), "{e}");
        let too_many = FaceCount::new(200).unwrap();
        let e = m.complete(&Input::Points(scan.clone()), &kept, too_many, &opts, |_| {}).unwrap_err().to_string();
        assert!(e.contains("kept faces") && e.contains("200 new ones"), "{e}");
    }

    /// A new vertex on (or within the weld radius of) a kept vertex's cell becomes that kept vertex,
    /// so the new faces connect to the kept ones; elsewhere it is new.
    #[test]
    fn new_vertices_on_a_kept_cell_reuse_the_kept_vertex() {
        let vocab = Vocab::new(16).unwrap();
        let kept = Mesh::new(vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], vec![[0, 1, 2]]).unwrap();
        let frame = Frame::fit(&kept, UpAxis::Z).unwrap();
        let cell = |v: [f32; 3]| Convention::Tssr.quantize(&frame, vocab, geom::to64(v));
        let [x1, y1, z1] = cell([1.0, 0.0, 0.0]);
        let [x2, y2, z2] = cell([0.0, 1.0, 0.0]);
        // A new face on the kept edge 1–2 and a third corner one bin off vertex 1 plus a far one.
        let new = [z1, y1, x1 - 8, z2, y2, x2 + 1, z1 + 3, y1 + 3, x1 - 3];
        let kept_tokens = tokenize_in(&kept, frame, vocab).tokens;
        let canvas = Canvas::place(kept_tokens.faces().copied().collect(), vec![new]).unwrap();
        let tokens: Vec<u32> = canvas
            .slots()
            .iter()
            .flat_map(|s| match s {
                crate::tssr::canvas::Slot::Kept(t) => *t,
                _ => new,
            })
            .collect();
        let tokens = TokenSeq::new(tokens).unwrap();
        let a = assemble::assemble(&kept, &frame, vocab, &tokens, &canvas, DecodeOptions::welding(1, false)).unwrap();
        assert_eq!(a.mesh.num_faces(), 2);
        let f = a.mesh.faces()[1];
        assert!(f.contains(&2), "within 1 bin of vertex 2: reused {f:?}");
        assert_eq!(a.mesh.num_vertices(), 5, "the other two corners are new");
        let exact = assemble::assemble(&kept, &frame, vocab, &tokens, &canvas, DecodeOptions::exact()).unwrap();
        assert_eq!(exact.mesh.num_vertices(), 6, "weld 0: only an exact cell is reused (none here)");
    }

    #[test]
    fn slots_follow_the_quantiles_of_the_missing_cells() {
        let cells: Vec<[u32; 3]> = (0..10).map(|z| [5, 5, z]).collect();
        let keys = slot_keys(&cells, 2);
        assert_eq!(keys.iter().map(|k| k[0]).collect::<Vec<_>>(), [2, 7]);
        assert_eq!(slot_keys(&[], 3), vec![[0; 9]; 3]);
    }

    #[test]
    fn the_sampled_area_of_a_cloud_is_close_to_its_surface() {
        let square = Mesh::new(
            vec![[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 2.0, 0.0], [0.0, 2.0, 0.0]],
            vec![[0, 1, 2], [0, 2, 3]],
        )
        .unwrap();
        let cloud = sample_points(&square, 3000, 4).unwrap();
        let a = sampled_area(cloud.points());
        assert!((a - 4.0).abs() < 0.25 * 4.0, "{a}");
    }
}

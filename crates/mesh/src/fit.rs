//! Vertices fitted to the input points (an addition to the method; the sampler's `fit` = 0 leaves
//! the decoder's grid vertices, as the paper does).
//!
//! A decoded mesh has every vertex on the V-bin grid, and a token one bin off puts its vertex a
//! bin (1/V of the unit frame) away from the surface it belongs to: at V = 64 that is 1.6 × the
//! F1 threshold. The input point cloud says where the surface is. [`fit_vertices`] moves each
//! vertex by at most [`FitOptions::max_shift`] per axis so that the faces pass through the input
//! points nearest them, and never so far that a face flips or collapses:
//!
//! 1. every input point within [`FitOptions::radius`] of the mesh (and, where the cloud has
//!    normals, facing along the closest face's normal within 60°, either way round) is matched to
//!    its closest point `q` on face `f`, with barycentric weights `b` of `q` in `f`;
//! 2. the vertex displacements `δ` minimise the point-to-plane energy
//!    `Σ_p (n_f · (Σ_i b_i δ_{f_i}) − n_f · (p − q))² + λ ‖δ‖²` (one Gauss–Newton step of
//!    point-to-plane ICP with the vertices as unknowns; solved by conjugate gradients on the normal
//!    equations, matrix-free);
//! 3. each vertex is clamped to the box of ±`max_shift` around where the decoder put it (and to
//!    [`FitOptions::bounds`]); a vertex
//!    of a face that would flip (its normal against the decoded one) or lose most of its area is put
//!    back where the step started;
//! 4. repeated [`FitOptions::iterations`] times (the matches change as the faces move).
//!
//! The faces (indices) are never changed; a vertex with no matched point nearby does not move.

use crate::bvh::Bvh;
use crate::geom::{self, V3};
use crate::mesh::Mesh;
use crate::pointcloud::PointCloud;

/// How far and how hard [`fit_vertices`] fits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitOptions {
    /// Largest move of a vertex per axis from its decoded position (unit-frame length).
    pub max_shift: f64,
    /// Input points farther than this from the mesh are not matched (unit-frame length).
    pub radius: f64,
    /// Gauss–Newton iterations (matching, then one least-squares step).
    pub iterations: usize,
    /// The box (lowest and highest corner) no vertex may leave: for a decoded mesh the grid's
    /// extent, the unit frame's cube, so that the output stays inside the input's bounding cube.
    pub bounds: Option<[V3; 2]>,
}

impl FitOptions {
    /// Moves of at most `shift` bins per axis on a `bins`-bin grid of the unit frame (never out of
    /// its cube), input points matched within half a bin more, 4 iterations.
    pub fn for_bins(bins: u32, shift: f64) -> FitOptions {
        let bin = 1.0 / f64::from(bins.max(1));
        FitOptions {
            max_shift: shift * bin,
            radius: (shift + 0.5) * bin,
            iterations: 4,
            bounds: Some([[-0.5; 3], [0.5; 3]]),
        }
    }
}

/// What [`fit_vertices`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FitReport {
    /// Input points matched to a face in the last iteration.
    pub points_matched: usize,
    /// Vertices that ended away from their decoded position.
    pub vertices_moved: usize,
    /// The largest move of a vertex (Euclidean, unit-frame length).
    pub largest_move: f64,
    /// Vertex moves put back because a face would have flipped or collapsed (all iterations).
    pub reverted: usize,
}

/// Ridge weight λ of the least-squares step: keeps directions no point constrains at zero.
const RIDGE: f64 = 1e-3;
/// Cosine of the largest angle between a point's normal and its face's (either orientation).
const NORMAL_COS: f64 = 0.5;
/// A face may keep no less than this share of its decoded area along its decoded normal.
const MIN_AREA_SHARE: f64 = 0.1;
/// Conjugate-gradient iterations per least-squares step, at most.
const CG_ITERATIONS: usize = 100;

/// `mesh` with its vertices moved to fit `cloud` (the same frame), and what moved (module docs).
pub fn fit_vertices(mesh: &Mesh, cloud: &PointCloud, opts: &FitOptions) -> (Mesh, FitReport) {
    fit_vertices_after(mesh, cloud, 0, opts)
}

/// [`fit_vertices`] for the vertices after the first `fixed`, which stay where they are (an edit's
/// kept vertices).
pub fn fit_vertices_after(mesh: &Mesh, cloud: &PointCloud, fixed: usize, opts: &FitOptions) -> (Mesh, FitReport) {
    let faces = mesh.faces();
    let decoded: Vec<V3> = mesh.vertices().iter().map(|&v| geom::to64(v)).collect();
    let decoded_cross: Vec<V3> = faces.iter().map(|f| cross(&decoded, f)).collect();
    let mut report = FitReport::default();
    let mut pos = decoded.clone();
    if mesh.is_empty() || cloud.is_empty() || opts.iterations == 0 || opts.max_shift <= 0.0 {
        return (mesh.clone(), report);
    }
    for _ in 0..opts.iterations {
        let current = Mesh::new(pos.iter().map(|&v| geom::to32(v)).collect(), faces.to_vec())
            .expect("moving finite vertices keeps a mesh valid");
        let rows = match_points(&current, cloud, opts.radius);
        report.points_matched = rows.len();
        if rows.is_empty() {
            break;
        }
        let step = least_squares_step(&rows, pos.len(), fixed);
        let start = pos.clone();
        for (v, p) in pos.iter_mut().enumerate() {
            for a in 0..3 {
                let (mut lo, mut hi) = (decoded[v][a] - opts.max_shift, decoded[v][a] + opts.max_shift);
                if let Some([low, high]) = opts.bounds {
                    // A decoded vertex is inside the bounds, so the box stays non-empty.
                    (lo, hi) = (lo.max(low[a].min(decoded[v][a])), hi.min(high[a].max(decoded[v][a])));
                }
                p[a] = (p[a] + step[v][a]).clamp(lo, hi);
            }
        }
        report.reverted += keep_faces_valid(&mut pos, &start, faces, &decoded_cross);
    }
    for (p, d) in pos.iter().zip(&decoded) {
        let moved = geom::norm(geom::sub(*p, *d));
        if moved > 0.0 {
            report.vertices_moved += 1;
            report.largest_move = report.largest_move.max(moved);
        }
    }
    let fitted = Mesh::new(pos.iter().map(|&v| geom::to32(v)).collect(), faces.to_vec())
        .expect("moving finite vertices keeps a mesh valid");
    (fitted, report)
}

/// One matched input point: the row `n · (Σ_i b_i δ_{corners_i}) = residual` of the step's system.
#[derive(Clone, Copy, Debug)]
struct Row {
    corners: [usize; 3],
    weights: [f64; 3],
    normal: V3,
    residual: f64,
}

/// Step 1: the input points near the mesh, each matched to its closest face.
fn match_points(mesh: &Mesh, cloud: &PointCloud, radius: f64) -> Vec<Row> {
    let bvh = Bvh::new(mesh);
    let normals = cloud.has_normals().then(|| cloud.normals());
    let mut rows = Vec::with_capacity(cloud.len());
    for (i, &p) in cloud.points().iter().enumerate() {
        let p = geom::to64(p);
        let Some(hit) = bvh.closest(p) else { break };
        if hit.distance > radius {
            continue;
        }
        let f = mesh.faces()[hit.face];
        let [a, b, c] = mesh.triangle(hit.face);
        let n = geom::triangle_cross(a, b, c);
        if geom::norm(n) == 0.0 {
            continue; // a zero-area face has no plane to fit
        }
        let n = geom::normalize(n);
        if let Some(normals) = normals {
            if geom::dot(n, geom::to64(normals[i])).abs() < NORMAL_COS {
                continue; // the point lies on another part of the surface than this face
            }
        }
        rows.push(Row {
            corners: f.map(|v| v as usize),
            weights: barycentric(hit.point, a, b, c),
            normal: n,
            residual: geom::dot(n, geom::sub(p, hit.point)),
        });
    }
    rows
}

/// Step 2: `δ = argmin ‖J δ − r‖² + λ ‖δ‖²` by conjugate gradients on `(JᵀJ + λ) δ = Jᵀ r`, with
/// the first `fixed` vertices held at `δ = 0` (their columns of J dropped).
fn least_squares_step(rows: &[Row], vertices: usize, fixed: usize) -> Vec<V3> {
    // J x: one value per row; Jᵀ y: one vector per vertex.
    let apply = |x: &[V3]| -> Vec<f64> {
        rows.iter().map(|r| (0..3).map(|i| r.weights[i] * geom::dot(r.normal, x[r.corners[i]])).sum()).collect()
    };
    let apply_t = |y: &[f64], out: &mut [V3]| {
        out.fill([0.0; 3]);
        for (r, &y) in rows.iter().zip(y) {
            for i in 0..3 {
                let o = &mut out[r.corners[i]];
                *o = geom::add(*o, geom::scale(r.normal, r.weights[i] * y));
            }
        }
        let held = fixed.min(out.len());
        out[..held].fill([0.0; 3]);
    };
    let normal_op = |x: &[V3], out: &mut [V3]| {
        apply_t(&apply(x), out);
        for (o, xi) in out.iter_mut().zip(x) {
            *o = geom::add(*o, geom::scale(*xi, RIDGE));
        }
    };
    let dot = |a: &[V3], b: &[V3]| a.iter().zip(b).map(|(u, v)| geom::dot(*u, *v)).sum::<f64>();

    let mut x = vec![[0.0; 3]; vertices];
    let mut r = vec![[0.0; 3]; vertices];
    apply_t(&rows.iter().map(|r| r.residual).collect::<Vec<_>>(), &mut r);
    let mut p = r.clone();
    let mut ap = vec![[0.0; 3]; vertices];
    let mut rr = dot(&r, &r);
    let tolerance = rr * 1e-12;
    for _ in 0..CG_ITERATIONS {
        if rr <= tolerance || rr == 0.0 {
            break;
        }
        normal_op(&p, &mut ap);
        let alpha = rr / dot(&p, &ap);
        for ((xi, ri), (pi, api)) in x.iter_mut().zip(r.iter_mut()).zip(p.iter().zip(&ap)) {
            *xi = geom::add(*xi, geom::scale(*pi, alpha));
            *ri = geom::sub(*ri, geom::scale(*api, alpha));
        }
        let rr_new = dot(&r, &r);
        let beta = rr_new / rr;
        for (pi, ri) in p.iter_mut().zip(&r) {
            *pi = geom::add(*ri, geom::scale(*pi, beta));
        }
        rr = rr_new;
    }
    x
}

/// Step 3: put back (to `start`) the vertices of every face that flipped or collapsed against its
/// decoded cross product, until none does; returns how many vertex moves were put back.
fn keep_faces_valid(pos: &mut [V3], start: &[V3], faces: &[[u32; 3]], decoded_cross: &[V3]) -> usize {
    let mut reverted = 0;
    loop {
        let mut changed = false;
        for (f, d) in faces.iter().zip(decoded_cross) {
            let d2 = geom::dot(*d, *d);
            if d2 == 0.0 || geom::dot(cross(pos, f), *d) > MIN_AREA_SHARE * d2 {
                continue; // no plane to keep, or still facing the decoded way with area left
            }
            for &v in f {
                let v = v as usize;
                if pos[v] != start[v] {
                    pos[v] = start[v];
                    reverted += 1;
                    changed = true;
                }
            }
        }
        if !changed {
            // Every face that fails now has all its corners at `start`, where it passed.
            return reverted;
        }
    }
}

fn cross(pos: &[V3], f: &[u32; 3]) -> V3 {
    geom::triangle_cross(pos[f[0] as usize], pos[f[1] as usize], pos[f[2] as usize])
}

/// Barycentric weights of `q` (a point of the triangle's plane) in triangle (a, b, c)
/// (Ericson, Real-Time Collision Detection, §3.4).
fn barycentric(q: V3, a: V3, b: V3, c: V3) -> [f64; 3] {
    let (v0, v1, v2) = (geom::sub(b, a), geom::sub(c, a), geom::sub(q, a));
    let (d00, d01, d11) = (geom::dot(v0, v0), geom::dot(v0, v1), geom::dot(v1, v1));
    let (d20, d21) = (geom::dot(v2, v0), geom::dot(v2, v1));
    let denom = d00 * d11 - d01 * d01;
    if denom <= 0.0 {
        return [1.0 / 3.0; 3];
    }
    let v = (d11 * d20 - d01 * d21) / denom;
    let w = (d00 * d21 - d01 * d20) / denom;
    [1.0 - v - w, v, w]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::Bvh;
    use crate::pointcloud::sample_points;
    use crate::shapes;
    use crate::tokenizer::Vocab;

    /// Mean distance from `cloud`'s points to `mesh`.
    fn mean_distance(mesh: &Mesh, cloud: &PointCloud) -> f64 {
        let bvh = Bvh::new(mesh);
        let d: f64 = cloud.points().iter().map(|&p| bvh.closest(geom::to64(p)).unwrap().distance).sum();
        d / cloud.len() as f64
    }

    /// A procedural shape in the unit frame, each vertex snapped to the grid and then moved by up to
    /// one bin per axis (as a decoder's one-bin token errors would): the jittered mesh and the
    /// surface it should fit.
    fn jittered(seed: u64, bins: u32) -> (Mesh, Mesh) {
        let shape = shapes::procedural(seed, &Default::default()).mesh;
        let frame = crate::tokenizer::Frame::fit(&shape, crate::tokenizer::UpAxis::Z).unwrap();
        let truth = frame.mesh_to_unit(&shape).unwrap();
        let vocab = Vocab::new(bins).unwrap();
        let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let mut next = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 33) % 3) as i64 - 1
        };
        let moved = truth.vertices().iter().map(|v| {
            v.map(|c| {
                let q = (vocab.quantize(f64::from(c)) as i64 + next()).clamp(0, i64::from(bins) - 1);
                vocab.dequantize(q as u32) as f32
            })
        });
        (Mesh::new(moved.collect(), truth.faces().to_vec()).unwrap(), truth)
    }

    #[test]
    fn fitting_brings_one_bin_errors_back_to_the_surface_within_the_box() {
        let bins = 64;
        let opts = FitOptions::for_bins(bins, 1.5);
        for seed in 0..6 {
            let (mesh, truth) = jittered(seed, bins);
            let cloud = sample_points(&truth, 4096, seed).unwrap();
            let (fitted, report) = fit_vertices(&mesh, &cloud, &opts);
            assert_eq!(fitted.faces(), mesh.faces(), "the faces are kept");
            for (a, b) in fitted.vertices().iter().zip(mesh.vertices()) {
                for k in 0..3 {
                    assert!((a[k] - b[k]).abs() as f64 <= opts.max_shift + 1e-6, "{a:?} from {b:?}");
                }
            }
            let probe = sample_points(&truth, 4096, seed + 100).unwrap();
            let (before, after) = (mean_distance(&mesh, &probe), mean_distance(&fitted, &probe));
            assert!(after < 0.3 * before, "seed {seed}: mean distance {before:.4} → {after:.4}");
            assert!(report.points_matched > 0 && report.vertices_moved > 0, "{report:?}");
        }
    }

    #[test]
    fn vertices_stay_inside_the_bounds() {
        // A square on the cube's floor with its points a bin below it: the fit may not follow them
        // out of the cube.
        let bin = 1.0 / 64.0;
        let floor = Mesh::new(
            vec![[-0.25, -0.25, -0.5], [0.25, -0.25, -0.5], [0.25, 0.25, -0.5], [-0.25, 0.25, -0.5]],
            vec![[0, 1, 2], [0, 2, 3]],
        )
        .unwrap();
        let below = floor.map_vertices(|[x, y, z]| [x, y, z - bin as f32]).unwrap();
        let cloud = sample_points(&below, 1000, 4).unwrap();
        let (fitted, _) = fit_vertices(&floor, &cloud, &FitOptions::for_bins(64, 2.0));
        assert!(fitted.vertices().iter().all(|v| v[2] >= -0.5), "{:?}", fitted.vertices());
        let free = FitOptions { bounds: None, ..FitOptions::for_bins(64, 2.0) };
        let (followed, _) = fit_vertices(&floor, &cloud, &free);
        assert!(followed.vertices().iter().all(|v| v[2] < -0.5 - 0.5 * bin as f32), "{:?}", followed.vertices());
    }

    #[test]
    fn no_face_flips_or_collapses() {
        let bins = 64;
        let opts = FitOptions { max_shift: 4.0 / f64::from(bins), ..FitOptions::for_bins(bins, 1.5) };
        for seed in 0..8 {
            let (mesh, truth) = jittered(seed, bins);
            let cloud = sample_points(&truth, 2048, seed).unwrap();
            let (fitted, _) = fit_vertices(&mesh, &cloud, &opts);
            for f in 0..mesh.num_faces() {
                let before = geom::triangle_cross(mesh.triangle(f)[0], mesh.triangle(f)[1], mesh.triangle(f)[2]);
                let t = fitted.triangle(f);
                let after = geom::triangle_cross(t[0], t[1], t[2]);
                let d2 = geom::dot(before, before);
                if d2 > 0.0 {
                    assert!(geom::dot(after, before) > MIN_AREA_SHARE * d2 * 0.999, "seed {seed} face {f}");
                }
            }
        }
    }

    #[test]
    fn a_mesh_already_on_its_points_and_vertices_without_points_stay() {
        // A unit square (two faces) sampled exactly: nothing to fix.
        let square = Mesh::new(
            vec![[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.5, 0.5, 0.0], [0.0, 0.5, 0.0]],
            vec![[0, 1, 2], [0, 2, 3]],
        )
        .unwrap();
        let cloud = sample_points(&square, 500, 1).unwrap();
        let (fitted, report) = fit_vertices(&square, &cloud, &FitOptions::for_bins(64, 1.5));
        for (a, b) in fitted.vertices().iter().zip(square.vertices()) {
            assert!((0..3).all(|k| (a[k] - b[k]).abs() < 1e-6), "{a:?} vs {b:?}");
        }
        assert_eq!(report.points_matched, 500);
        // Points far away (beyond the radius) move nothing.
        let far = PointCloud::new(vec![[0.0, 0.0, 0.3]; 10], None).unwrap();
        let (same, report) = fit_vertices(&square, &far, &FitOptions::for_bins(64, 1.5));
        assert_eq!(same, square);
        assert_eq!((report.points_matched, report.vertices_moved), (0, 0));
        // Empty inputs are no-ops.
        assert_eq!(fit_vertices(&Mesh::empty(), &cloud, &FitOptions::for_bins(64, 1.5)).0, Mesh::empty());
        assert_eq!(fit_vertices(&square, &PointCloud::default(), &FitOptions::for_bins(64, 1.5)).0, square);
    }

    #[test]
    fn fixed_vertices_stay_bit_for_bit() {
        let (mesh, truth) = jittered(3, 64);
        let cloud = sample_points(&truth, 2048, 3).unwrap();
        let fixed = mesh.num_vertices() / 2;
        let (fitted, report) = fit_vertices_after(&mesh, &cloud, fixed, &FitOptions::for_bins(64, 1.5));
        assert_eq!(fitted.vertices()[..fixed], mesh.vertices()[..fixed]);
        assert!(report.vertices_moved > 0 && report.vertices_moved <= mesh.num_vertices() - fixed, "{report:?}");
    }

    #[test]
    fn a_lifted_vertex_comes_back_to_the_plane() {
        // The square with one corner lifted by a bin: the fit brings it down (points on z = 0).
        let bin = 1.0 / 64.0;
        let truth = Mesh::new(
            vec![[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.5, 0.5, 0.0], [0.0, 0.5, 0.0]],
            vec![[0, 1, 2], [0, 2, 3]],
        )
        .unwrap();
        let (mut v, f) = truth.clone().into_parts();
        v[1][2] = bin as f32;
        let lifted = Mesh::new(v, f).unwrap();
        let cloud = sample_points(&truth, 1000, 2).unwrap();
        let (fitted, report) = fit_vertices(&lifted, &cloud, &FitOptions::for_bins(64, 1.5));
        assert!(fitted.vertices()[1][2].abs() < 0.1 * bin as f32, "{:?} ({report:?})", fitted.vertices()[1]);
    }
}

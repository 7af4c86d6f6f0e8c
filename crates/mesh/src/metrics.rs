//! Surface metrics (method.md §6): one protocol, used by the CLI, the evaluator and the benchmarks.
//!
//! Both meshes are moved into the frame where the GT's bounding box is centred at 0 with longest side 2.
//! `n` area-uniform samples are drawn on each surface; distances go to the other *surface* (exact
//! closest points through a [`Bvh`]), so identical meshes score exactly HD = CD = 0, NC = F1 = 1.
//! [`chamfer_to_points`] measures a surface against a point cloud (an input rather than a GT).

use rayon::prelude::*;

use crate::bvh::Bvh;
use crate::error::{MeshError, Result};
use crate::geom::{self, V3};
use crate::mesh::Mesh;
use crate::pointcloud::{rng, PointCloud, SurfaceSampler};
use crate::tokenizer::Normalization;

/// Settings of the metric protocol.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MetricOptions {
    /// Samples per surface (default 10,000).
    pub points: usize,
    /// F1 threshold τ in the [−1, 1] frame (default 0.02).
    pub tau: f64,
    /// Seed of the surface sampling.
    pub seed: u64,
}

impl Default for MetricOptions {
    fn default() -> Self {
        MetricOptions { points: 10_000, tau: 0.02, seed: 0 }
    }
}

/// HD, CD-L1, CD-L2 (×10³), NC and F1@τ of a prediction against a ground truth.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Metrics {
    /// Hausdorff distance: the larger directed maximum, in the [−1, 1] frame.
    pub hd: f64,
    /// Chamfer L1: the sum of the two directed mean distances.
    pub cd_l1: f64,
    /// Chamfer L2: the sum of the two directed mean squared distances, ×10³.
    pub cd_l2: f64,
    /// Normal consistency: the mean |n · n_closest| of both directions, in [0, 1].
    pub nc: f64,
    /// F1 at τ of precision (prediction samples within τ of the GT) and recall (the reverse).
    pub f1: f64,
    /// Facing: NC with the sign kept, the mean n · n_closest of both directions, in [−1, 1]: a face
    /// that shows the GT's back side counts against (1: every sample faces the GT's way). Metrics
    /// stored before it existed read as 0.
    #[serde(default)]
    pub facing: f64,
}

/// One direction: from samples of `from` to the surface of `to`.
struct Directed {
    dist: Vec<f64>,
    /// n_p · n_closest per sample.
    normal_agreement: Vec<f64>,
}

fn directed(samples: &[(V3, usize)], from: &Mesh, to: &Mesh, bvh: &Bvh) -> Directed {
    let (dist, normal_agreement) = samples
        .par_iter()
        .map(|&(p, f)| {
            let c = bvh.closest(p).expect("the target mesh is not empty");
            (c.distance, geom::dot(from.face_normal(f), to.face_normal(c.face)))
        })
        .unzip();
    Directed { dist, normal_agreement }
}

/// Compute the metrics of `pred` against `gt`. Errors when either surface has nothing to sample.
pub fn compute(pred: &Mesh, gt: &Mesh, opts: &MetricOptions) -> Result<Metrics> {
    // The frame: GT bounding-box centre → 0, longest side → 2.
    let norm = Normalization::of_box(&gt.bbox())?;
    let to_frame = |v: [f32; 3]| geom::to32(geom::scale(norm.apply(geom::to64(v)), 2.0));
    let pred = pred.map_vertices(to_frame)?;
    let gt = gt.map_vertices(to_frame)?;

    let sp = SurfaceSampler::new(&pred)?.sample(opts.points, &mut rng(opts.seed, 10));
    let sg = SurfaceSampler::new(&gt)?.sample(opts.points, &mut rng(opts.seed, 11));
    let (bvh_pred, bvh_gt) = rayon::join(|| Bvh::new(&pred), || Bvh::new(&gt));
    let (pg, gp) = rayon::join(|| directed(&sp, &pred, &gt, &bvh_gt), || directed(&sg, &gt, &pred, &bvh_pred));
    Ok(from_distances(&pg, &gp, opts.tau))
}

/// How far the surface of `mesh` is from the points of `cloud` (same frame, no normalisation): the
/// Chamfer-L1 of the protocol above with the points standing for the other surface. The mean
/// distance from each point to the surface (exact closest points through a [`Bvh`]) plus the mean
/// distance from `samples` area-uniform samples of the surface (drawn from `seed`) to their
/// nearest point. Errors when the mesh has no area or the cloud is empty.
///
/// Used to choose among sampled candidates the one that fits its input best (tssr-model's
/// `SamplerOptions::candidates`): it needs only the input, never a ground truth.
pub fn chamfer_to_points(mesh: &Mesh, cloud: &PointCloud, samples: usize, seed: u64) -> Result<f64> {
    if cloud.is_empty() {
        return Err(MeshError::Empty);
    }
    let surface = SurfaceSampler::new(mesh)?.sample(samples.max(1), &mut rng(seed, 12));
    let bvh = Bvh::new(mesh);
    let points: Vec<V3> = cloud.points().iter().map(|&p| geom::to64(p)).collect();
    let to_surface = points.par_iter().map(|&p| bvh.closest(p).expect("the mesh is not empty").distance).sum::<f64>();
    // Brute force: a few thousand points each way, microseconds per sample against the sampler's
    // seconds per candidate.
    let to_points = surface
        .par_iter()
        .map(|&(s, _)| {
            points
                .iter()
                .map(|&p| {
                    let d = geom::sub(s, p);
                    geom::dot(d, d)
                })
                .fold(f64::INFINITY, f64::min)
                .sqrt()
        })
        .sum::<f64>();
    Ok(to_surface / points.len() as f64 + to_points / surface.len() as f64)
}

fn from_distances(pg: &Directed, gp: &Directed, tau: f64) -> Metrics {
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let mean_abs = |v: &[f64]| v.iter().map(|d| d.abs()).sum::<f64>() / v.len().max(1) as f64;
    let mean_sq = |v: &[f64]| v.iter().map(|d| d * d).sum::<f64>() / v.len().max(1) as f64;
    let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    let share_within = |v: &[f64]| v.iter().filter(|&&d| d < tau).count() as f64 / v.len().max(1) as f64;
    let (p, r) = (share_within(&pg.dist), share_within(&gp.dist));
    Metrics {
        hd: max(&pg.dist).max(max(&gp.dist)),
        cd_l1: mean(&pg.dist) + mean(&gp.dist),
        cd_l2: (mean_sq(&pg.dist) + mean_sq(&gp.dist)) * 1e3,
        nc: 0.5 * (mean_abs(&pg.normal_agreement) + mean_abs(&gp.normal_agreement)),
        f1: if p + r > 0.0 { 2.0 * p * r / (p + r) } else { 0.0 },
        facing: 0.5 * (mean(&pg.normal_agreement) + mean(&gp.normal_agreement)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An axis-aligned box mesh from `lo` to `hi`, outward-facing.
    fn cuboid(lo: [f32; 3], hi: [f32; 3]) -> Mesh {
        let v = |i: usize| {
            [
                if i & 1 == 0 { lo[0] } else { hi[0] },
                if i & 2 == 0 { lo[1] } else { hi[1] },
                if i & 4 == 0 { lo[2] } else { hi[2] },
            ]
        };
        let verts = (0..8).map(v).collect();
        let quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
        let faces = quads.iter().flat_map(|q: &[u32; 4]| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect();
        Mesh::new(verts, faces).unwrap()
    }

    #[test]
    fn identical_meshes_are_exact() {
        let m = cuboid([0.; 3], [1., 2., 3.]);
        let r = compute(&m, &m, &MetricOptions::default()).unwrap();
        assert!(r.hd < 1e-9 && r.cd_l1 < 1e-9 && r.cd_l2 < 1e-12, "{r:?}");
        assert!((r.nc - 1.0).abs() < 1e-12 && r.f1 == 1.0, "{r:?}");
        assert!((r.facing - 1.0).abs() < 1e-12, "{r:?}");
    }

    #[test]
    fn facing_sees_the_winding_that_nc_ignores() {
        let m = cuboid([0.; 3], [1., 2., 3.]);
        let inside_out = compute(&m.flipped(), &m, &MetricOptions::default()).unwrap();
        assert!((inside_out.nc - 1.0).abs() < 1e-12 && inside_out.f1 == 1.0, "{inside_out:?}");
        assert!((inside_out.facing + 1.0).abs() < 1e-12, "{inside_out:?}");
        // Two of the twelve faces turned: about their share of the area faces the wrong way.
        let (v, mut f) = m.clone().into_parts();
        let share = (m.face_area(0) + m.face_area(1)) / m.total_area();
        f[0] = [f[0][0], f[0][2], f[0][1]];
        f[1] = [f[1][0], f[1][2], f[1][1]];
        let r =
            compute(&Mesh::new(v, f).unwrap(), &m, &MetricOptions { points: 40_000, ..Default::default() }).unwrap();
        assert!((r.facing - (1.0 - 2.0 * share)).abs() < 0.02, "{r:?} share {share}");
    }

    #[test]
    fn known_translation() {
        // Two unit squares (in the [-1, 1] frame of the GT: side 2), 0.1 apart along their normal.
        let sq = |z: f32| {
            Mesh::new(vec![[0., 0., z], [1., 0., z], [1., 1., z], [0., 1., z]], vec![[0, 1, 2], [0, 2, 3]]).unwrap()
        };
        let (gt, pred) = (sq(0.0), sq(0.05)); // 0.05 in GT units = 0.1 in the metric frame
        let r = compute(&pred, &gt, &MetricOptions { tau: 0.02, ..Default::default() }).unwrap();
        assert!((r.hd - 0.1).abs() < 1e-6, "{r:?}");
        assert!((r.cd_l1 - 0.2).abs() < 1e-6, "{r:?}");
        assert!((r.cd_l2 - 2.0 * 0.01 * 1e3).abs() < 1e-3, "{r:?}");
        assert!((r.nc - 1.0).abs() < 1e-12);
        assert_eq!(r.f1, 0.0);
        let r = compute(&pred, &gt, &MetricOptions { tau: 0.11, ..Default::default() }).unwrap();
        assert_eq!(r.f1, 1.0);
    }

    #[test]
    fn swap_changes_only_sampling() {
        // Same bounding box, different surfaces: a box and the box with a bevelled corner missing.
        let a = cuboid([0.; 3], [1., 1., 1.]);
        let mut b = cuboid([0.; 3], [1., 1., 1.]);
        b.append(&cuboid([0.2, 0.2, 0.2], [0.6, 0.6, 0.6]));
        let o = MetricOptions { points: 20_000, ..Default::default() };
        let ab = compute(&a, &b, &o).unwrap();
        let ba = compute(&b, &a, &o).unwrap();
        assert!((ab.cd_l1 - ba.cd_l1).abs() < 0.02 * ab.cd_l1.max(1e-3), "{ab:?} {ba:?}");
        assert!((ab.f1 - ba.f1).abs() < 0.02 && (ab.nc - ba.nc).abs() < 0.02);
        assert!((ab.hd - ba.hd).abs() < 0.05);
    }

    #[test]
    fn perpendicular_normals_score_zero_nc() {
        let gt = Mesh::new(vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.]], vec![[0, 1, 2]]).unwrap();
        let pred = Mesh::new(vec![[0., 0., 0.], [1., 0., 0.], [0., 0., 1.]], vec![[0, 1, 2]]).unwrap();
        assert!(compute(&pred, &gt, &MetricOptions::default()).unwrap().nc < 1e-9);
    }

    #[test]
    fn empty_prediction_is_an_error() {
        let gt = cuboid([0.; 3], [1.; 3]);
        assert!(compute(&Mesh::empty(), &gt, &MetricOptions::default()).is_err());
    }

    #[test]
    fn chamfer_to_points_is_zero_on_the_surface_and_the_offset_off_it() {
        let m = cuboid([0.; 3], [1.; 3]);
        let on = crate::pointcloud::sample_points(&m, 3000, 1).unwrap();
        let d = chamfer_to_points(&m, &on, 3000, 2).unwrap();
        // Only the nearest-point direction is above 0: samples fall between the cloud's points.
        assert!(d > 0.0 && d < 0.03, "{d}");
        let lifted = PointCloud::new(on.points().iter().map(|p| [p[0], p[1], p[2] + 0.25]).collect(), None).unwrap();
        let off = chamfer_to_points(&m, &lifted, 3000, 2).unwrap();
        assert!(off > d + 0.1, "{off} vs {d}");
        // A closer candidate scores lower: the ranking the candidates rely on.
        let half = cuboid([0.; 3], [1., 1., 0.5]);
        assert!(chamfer_to_points(&half, &on, 3000, 2).unwrap() > d);
        assert!(chamfer_to_points(&Mesh::empty(), &on, 10, 0).is_err());
        assert!(chamfer_to_points(&m, &PointCloud::default(), 10, 0).is_err());
    }
}

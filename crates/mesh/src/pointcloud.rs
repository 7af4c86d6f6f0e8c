//! Point clouds: area-uniform surface samples with face normals, farthest-point down-sampling.

use crate::error::{MeshError, Result};

/// Points with one unit normal each (zero where unknown).
///
/// Invariant: `points.len() == normals.len()`, every value finite.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointCloud {
    points: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
}

impl PointCloud {
    /// Build a point cloud; `normals` may be `None` (stored as zeros).
    pub fn new(points: Vec<[f32; 3]>, normals: Option<Vec<[f32; 3]>>) -> Result<PointCloud> {
        let normals = normals.unwrap_or_else(|| vec![[0.0; 3]; points.len()]);
        if normals.len() != points.len() {
            return Err(MeshError::Invalid(format!("{} points but {} normals", points.len(), normals.len())));
        }
        for (index, v) in points.iter().chain(normals.iter()).enumerate() {
            if !v.iter().all(|c| c.is_finite()) {
                return Err(MeshError::NonFinite { index: index % points.len().max(1), value: *v });
            }
        }
        Ok(PointCloud { points, normals })
    }
    /// The positions.
    pub fn points(&self) -> &[[f32; 3]] {
        &self.points
    }
    /// The normals, one per point (zero where unknown).
    pub fn normals(&self) -> &[[f32; 3]] {
        &self.normals
    }
    /// The number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }
    /// Whether there are no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
    /// True when at least one normal is non-zero.
    pub fn has_normals(&self) -> bool {
        self.normals.iter().any(|n| n.iter().any(|&c| c != 0.0))
    }
}

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::geom::{self, V3};
use crate::mesh::Mesh;

/// A seeded random generator on stream `stream` of `seed` (portable and reproducible).
pub(crate) fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// Area-uniform sampling of a mesh surface.
pub(crate) struct SurfaceSampler<'a> {
    mesh: &'a Mesh,
    /// Cumulative face areas.
    cdf: Vec<f64>,
}

impl<'a> SurfaceSampler<'a> {
    /// Errors when the mesh has no area to sample.
    pub(crate) fn new(mesh: &'a Mesh) -> Result<SurfaceSampler<'a>> {
        if mesh.is_empty() {
            return Err(MeshError::Empty);
        }
        let mut acc = 0.0;
        let cdf: Vec<f64> = (0..mesh.num_faces())
            .map(|f| {
                acc += mesh.face_area(f);
                acc
            })
            .collect();
        if acc.is_nan() || acc <= 0.0 {
            return Err(MeshError::ZeroArea);
        }
        Ok(SurfaceSampler { mesh, cdf })
    }

    /// `n` points, each with the face it lies on.
    pub(crate) fn sample(&self, n: usize, rng: &mut ChaCha8Rng) -> Vec<(V3, usize)> {
        let total = *self.cdf.last().expect("non-empty");
        (0..n)
            .map(|_| {
                let u = rng.random::<f64>() * total;
                let f = self.cdf.partition_point(|&c| c <= u).min(self.cdf.len() - 1);
                // Uniform in the triangle: (1 − √r1, √r1(1 − r2), √r1·r2).
                let (r1, r2): (f64, f64) = (rng.random(), rng.random());
                let s = r1.sqrt();
                let [a, b, c] = self.mesh.triangle(f);
                let p = geom::add(
                    geom::add(geom::scale(a, 1.0 - s), geom::scale(b, s * (1.0 - r2))),
                    geom::scale(c, s * r2),
                );
                (p, f)
            })
            .collect()
    }
}

/// `n` points drawn uniformly by area on the surface of `mesh`, each with its face normal.
pub fn sample_points(mesh: &Mesh, n: usize, seed: u64) -> Result<PointCloud> {
    let sampler = SurfaceSampler::new(mesh)?;
    let samples = sampler.sample(n, &mut rng(seed, 0));
    let points = samples.iter().map(|(p, _)| geom::to32(*p)).collect();
    let normals = samples.iter().map(|&(_, f)| geom::to32(mesh.face_normal(f))).collect();
    PointCloud::new(points, Some(normals))
}

/// Farthest-point down-sampling to `k` points, starting from a seeded random point.
pub fn farthest_point_sample(cloud: &PointCloud, k: usize, seed: u64) -> PointCloud {
    use rayon::prelude::*;
    let n = cloud.len();
    if k >= n {
        return cloud.clone();
    }
    let pts: Vec<V3> = cloud.points.iter().map(|&p| geom::to64(p)).collect();
    let mut chosen = Vec::with_capacity(k);
    let mut dist = vec![f64::INFINITY; n];
    let mut current = if k == 0 { return PointCloud::default() } else { rng(seed, 1).random_range(0..n) };
    for _ in 0..k {
        chosen.push(current);
        let c = pts[current];
        // Update nearest-chosen distances and find the farthest point, in parallel for big clouds.
        let update = |(i, d): (usize, &mut f64)| {
            let e = geom::sub(pts[i], c);
            *d = d.min(geom::dot(e, e));
            (*d, i)
        };
        let best = if n >= 1 << 14 {
            dist.par_iter_mut().enumerate().map(update).reduce(|| (-1.0, 0), far)
        } else {
            dist.iter_mut().enumerate().map(update).fold((-1.0, 0), far)
        };
        current = best.1;
    }
    PointCloud {
        points: chosen.iter().map(|&i| cloud.points[i]).collect(),
        normals: chosen.iter().map(|&i| cloud.normals[i]).collect(),
    }
}

/// The farther of two (distance, index) pairs; ties go to the smaller index (deterministic).
fn far(a: (f64, usize), b: (f64, usize)) -> (f64, usize) {
    if b.0 > a.0 || (b.0 == a.0 && b.1 < a.1) {
        b
    } else {
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_squares() -> Mesh {
        // Square A of area 1 at z = 0 and square B of area 4 at z = 1.
        Mesh::new(
            vec![
                [0., 0., 0.],
                [1., 0., 0.],
                [1., 1., 0.],
                [0., 1., 0.],
                [0., 0., 1.],
                [2., 0., 1.],
                [2., 2., 1.],
                [0., 2., 1.],
            ],
            vec![[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]],
        )
        .unwrap()
    }

    #[test]
    fn sampling_is_area_uniform_seeded_and_on_surface() {
        let m = two_squares();
        let pc = sample_points(&m, 20_000, 3).unwrap();
        let on_b = pc.points().iter().filter(|p| p[2] == 1.0).count() as f64 / pc.len() as f64;
        assert!((on_b - 0.8).abs() < 0.02, "share on the big square {on_b}");
        assert!(pc.points().iter().all(|p| p[2] == 0.0 || p[2] == 1.0));
        assert!(pc.normals().iter().all(|n| *n == [0., 0., 1.]));
        assert_eq!(pc, sample_points(&m, 20_000, 3).unwrap());
        assert_ne!(pc, sample_points(&m, 20_000, 4).unwrap());
    }

    #[test]
    fn sampling_errors() {
        assert!(matches!(sample_points(&Mesh::empty(), 10, 0), Err(MeshError::Empty)));
        let flat = Mesh::new(vec![[0.; 3], [1., 0., 0.], [2., 0., 0.]], vec![[0, 1, 2]]).unwrap();
        assert!(matches!(sample_points(&flat, 10, 0), Err(MeshError::ZeroArea)));
    }

    #[test]
    fn fps_spreads_points() {
        let m = two_squares();
        let pc = sample_points(&m, 5000, 1).unwrap();
        let sub = farthest_point_sample(&pc, 64, 0);
        assert_eq!(sub.len(), 64);
        // The minimum pairwise distance of FPS points beats that of the first 64 random samples.
        let min_gap = |p: &[[f32; 3]]| {
            let mut g = f64::INFINITY;
            for i in 0..p.len() {
                for j in 0..i {
                    g = g.min(geom::norm(geom::sub(geom::to64(p[i]), geom::to64(p[j]))));
                }
            }
            g
        };
        assert!(min_gap(sub.points()) > 3.0 * min_gap(&pc.points()[..64]));
        assert_eq!(farthest_point_sample(&pc, 10_000, 0).len(), 5000);
        assert_eq!(sub, farthest_point_sample(&pc, 64, 0));
    }
}

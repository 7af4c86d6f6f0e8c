//! Augmentation of a z-up training mesh: a turn about the up axis and a per-axis scale.

use std::f64::consts::TAU;

use rand::Rng;
use serde::{Deserialize, Serialize};
use tssr_mesh::shapes::Yaw;
use tssr_mesh::Mesh;

use crate::error::Result;

/// What [`augment`] may do.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Augmentation {
    /// Turn about z: none, a multiple of 90° (exact; artists model axis-aligned), or any angle.
    pub yaw: Yaw,
    /// Each axis is scaled by a factor drawn uniformly from `[1 − j, 1 + j]`.
    pub scale_jitter: f64,
}

impl Default for Augmentation {
    fn default() -> Self {
        Augmentation { yaw: Yaw::Quarter, scale_jitter: 0.05 }
    }
}

/// `mesh` (z up) turned about z and scaled per axis, with draws from `rng`.
pub fn augment(mesh: &Mesh, aug: &Augmentation, rng: &mut impl Rng) -> Result<Mesh> {
    let quarter: u8 = rng.random_range(0..4);
    let angle: f64 = rng.random_range(0.0..TAU);
    let j = aug.scale_jitter.clamp(0.0, 0.5);
    let scale: [f64; 3] = std::array::from_fn(|_| if j > 0.0 { rng.random_range(1.0 - j..=1.0 + j) } else { 1.0 });
    let (c, s) = (angle.cos(), angle.sin());
    Ok(mesh.map_vertices(|[x, y, z]| {
        let (x, y, z) = (x as f64, y as f64, z as f64);
        let (x, y) = match aug.yaw {
            Yaw::None => (x, y),
            // Exact: a quarter turn only swaps and negates coordinates.
            Yaw::Quarter => match quarter {
                0 => (x, y),
                1 => (-y, x),
                2 => (-x, -y),
                _ => (y, -x),
            },
            Yaw::Free => (c * x - s * y, s * x + c * y),
        };
        [(x * scale[0]) as f32, (y * scale[1]) as f32, (z * scale[2]) as f32]
    })?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn unit_box() -> Mesh {
        tssr_mesh::shapes::procedural(3, &tssr_mesh::shapes::ShapeOptions { yaw: Yaw::None, ..Default::default() }).mesh
    }

    #[test]
    fn quarter_turns_keep_the_axis_aligned_box_and_scale_stays_in_range() {
        let m = unit_box();
        let b0 = m.bbox();
        let ext0 = [b0.max[0] - b0.min[0], b0.max[1] - b0.min[1], b0.max[2] - b0.min[2]];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for _ in 0..20 {
            let a = augment(&m, &Augmentation { yaw: Yaw::Quarter, scale_jitter: 0.05 }, &mut rng).unwrap();
            assert_eq!(a.num_faces(), m.num_faces());
            let b = a.bbox();
            let ext = [b.max[0] - b.min[0], b.max[1] - b.min[1], b.max[2] - b.min[2]];
            // z is only scaled; x and y extents are the originals (maybe swapped) times a factor in range.
            assert!((ext[2] / ext0[2] - 1.0).abs() <= 0.0501, "{ext:?} {ext0:?}");
            let xy = [ext[0] / ext0[0], ext[1] / ext0[1]];
            let swapped = [ext[0] / ext0[1], ext[1] / ext0[0]];
            let in_range = |r: [f64; 2]| r.iter().all(|f| (f - 1.0).abs() <= 0.0501);
            assert!(in_range(xy) || in_range(swapped), "{ext:?} {ext0:?}");
        }
        let same = augment(&m, &Augmentation { yaw: Yaw::None, scale_jitter: 0.0 }, &mut rng).unwrap();
        assert_eq!(same, m);
    }
}

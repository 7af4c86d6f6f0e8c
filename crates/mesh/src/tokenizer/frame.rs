//! The coordinate frame of the tokenizer (method.md §1.1–1.2): up axis and normalisation.
//!
//! Internally z is up. A y-up input is rotated by (x, y, z) → (x, −z, y); outputs are rotated back.
//! Normalisation moves the bounding-box centre to 0 and scales the longest side to 1, so every
//! coordinate lies in [−0.5, 0.5]. A [`Frame`] keeps both, so outputs can be mapped back to the input.

use crate::error::{MeshError, Result};
use crate::geom::{self, Aabb, V3};
use crate::mesh::Mesh;
use crate::pointcloud::PointCloud;

/// Which input axis points up.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    /// y up (OBJ, glTF and most tools): the default.
    #[default]
    Y,
    /// z up (the internal frame; Blender, CAD).
    Z,
}

impl UpAxis {
    /// Input frame → internal z-up frame.
    #[inline]
    pub fn to_internal(self, [x, y, z]: V3) -> V3 {
        match self {
            UpAxis::Y => [x, -z, y],
            UpAxis::Z => [x, y, z],
        }
    }
    /// [`UpAxis::to_internal`] computed as the released code does (official-format.md §5 step 1,
    /// `y_up_coord_to_z_up`): a product with the rotation matrix, so each output is Σⱼ Mᵢⱼ·vⱼ over
    /// all three inputs. The values are the same; only the sign of a zero can differ (−z of z = +0 is
    /// +0 here unless x and y are both negative).
    #[inline]
    pub fn to_internal_matmul(self, v: V3) -> V3 {
        let m: [[f64; 3]; 3] = match self {
            UpAxis::Y => [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],
            UpAxis::Z => [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        };
        // With one non-zero coefficient per row the sum is exact in any order.
        m.map(|r| r[0] * v[0] + r[1] * v[1] + r[2] * v[2])
    }
    /// Internal z-up frame → input frame.
    #[inline]
    pub fn from_internal(self, [x, y, z]: V3) -> V3 {
        match self {
            UpAxis::Y => [x, z, -y],
            UpAxis::Z => [x, y, z],
        }
    }
    /// [`UpAxis::to_internal`] of an f32 point or normal.
    #[inline]
    pub fn to_internal_f32(self, v: [f32; 3]) -> [f32; 3] {
        geom::to32(self.to_internal(geom::to64(v)))
    }
    /// The mesh in the internal z-up frame (vertices rotated, nothing else changed).
    pub fn mesh_to_internal(self, mesh: &Mesh) -> Result<Mesh> {
        mesh.map_vertices(|v| self.to_internal_f32(v))
    }
    /// The point cloud in the internal z-up frame (points and normals rotated).
    pub fn cloud_to_internal(self, cloud: &PointCloud) -> Result<PointCloud> {
        let rot = |v: &[f32; 3]| self.to_internal_f32(*v);
        PointCloud::new(cloud.points().iter().map(rot).collect(), Some(cloud.normals().iter().map(rot).collect()))
    }
}

impl std::str::FromStr for UpAxis {
    type Err = MeshError;
    fn from_str(s: &str) -> Result<UpAxis> {
        match s.to_ascii_lowercase().as_str() {
            "y" => Ok(UpAxis::Y),
            "z" => Ok(UpAxis::Z),
            _ => Err(MeshError::Invalid(format!("up axis must be y or z, got {s:?}"))),
        }
    }
}

/// v ↦ (v − center) / scale.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Normalization {
    /// The point that maps to 0.
    pub center: V3,
    /// The length that maps to 1.
    pub scale: f64,
}

impl Normalization {
    /// The normalisation of a bounding box: centre to 0, longest side to 1.
    pub fn of_box(b: &Aabb) -> Result<Normalization> {
        let scale = b.longest_side();
        if b.is_empty() || !scale.is_finite() || scale <= 0.0 {
            return Err(MeshError::ZeroArea);
        }
        Ok(Normalization { center: b.center(), scale })
    }
    /// v ↦ (v − center) / scale.
    #[inline]
    pub fn apply(&self, v: V3) -> V3 {
        geom::scale(geom::sub(v, self.center), 1.0 / self.scale)
    }
    /// v ↦ (v − center) / scale · 2, into [−1, 1]: the released `normalize_mesh(scale_range=(-1, 1))`
    /// (official-format.md §5 step 2), in its float order (a division, not a multiplication by
    /// 1/scale, so it can differ from [`Normalization::apply`]·2 in the last bit).
    #[inline]
    pub fn apply_signed(&self, v: V3) -> V3 {
        let mut out = [0.0; 3];
        for ((o, x), c) in out.iter_mut().zip(v).zip(self.center) {
            *o = (x - c) / self.scale * 2.0;
        }
        out
    }
    /// v ↦ v · scale + center, the inverse of [`Normalization::apply`].
    #[inline]
    pub fn invert(&self, v: V3) -> V3 {
        geom::add(geom::scale(v, self.scale), self.center)
    }
}

/// Input frame ↔ the tokenizer's unit frame (z up, [−0.5, 0.5]³).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Frame {
    /// Which input axis points up.
    pub up: UpAxis,
    /// `None`: the input is already in the unit frame (`--no-normalize`).
    pub normalization: Option<Normalization>,
}

impl Frame {
    /// The frame that normalises `mesh` (read with up axis `up`).
    pub fn fit(mesh: &Mesh, up: UpAxis) -> Result<Frame> {
        let b = Aabb::from_points(
            mesh.faces().iter().flatten().map(|&i| up.to_internal(geom::to64(mesh.vertices()[i as usize]))),
        );
        Ok(Frame { up, normalization: Some(Normalization::of_box(&b)?) })
    }
    /// The frame of the same bounding box for points (e.g. a point-cloud input).
    pub fn fit_points(points: &[[f32; 3]], up: UpAxis) -> Result<Frame> {
        let b = Aabb::from_points(points.iter().map(|&p| up.to_internal(geom::to64(p))));
        Ok(Frame { up, normalization: Some(Normalization::of_box(&b)?) })
    }
    /// A frame that only changes the up axis.
    pub fn unnormalized(up: UpAxis) -> Frame {
        Frame { up, normalization: None }
    }
    /// Input → unit frame.
    #[inline]
    pub fn to_unit(&self, v: V3) -> V3 {
        let v = self.up.to_internal(v);
        match &self.normalization {
            Some(n) => n.apply(v),
            None => v,
        }
    }
    /// Unit frame → input.
    #[inline]
    pub fn from_unit(&self, v: V3) -> V3 {
        let v = match &self.normalization {
            Some(n) => n.invert(v),
            None => v,
        };
        self.up.from_internal(v)
    }
    /// Map a mesh in the unit frame back to the input frame.
    pub fn mesh_from_unit(&self, mesh: &Mesh) -> Result<Mesh> {
        mesh.map_vertices(|v| geom::to32(self.from_unit(geom::to64(v))))
    }
    /// Map a mesh to the unit frame.
    pub fn mesh_to_unit(&self, mesh: &Mesh) -> Result<Mesh> {
        mesh.map_vertices(|v| geom::to32(self.to_unit(geom::to64(v))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn up_axis_round_trip_and_direction() {
        let v = [1.0, 2.0, 3.0];
        for up in [UpAxis::Y, UpAxis::Z] {
            assert_eq!(up.from_internal(up.to_internal(v)), v);
        }
        // y-up "up" becomes internal +z.
        assert_eq!(UpAxis::Y.to_internal([0.0, 1.0, 0.0]), [0.0, -0.0, 1.0]);
    }

    #[test]
    fn fit_maps_to_unit_box() {
        let m = Mesh::new(vec![[10., 20., 30.], [14., 20., 30.], [10., 22., 31.]], vec![[0, 1, 2]]).unwrap();
        let f = Frame::fit(&m, UpAxis::Z).unwrap();
        let u = f.mesh_to_unit(&m).unwrap();
        let b = u.bbox();
        assert_eq!(b.min[0], -0.5);
        assert_eq!(b.max[0], 0.5);
        assert!((b.max[1] - 0.25).abs() < 1e-6);
        let back = f.mesh_from_unit(&u).unwrap();
        for (a, b) in back.vertices().iter().zip(m.vertices()) {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() < 1e-4);
            }
        }
    }

    #[test]
    fn degenerate_box_is_an_error() {
        let m = Mesh::new(vec![[1.; 3]; 3], vec![[0, 1, 2]]).unwrap();
        assert!(matches!(Frame::fit(&m, UpAxis::Y), Err(MeshError::ZeroArea)));
    }
}

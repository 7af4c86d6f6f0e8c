//! The triangle mesh type every other module works on.

use crate::error::{MeshError, Result};
use crate::geom::{self, Aabb, V3};

/// A triangle mesh.
///
/// Invariant (checked by [`Mesh::new`]): every coordinate is finite and every face index is in range.
/// A `Mesh` may still be empty or degenerate; [`Mesh::validate`] checks that it is usable as input.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    vertices: Vec<[f32; 3]>,
    faces: Vec<[u32; 3]>,
}

impl Mesh {
    /// Build a mesh, checking that coordinates are finite and indices in range.
    pub fn new(vertices: Vec<[f32; 3]>, faces: Vec<[u32; 3]>) -> Result<Mesh> {
        if let Some((index, v)) = vertices.iter().enumerate().find(|(_, v)| !v.iter().all(|c| c.is_finite())) {
            return Err(MeshError::NonFinite { index, value: *v });
        }
        let n = vertices.len();
        for (fi, f) in faces.iter().enumerate() {
            if let Some(&i) = f.iter().find(|&&i| i as usize >= n) {
                return Err(MeshError::IndexOutOfRange { face: fi, index: i as u64, vertices: n });
            }
        }
        Ok(Mesh { vertices, faces })
    }

    /// The empty mesh.
    pub fn empty() -> Mesh {
        Mesh::default()
    }

    /// The vertex positions.
    pub fn vertices(&self) -> &[[f32; 3]] {
        &self.vertices
    }
    /// The triangles, as vertex indices.
    pub fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }
    /// The vertices and faces, consuming the mesh.
    pub fn into_parts(self) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        (self.vertices, self.faces)
    }
    /// The number of faces.
    pub fn num_faces(&self) -> usize {
        self.faces.len()
    }
    /// The number of vertices.
    pub fn num_vertices(&self) -> usize {
        self.vertices.len()
    }
    /// Whether the mesh has no faces.
    pub fn is_empty(&self) -> bool {
        self.faces.is_empty()
    }

    /// Corner positions of face `f` in f64.
    #[inline]
    pub fn triangle(&self, f: usize) -> [V3; 3] {
        let [a, b, c] = self.faces[f];
        [
            geom::to64(self.vertices[a as usize]),
            geom::to64(self.vertices[b as usize]),
            geom::to64(self.vertices[c as usize]),
        ]
    }

    /// Area of face `f`.
    pub fn face_area(&self, f: usize) -> f64 {
        let [a, b, c] = self.triangle(f);
        geom::triangle_area(a, b, c)
    }

    /// Unit normal of face `f` (zero for a degenerate face).
    pub fn face_normal(&self, f: usize) -> V3 {
        let [a, b, c] = self.triangle(f);
        geom::normalize(geom::triangle_cross(a, b, c))
    }

    /// Sum of the face areas.
    pub fn total_area(&self) -> f64 {
        (0..self.faces.len()).map(|f| self.face_area(f)).sum()
    }

    /// Bounding box of the vertices that faces use (unreferenced vertices do not count).
    pub fn bbox(&self) -> Aabb {
        if self.faces.is_empty() {
            return Aabb::from_points(self.vertices.iter().map(|&v| geom::to64(v)));
        }
        Aabb::from_points(self.faces.iter().flatten().map(|&i| geom::to64(self.vertices[i as usize])))
    }

    /// Check that the mesh is usable as an input: not empty, some area, at most `max_faces` faces.
    pub fn validate(&self, max_faces: Option<usize>) -> Result<()> {
        if self.faces.is_empty() {
            return Err(MeshError::Empty);
        }
        if let Some(max) = max_faces {
            if self.faces.len() > max {
                return Err(MeshError::TooManyFaces { faces: self.faces.len(), max });
            }
        }
        if self.total_area() <= 0.0 {
            return Err(MeshError::ZeroArea);
        }
        Ok(())
    }

    /// Apply `f` to every vertex. Errors if `f` produces a non-finite coordinate.
    pub fn map_vertices(&self, f: impl Fn([f32; 3]) -> [f32; 3]) -> Result<Mesh> {
        Mesh::new(self.vertices.iter().map(|&v| f(v)).collect(), self.faces.clone())
    }

    /// Reverse the orientation of every face.
    pub fn flipped(&self) -> Mesh {
        Mesh { vertices: self.vertices.clone(), faces: self.faces.iter().map(|&[a, b, c]| [a, c, b]).collect() }
    }

    /// Append another mesh (as separate parts; no vertices are shared).
    pub fn append(&mut self, other: &Mesh) {
        let off = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.faces.extend(other.faces.iter().map(|f| [f[0] + off, f[1] + off, f[2] + off]));
    }

    /// Drop vertices no face uses, keeping the order of the others.
    pub fn without_unreferenced(&self) -> Mesh {
        let mut remap = vec![u32::MAX; self.vertices.len()];
        let mut vertices = Vec::new();
        let faces = self
            .faces
            .iter()
            .map(|f| {
                f.map(|i| {
                    let r = &mut remap[i as usize];
                    if *r == u32::MAX {
                        *r = vertices.len() as u32;
                        vertices.push(self.vertices[i as usize]);
                    }
                    *r
                })
            })
            .collect::<Vec<_>>();
        // Keep the original vertex order: re-sort the used vertices by their old index.
        let mut used: Vec<u32> = (0..self.vertices.len() as u32).filter(|&i| remap[i as usize] != u32::MAX).collect();
        used.sort_unstable();
        let mut order = vec![0u32; vertices.len()];
        for (new, &old) in used.iter().enumerate() {
            order[remap[old as usize] as usize] = new as u32;
        }
        let vertices = used.iter().map(|&old| self.vertices[old as usize]).collect();
        let faces = faces.into_iter().map(|f| f.map(|i| order[i as usize])).collect();
        Mesh { vertices, faces }
    }
}

/// A closed, outward-oriented tetrahedron (a test fixture).
#[cfg(test)]
pub(crate) fn tetrahedron() -> Mesh {
    Mesh::new(
        vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., 0., 1.]],
        vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]],
    )
    .unwrap()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> Mesh {
        Mesh::new(
            vec![[0., 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.], [9., 9., 9.]],
            vec![[0, 1, 2], [0, 2, 3]],
        )
        .unwrap()
    }

    #[test]
    fn new_rejects_bad_input() {
        assert!(matches!(Mesh::new(vec![[f32::NAN, 0., 0.]], vec![]), Err(MeshError::NonFinite { index: 0, .. })));
        assert!(matches!(
            Mesh::new(vec![[0.; 3]], vec![[0, 0, 1]]),
            Err(MeshError::IndexOutOfRange { face: 0, index: 1, vertices: 1 })
        ));
    }

    #[test]
    fn validate() {
        assert!(matches!(Mesh::empty().validate(None), Err(MeshError::Empty)));
        let flat = Mesh::new(vec![[0.; 3], [1., 0., 0.], [2., 0., 0.]], vec![[0, 1, 2]]).unwrap();
        assert!(matches!(flat.validate(None), Err(MeshError::ZeroArea)));
        assert!(matches!(quad().validate(Some(1)), Err(MeshError::TooManyFaces { faces: 2, max: 1 })));
        quad().validate(Some(2)).unwrap();
    }

    #[test]
    fn area_bbox_normal() {
        let m = quad();
        assert!((m.total_area() - 1.0).abs() < 1e-12);
        assert_eq!(m.bbox().max, [1., 1., 0.]); // the unreferenced vertex does not count
        assert_eq!(m.face_normal(0), [0., 0., 1.]);
        assert_eq!(m.flipped().face_normal(0), [0., 0., -1.]);
    }

    #[test]
    fn unreferenced_are_dropped_in_order() {
        let m = Mesh::new(vec![[0.; 3], [5.; 3], [1., 0., 0.], [0., 1., 0.]], vec![[3, 2, 0]]).unwrap();
        let c = m.without_unreferenced();
        assert_eq!(c.vertices(), &[[0.; 3], [1., 0., 0.], [0., 1., 0.]]);
        assert_eq!(c.faces(), &[[2, 1, 0]]);
    }
}

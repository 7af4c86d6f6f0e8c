//! Which faces of a mesh an in-painting regenerates.

use tssr_mesh::geom::Aabb;
use tssr_mesh::Mesh;

use crate::error::{ModelError, Result};

/// The part of a mesh to regenerate, in the input file's own coordinates.
#[derive(Clone, Debug, PartialEq)]
pub enum Region {
    /// An axis-aligned box (bounds included): every face with a vertex inside it.
    Box(Aabb),
    /// These faces (indices into the input's faces; repeats count once).
    Faces(Vec<usize>),
}

impl Region {
    /// Per face of `mesh`: whether it is regenerated. Refused when an index is out of range, or when
    /// the region selects no face or every face (then there is nothing to keep: use generate).
    pub fn select(&self, mesh: &Mesh) -> Result<Vec<bool>> {
        let n = mesh.num_faces();
        let selected = match self {
            Region::Box(b) => {
                let inside = |v: [f32; 3]| (0..3).all(|a| (b.min[a]..=b.max[a]).contains(&(v[a] as f64)));
                mesh.faces().iter().map(|f| f.iter().any(|&i| inside(mesh.vertices()[i as usize]))).collect()
            }
            Region::Faces(list) => {
                let mut s = vec![false; n];
                for &f in list {
                    *s.get_mut(f).ok_or_else(|| {
                        ModelError::Input(format!("face index {f} is out of range: the mesh has {n} faces (0-based)"))
                    })? = true;
                }
                s
            }
        };
        let count = selected.iter().filter(|&&s| s).count();
        if count == 0 {
            return Err(ModelError::Input(format!("the region selects none of the mesh's {n} faces")));
        }
        if count == n {
            return Err(ModelError::Input(format!(
                "the region selects all {n} faces, so nothing is kept: regenerate the whole mesh with generate"
            )));
        }
        Ok(selected)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boxes_select_faces_with_a_vertex_inside_and_refuse_nothing_or_everything() {
        let m = Mesh::new(
            vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        )
        .unwrap();
        let corner = |v: [f32; 3]| Aabb { min: v.map(|c| c as f64 - 1e-3), max: v.map(|c| c as f64 + 1e-3) };
        let v0 = m.vertices()[0];
        let sel = Region::Box(corner(v0)).select(&m).unwrap();
        let expect: Vec<bool> = m.faces().iter().map(|f| f.contains(&0)).collect();
        assert_eq!(sel, expect);
        let far = Region::Box(corner([9.0, 9.0, 9.0])).select(&m).unwrap_err().to_string();
        assert!(far.contains("selects none of the mesh's 4 faces"), "{far}");
        let all = Region::Box(Aabb { min: [-9.0; 3], max: [9.0; 3] }).select(&m).unwrap_err().to_string();
        assert!(all.contains("all 4 faces"), "{all}");
        assert_eq!(Region::Faces(vec![2, 2]).select(&m).unwrap(), [false, false, true, false]);
        let e = Region::Faces(vec![1, 4]).select(&m).unwrap_err().to_string();
        assert!(e.contains("face index 4 is out of range: the mesh has 4 faces"), "{e}");
    }
}

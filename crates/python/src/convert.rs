//! numpy arrays ↔ the library's meshes and point clouds.
//!
//! The Python layer (`tssr/__init__.py`) has already checked shapes and dtypes and made the arrays
//! C-contiguous `float32` / `uint32`; here a wrong array is still an error, never a panic.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;
use tssr_mesh::{Mesh, PointCloud};

use crate::errors::{invalid, mesh_error};

/// Rows of an `(N, K)` array as `[T; K]`.
fn rows<T: numpy::Element + Copy, const K: usize>(a: &PyReadonlyArray2<'_, T>, what: &str) -> PyResult<Vec<[T; K]>> {
    let view = a.as_array();
    if view.ncols() != K {
        return Err(invalid(format!("{what} must have shape (N, {K}), got {:?}", view.shape())));
    }
    Ok(view.rows().into_iter().map(|r| std::array::from_fn(|k| r[k])).collect())
}

/// A mesh of `(V, 3)` vertices and `(F, 3)` faces (finite coordinates, indices in range).
pub fn mesh_from(vertices: &PyReadonlyArray2<'_, f32>, faces: &PyReadonlyArray2<'_, u32>) -> PyResult<Mesh> {
    Mesh::new(rows(vertices, "vertices")?, rows(faces, "faces")?).map_err(mesh_error)
}

/// A point cloud of `(P, 3)` points or `(P, 6)` points with normals.
pub fn points_from(points: &PyReadonlyArray2<'_, f32>) -> PyResult<PointCloud> {
    let view = points.as_array();
    let (p, n) = match view.ncols() {
        3 => (rows::<f32, 3>(points, "points")?, None),
        6 => {
            let all = rows::<f32, 6>(points, "points")?;
            let p = all.iter().map(|r| [r[0], r[1], r[2]]).collect();
            let n = all.iter().map(|r| [r[3], r[4], r[5]]).collect();
            (p, Some(n))
        }
        _ => {
            return Err(invalid(format!(
                "points must have shape (P, 6) (x y z nx ny nz) or (P, 3), got {:?}",
                view.shape()
            )))
        }
    };
    PointCloud::new(p, n).map_err(mesh_error)
}

/// `rows` of `K` values as a `(N, K)` numpy array (the vector moved, not copied).
pub fn array<'py, T: numpy::Element, const K: usize>(py: Python<'py>, rows: Vec<[T; K]>) -> Bound<'py, PyArray2<T>> {
    let n = rows.len();
    let flat: Vec<T> = rows.into_flattened();
    Array2::from_shape_vec((n, K), flat).expect("n rows of K values have shape (n, K)").into_pyarray(py)
}

/// A mesh as its `(vertices, faces)` arrays.
pub type MeshArrays<'py> = (Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<u32>>);

/// `mesh` as `(vertices (V, 3) float32, faces (F, 3) uint32)`.
pub fn mesh_arrays(py: Python<'_>, mesh: Mesh) -> MeshArrays<'_> {
    let (v, f) = mesh.into_parts();
    (array(py, v), array(py, f))
}

/// `cloud` as a `(P, 6)` float32 array: x y z nx ny nz.
pub fn points_array<'py>(py: Python<'py>, cloud: &PointCloud) -> Bound<'py, PyArray2<f32>> {
    let rows: Vec<[f32; 6]> =
        cloud.points().iter().zip(cloud.normals()).map(|(p, n)| [p[0], p[1], p[2], n[0], n[1], n[2]]).collect();
    array(py, rows)
}

//! numpy arrays ↔ the library's meshes and point clouds, and the model's inputs ([`Source`]).
//!
//! The Python layer (`tssr/__init__.py`) has already checked shapes and dtypes and made the arrays
//! C-contiguous `float32` / `uint32`; here a wrong array is still an error, never a panic.

use std::path::{Path, PathBuf};

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;
use tssr_mesh::io::{read_input, Input};
use tssr_mesh::{Mesh, PointCloud};

use crate::errors::{file_error, invalid, mesh_error};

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

/// A mesh file read and validated as the CLI validates its inputs: not empty, some area, at most
/// `max_faces` faces.
pub fn read_mesh(path: &Path, max_faces: usize) -> PyResult<Mesh> {
    let mesh = tssr_mesh::io::read_mesh(path).map_err(file_error)?;
    validate(mesh, Some(path), max_faces)
}

/// `mesh` if it is usable (not empty, some area, at most `max_faces` faces); the error names `path`.
fn validate(mesh: Mesh, path: Option<&Path>, max_faces: usize) -> PyResult<Mesh> {
    mesh.validate(Some(max_faces)).map_err(|e| match path {
        Some(p) => file_error(e.at(p)),
        None => mesh_error(e),
    })?;
    Ok(mesh)
}

/// A model input as the Python layer passes it: a path (a mesh or point-cloud file), a
/// `(vertices, faces)` pair, or a `(P, 6)` (or `(P, 3)`) points array.
#[derive(FromPyObject)]
pub enum SourceArg<'py> {
    /// A file.
    Path(PathBuf),
    /// `(vertices (V, 3) float32, faces (F, 3) uint32)`.
    Mesh(PyReadonlyArray2<'py, f32>, PyReadonlyArray2<'py, u32>),
    /// `(P, 6)` x y z nx ny nz, or `(P, 3)`.
    Points(PyReadonlyArray2<'py, f32>),
}

/// A model input with its arrays copied out (while the GIL is held); a path is read later, without it.
pub enum Source {
    /// A file, read by [`Source::input`] or [`Source::mesh`].
    Path(PathBuf),
    /// A mesh (not yet validated).
    Mesh(Mesh),
    /// A point cloud.
    Points(PointCloud),
}

impl Source {
    /// Copy the arrays of `arg` out (a bad array is an error here, before the model runs).
    pub fn new(arg: SourceArg<'_>) -> PyResult<Source> {
        Ok(match arg {
            SourceArg::Path(p) => Source::Path(p),
            SourceArg::Mesh(v, f) => Source::Mesh(mesh_from(&v, &f)?),
            SourceArg::Points(p) => Source::Points(points_from(&p)?),
        })
    }

    /// The file's name as messages show it (the CLI's), None for arrays.
    pub fn name(&self) -> Option<String> {
        match self {
            Source::Path(p) => Some(p.display().to_string()),
            Source::Mesh(_) | Source::Points(_) => None,
        }
    }

    /// The input (the CLI's `--input`): a file read as a mesh or a point cloud; a mesh validated
    /// with at most `max_faces` faces.
    pub fn input(self, max_faces: usize) -> PyResult<Input> {
        Ok(match self {
            Source::Path(p) => match read_input(&p).map_err(file_error)? {
                Input::Mesh(m) => Input::Mesh(validate(m, Some(&p), max_faces)?),
                points => points,
            },
            Source::Mesh(m) => Input::Mesh(validate(m, None, max_faces)?),
            Source::Points(c) => Input::Points(c),
        })
    }

    /// A mesh (the CLI's `tssr inpaint --input`, `--keep`): a file read as a mesh, validated with at
    /// most `max_faces` faces. A point cloud is an error.
    pub fn mesh(self, max_faces: usize) -> PyResult<Mesh> {
        match self {
            Source::Path(p) => read_mesh(&p, max_faces),
            Source::Mesh(m) => validate(m, None, max_faces),
            Source::Points(_) => Err(invalid("a mesh is needed here, not a point cloud")),
        }
    }
}

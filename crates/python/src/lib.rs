//! `tssr._tssr`: the native half of the Python package `tssr` (crates/python/python/tssr).
//!
//! The public API is the Python package's: it checks shapes and dtypes, accepts paths, arrays and
//! trimesh meshes, and wraps results in `tssr.Mesh`. This module is the thin layer beneath it, one
//! function per CLI command it mirrors, calling the library crates as the CLI does (the CLI's
//! messages, with parameter names for flags). No panic crosses into Python: each entry point runs
//! under [`errors::no_panic`], and the GIL is released while Rust computes.
#![warn(missing_docs)]

mod convert;
mod errors;
mod model;
mod sampler;

use std::path::PathBuf;

use numpy::{PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use tssr_mesh::io::write_mesh as write_mesh_file;
use tssr_mesh::metrics::{compute, MetricOptions};
use tssr_mesh::pointcloud::{farthest_point_sample, sample_points as sample_surface};
use tssr_mesh::shapes::{dataset_seed, try_procedural, write_dataset, Family, ShapeOptions, Yaw};
use tssr_mesh::tokenizer::{detokenize as decode, tokenize as encode, DecodeOptions, TokenizerOptions, Vocab};
use tssr_mesh::{Mesh, MeshError};

use convert::{array, mesh_arrays, mesh_from, points_array, MeshArrays};
use errors::{file_error, invalid, mesh_error, no_panic};

/// Read a mesh file (obj, ply, stl, off, gltf, glb), validated as the CLI validates its inputs:
/// not empty, some area, at most `max_faces` faces.
#[pyfunction]
#[pyo3(signature = (path, max_faces=model::DEFAULT_MAX_FACES))]
fn read_mesh(py: Python<'_>, path: PathBuf, max_faces: usize) -> PyResult<MeshArrays<'_>> {
    let mesh = no_panic("read_mesh", || py.detach(|| convert::read_mesh(&path, max_faces)))?;
    Ok(mesh_arrays(py, mesh))
}

/// Write a mesh (.obj, .ply or .glb, from the extension), atomically.
#[pyfunction]
fn write_mesh(
    py: Python<'_>,
    path: PathBuf,
    vertices: PyReadonlyArray2<'_, f32>,
    faces: PyReadonlyArray2<'_, u32>,
) -> PyResult<()> {
    let mesh = mesh_from(&vertices, &faces)?;
    no_panic("write_mesh", || py.detach(|| write_mesh_file(&path, &mesh).map_err(file_error)))
}

/// Mesh → tokens `(F', 9)` (the CLI's `tssr tokenize`).
#[pyfunction]
#[pyo3(signature = (vertices, faces, bins, up=String::from("y"), normalize=true))]
fn tokenize<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f32>,
    faces: PyReadonlyArray2<'py, u32>,
    bins: u32,
    up: String,
    normalize: bool,
) -> PyResult<Bound<'py, PyArray2<u32>>> {
    let vocab = Vocab::new(bins).map_err(mesh_error)?;
    let up = model::up_axis(&up)?;
    let mesh = mesh_from(&vertices, &faces)?;
    mesh.validate(None).map_err(mesh_error)?;
    let tokens = no_panic("tokenize", || {
        py.detach(|| {
            let t = encode(&mesh, &TokenizerOptions { vocab, up, normalize }).map_err(mesh_error)?;
            Ok(t.tokens.faces().copied().collect::<Vec<[u32; 9]>>())
        })
    })?;
    Ok(array(py, tokens))
}

/// Tokens (any length; a trailing partial face is refused) → mesh in the unit frame, z up (the CLI's
/// `tssr detokenize`).
#[pyfunction]
#[pyo3(signature = (tokens, bins, weld=0))]
fn detokenize<'py>(
    py: Python<'py>,
    tokens: PyReadonlyArray1<'py, u32>,
    bins: u32,
    weld: u32,
) -> PyResult<MeshArrays<'py>> {
    let vocab = Vocab::new(bins).map_err(mesh_error)?;
    let ids = tokens.as_array().to_vec();
    let seq = tssr_mesh::tokenizer::TokenSeq::new(ids).map_err(mesh_error)?;
    let mesh = no_panic("detokenize", || {
        Ok(py.detach(|| decode(seq.as_slice(), vocab, &DecodeOptions::welding(weld, false))))
    })?;
    Ok(mesh_arrays(py, mesh))
}

/// Area-uniform surface samples with face normals `(points, 6)`, or farthest-point samples of
/// `oversample` × as many (the CLI's `tssr sample`).
#[pyfunction]
#[pyo3(signature = (vertices, faces, points, seed=0, fps=false, oversample=4))]
fn sample_points<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f32>,
    faces: PyReadonlyArray2<'py, u32>,
    points: usize,
    seed: u64,
    fps: bool,
    oversample: usize,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    if points == 0 {
        return Err(invalid("points must be at least 1"));
    }
    if !(1..=64).contains(&oversample) {
        return Err(invalid(format!("oversample: {oversample} is not in 1..=64")));
    }
    let dense = points.checked_mul(oversample).ok_or_else(|| invalid(format!("points: {points} is too many")))?;
    let mesh = mesh_from(&vertices, &faces)?;
    mesh.validate(None).map_err(mesh_error)?;
    let cloud = no_panic("sample_points", || {
        py.detach(|| match fps {
            true => {
                let dense = sample_surface(&mesh, dense, seed).map_err(mesh_error)?;
                Ok(farthest_point_sample(&dense, points, seed))
            }
            false => sample_surface(&mesh, points, seed).map_err(mesh_error),
        })
    })?;
    Ok(points_array(py, &cloud))
}

/// HD, CD-L1, CD-L2 (×10³), NC and F1@tau of a prediction against a ground truth (the CLI's
/// `tssr metrics`).
#[pyfunction]
#[pyo3(signature = (pred_vertices, pred_faces, gt_vertices, gt_faces, points=10_000, tau=0.02, seed=0))]
#[allow(clippy::too_many_arguments)]
fn metrics<'py>(
    py: Python<'py>,
    pred_vertices: PyReadonlyArray2<'py, f32>,
    pred_faces: PyReadonlyArray2<'py, u32>,
    gt_vertices: PyReadonlyArray2<'py, f32>,
    gt_faces: PyReadonlyArray2<'py, u32>,
    points: usize,
    tau: f64,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    if points == 0 {
        return Err(invalid("points must be at least 1"));
    }
    if !(tau > 0.0 && tau.is_finite()) {
        return Err(invalid("tau must be a positive number"));
    }
    let pred = mesh_from(&pred_vertices, &pred_faces)?;
    let gt = mesh_from(&gt_vertices, &gt_faces)?;
    for (m, which) in [(&pred, "pred"), (&gt, "gt")] {
        m.validate(None).map_err(|e| invalid(format!("{which}: {e}")))?;
    }
    let m = no_panic("metrics", || {
        py.detach(|| {
            compute(&pred, &gt, &MetricOptions { points, tau, seed }).map_err(|e| invalid(format!("pred vs gt: {e}")))
        })
    })?;
    let d = PyDict::new(py);
    for (k, v) in
        [("hd", m.hd), ("cd_l1", m.cd_l1), ("cd_l2", m.cd_l2), ("nc", m.nc), ("f1", m.f1), ("facing", m.facing)]
    {
        d.set_item(k, v)?;
    }
    Ok(d)
}

/// Seeded procedural low-poly shapes: a list of `(vertices, faces, family, seed, params_json)`,
/// shape `i` from seed `dataset_seed(seed, i)` as `tssr shapes` draws them, y-up (`up_y`) or z-up;
/// with `out`, also written there exactly as `tssr shapes` writes them.
#[pyfunction]
#[pyo3(signature = (count, seed=0, families=Vec::new(), min_faces=12, max_faces=800, yaw=String::from("free"), up=String::from("y"), out=None))]
#[allow(clippy::too_many_arguments)]
fn shapes<'py>(
    py: Python<'py>,
    count: usize,
    seed: u64,
    families: Vec<String>,
    min_faces: usize,
    max_faces: usize,
    yaw: String,
    up: String,
    out: Option<PathBuf>,
) -> PyResult<Bound<'py, PyList>> {
    if min_faces > max_faces {
        return Err(invalid("min_faces must not exceed max_faces"));
    }
    let families = families.iter().map(|f| f.parse::<Family>()).collect::<Result<Vec<_>, _>>().map_err(mesh_error)?;
    let yaw: Yaw = yaw.parse().map_err(mesh_error)?;
    let up_y = model::up_axis(&up)? == tssr_mesh::tokenizer::UpAxis::Y;
    let opts = ShapeOptions { families, min_faces, max_faces, yaw };
    opts.validate().map_err(mesh_error)?;
    let made = no_panic("shapes", || {
        py.detach(|| {
            if let Some(dir) = &out {
                write_dataset(dir, count, seed, &opts, up_y).map_err(file_error)?;
            }
            (0..count)
                .map(|i| {
                    let s = dataset_seed(seed, i);
                    let shape = try_procedural(s, &opts).map_err(mesh_error)?;
                    // As the dataset's files: y-up is (x, y, z) → (x, z, −y), without −0.
                    let mesh = match up_y {
                        true => shape.mesh.map_vertices(|[x, y, z]| [x, z, -y + 0.0]).map_err(mesh_error)?,
                        false => shape.mesh,
                    };
                    Ok((mesh, shape.family.name(), s, shape.params.to_string()))
                })
                .collect::<PyResult<Vec<(Mesh, &'static str, u64, String)>>>()
        })
    })?;
    let list = PyList::empty(py);
    for (mesh, family, s, params) in made {
        let (v, f) = mesh_arrays(py, mesh);
        list.append((v, f, family, s, params))?;
    }
    Ok(list)
}

/// The shape families' names, in [`Family::ALL`] order.
#[pyfunction]
fn shape_families() -> Vec<&'static str> {
    Family::ALL.iter().map(|f| f.name()).collect()
}

/// Read a point cloud file (.ply without faces, .xyz, .txt) as `(P, 6)`: x y z nx ny nz (zero normals
/// where the file has none). A mesh file is an error.
#[pyfunction]
fn read_points<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let cloud = no_panic("read_points", || {
        py.detach(|| match tssr_mesh::io::read_input(&path).map_err(file_error)? {
            tssr_mesh::io::Input::Points(c) => Ok(c),
            tssr_mesh::io::Input::Mesh(_) => {
                Err(file_error(MeshError::Invalid("a mesh, not a point cloud (use read_mesh)".into()).at(&path)))
            }
        })
    })?;
    Ok(points_array(py, &cloud))
}

/// Set the precision of the network's matrix products for the whole process: `"f32"` (the default)
/// or `"bf16"` (bf16 operands, f32 sums; CPUs with AVX512-BF16), as the CLI's `--matmul`.
#[pyfunction]
fn set_matmul_precision(name: &str) -> PyResult<()> {
    let p: tssr_kernels::matmul::Precision = name.parse().map_err(errors::invalid)?;
    tssr_kernels::matmul::set_precision(p).map_err(|e| errors::DeviceError::new_err(e.to_string()))
}

/// The precision of the network's matrix products: `"f32"` or `"bf16"`.
#[pyfunction]
fn matmul_precision() -> String {
    tssr_kernels::matmul::precision().to_string()
}

/// A test hook: panics inside [`no_panic`], as a bug would, to show that Python gets a
/// `tssr.GenerationError` and not pyo3's `PanicException` (a `BaseException`).
#[pyfunction]
fn _panic_for_tests(message: String) -> PyResult<()> {
    no_panic("_panic_for_tests", || panic!("{message}"))
}

/// The native module.
#[pymodule]
fn _tssr(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("DEFAULT_MAX_FACES", model::DEFAULT_MAX_FACES)?;
    // The sampler's integer ranges, for the wrappers' checks (the CLI's bounds).
    m.add("MAX_STEPS", tssr_model::SamplerOptions::MAX_STEPS)?;
    m.add("MAX_WELD", tssr_model::SamplerOptions::MAX_WELD)?;
    m.add("MAX_CANDIDATES", tssr_model::SamplerOptions::MAX_CANDIDATES)?;
    m.add("BUILTIN_NAME", tssr_model::builtin::NAME)?;
    m.add_class::<model::Model>()?;
    m.add_class::<sampler::Options>()?;
    m.add_function(wrap_pyfunction!(model::load, m)?)?;
    m.add_function(wrap_pyfunction!(read_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(read_points, m)?)?;
    m.add_function(wrap_pyfunction!(write_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(tokenize, m)?)?;
    m.add_function(wrap_pyfunction!(detokenize, m)?)?;
    m.add_function(wrap_pyfunction!(sample_points, m)?)?;
    m.add_function(wrap_pyfunction!(metrics, m)?)?;
    m.add_function(wrap_pyfunction!(shapes, m)?)?;
    m.add_function(wrap_pyfunction!(shape_families, m)?)?;
    m.add_function(wrap_pyfunction!(set_matmul_precision, m)?)?;
    m.add_function(wrap_pyfunction!(matmul_precision, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_for_tests, m)?)?;
    Ok(())
}

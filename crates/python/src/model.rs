//! `tssr.load` and `Model.generate`, `Model.inpaint`, `Model.complete`: the CLI's `tssr generate`
//! (crates/cli/src/commands/generate.rs, `--keep` included) and `tssr inpaint`
//! (crates/cli/src/commands/inpaint.rs) as calls, with the same library calls in the same order, so
//! the same seed writes the same file. Each runs the model through [`sampler::run`] (the GIL
//! released, progress, Ctrl-C).

use std::path::PathBuf;

use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tssr_mesh::geom::Aabb;
use tssr_mesh::tokenizer::{FaceCount, TokenSeq, UpAxis};
use tssr_mesh::MeshError;
use tssr_model::{Condition, DeviceChoice, Edit, EditOptions, Region};

use crate::convert::{array, mesh_arrays, MeshArrays, Source, SourceArg};
use crate::errors::{invalid, model_error, os_error, CheckpointError, GenerationError};
use crate::sampler::{self, Options, Ran};

/// Refuse meshes with more faces than this (the CLI's default `--max-faces`).
pub const DEFAULT_MAX_FACES: usize = 2_000_000;

/// The up axis by name.
pub fn up_axis(up: &str) -> PyResult<UpAxis> {
    match up {
        "y" | "Y" => Ok(UpAxis::Y),
        "z" | "Z" => Ok(UpAxis::Z),
        _ => Err(invalid(format!("up must be \"y\" or \"z\", got {up:?}"))),
    }
}

/// A model loaded for inference.
#[pyclass(module = "tssr._tssr", frozen)]
pub struct Model {
    model: tssr_model::Model,
    name: String,
    device: String,
}

/// Load a checkpoint (a file, or the authors' released folder), or the built-in model when
/// `checkpoint` is None, on `device` (`auto`, `cpu`, `cuda`, `cuda:N`).
#[pyfunction]
#[pyo3(signature = (checkpoint=None, device=String::from("auto")))]
pub fn load(py: Python<'_>, checkpoint: Option<PathBuf>, device: String) -> PyResult<Model> {
    let choice: DeviceChoice =
        device.parse().map_err(|e: String| invalid(format!("device: {}", e.replace("unknown device", "unknown"))))?;
    crate::errors::no_panic("load", || {
        py.detach(|| {
            let opened = tssr_model::open_device(choice).map_err(|e| model_error(e, None))?;
            let (model, name) = match &checkpoint {
                None => (
                    tssr_model::Model::builtin(&opened.device).map_err(|e| model_error(e, None))?,
                    tssr_model::builtin::NAME.to_string(),
                ),
                Some(path) => {
                    let shown = path.display().to_string();
                    if !path.exists() {
                        // ENOENT (2 on every platform Python runs on), so `errno` is set as for a missing file.
                        let e = std::io::Error::from_raw_os_error(2);
                        return Err(os_error(format!("{shown}: no such checkpoint"), &e));
                    }
                    let model = tssr_model::Model::load(path, &opened.device).map_err(|e| {
                        let context = format!("cannot load the model from {shown}");
                        match is_io(&e) {
                            true => model_error(e, Some(&context)),
                            // Whatever is wrong inside the file is the checkpoint's fault.
                            false => CheckpointError::new_err(format!("{context}: {e}")),
                        }
                    })?;
                    (model, shown)
                }
            };
            Ok(Model { model, name, device: opened.description })
        })
    })
}

/// Whether a model error is a file that could not be read.
fn is_io(e: &tssr_model::ModelError) -> bool {
    use tssr_model::ModelError as E;
    matches!(
        e,
        E::Io { .. } | E::Mesh(MeshError::Io(_)) | E::File(tssr_mesh::FileError { error: MeshError::Io(_), .. })
    )
}

/// What a run produced: the mesh, its tokens (N, 9), and what else the Python layer's
/// `Mesh.metadata` shows.
type Generated<'py> = (MeshArrays<'py>, Bound<'py, numpy::PyArray2<u32>>, Bound<'py, PyDict>);

#[pymethods]
impl Model {
    /// What the model is: the checkpoint's path, or the built-in model's name.
    #[getter]
    fn name(&self) -> &str {
        &self.name
    }

    /// The device it runs on, and why.
    #[getter]
    fn device(&self) -> &str {
        &self.device
    }

    /// The most faces it generates.
    #[getter]
    fn max_faces(&self) -> usize {
        self.model.config().max_faces
    }

    /// The training step its checkpoint was saved at, when it says.
    #[getter]
    fn trained_steps(&self) -> Option<u64> {
        self.model.trained_steps()
    }

    /// The network's config as JSON (the checkpoint's).
    fn config_json(&self) -> PyResult<String> {
        serde_json::to_string(self.model.config()).map_err(|e| GenerationError::new_err(e.to_string()))
    }

    /// Generate `faces` faces for `source` (a path, `(vertices, faces)` or `(P, 6)` points with
    /// normals). Returns ((vertices, faces), tokens (N, 9), info).
    #[pyo3(signature = (source, faces, options, *, up=String::from("y"), max_input_faces=DEFAULT_MAX_FACES, progress=None))]
    #[allow(clippy::too_many_arguments)]
    fn generate<'py>(
        &self,
        py: Python<'py>,
        source: SourceArg<'py>,
        faces: usize,
        options: PyRef<'py, Options>,
        up: String,
        max_input_faces: usize,
        progress: Option<Py<PyAny>>,
    ) -> PyResult<Generated<'py>> {
        // As the CLI: everything that can be refused is checked before the model runs.
        let count = FaceCount::new(faces).map_err(|e| invalid(format!("faces: {e}")))?;
        let up = up_axis(&up)?;
        let opts = &options.0;
        self.model.check_faces(count).map_err(|e| model_error(e, Some("faces")))?;
        let source = Source::new(source)?;
        let ran = sampler::run(py, "generate", progress, self.model.step_reports(opts), |hook| {
            let name = source.name();
            let input = source.input(max_input_faces)?;
            let cond = Condition::for_model(&input, up, self.model.config(), opts.seed)
                .map_err(|e| model_error(e, name.as_deref()))?;
            self.model.generate(&cond, count, opts, hook).map_err(|e| model_error(e, None))
        })?;
        let generation = ran.value;
        if generation.mesh.is_empty() {
            return Err(GenerationError::new_err(format!(
                "all {} generated faces collapsed when decoded (welding {} bins); try weld=0 or more steps",
                count.get(),
                opts.weld
            )));
        }
        let info = PyDict::new(py);
        info.set_item("faces_asked", count.get())?;
        info.set_item("faces_generated", generation.tokens.num_faces())?;
        info.set_item("steps", ran.steps)?;
        info.set_item("non_manifold_dropped", generation.non_manifold_dropped)?;
        info.set_item("vertices_fitted", generation.fit.map(|f| f.vertices_moved))?;
        info.set_item("faces_turned", generation.orient.map(|o| o.faces_turned))?;
        set_choice(&info, generation.choice.as_ref())?;
        info.set_item("turn_degrees", generation.turn.to_degrees())?;
        info.set_item("seconds", ran.seconds)?;
        info.set_item("seed", opts.seed)?;
        Ok((mesh_arrays(py, generation.mesh), tokens_array(py, &generation.tokens), info))
    }

    /// In-paint (`tssr inpaint`): regenerate the faces of the mesh `source` (a path or
    /// `(vertices, faces)`) that `region` (min x, y, z, max x, y, z: faces with a vertex inside) or
    /// `faces` (face indices) selects as `new_faces` new ones, the others kept. Returns
    /// ((vertices, faces), tokens, info).
    #[pyo3(signature = (
        source, new_faces, options, *, region=None, faces=None, up=String::from("y"),
        max_input_faces=DEFAULT_MAX_FACES, progress=None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn inpaint<'py>(
        &self,
        py: Python<'py>,
        source: SourceArg<'py>,
        new_faces: usize,
        options: PyRef<'py, Options>,
        region: Option<Vec<f64>>,
        faces: Option<Vec<usize>>,
        up: String,
        max_input_faces: usize,
        progress: Option<Py<PyAny>>,
    ) -> PyResult<Generated<'py>> {
        let k = FaceCount::new(new_faces).map_err(|e| invalid(format!("new_faces: {e}")))?;
        let up = up_axis(&up)?;
        let opts = &options.0;
        let region = match (region, faces) {
            (Some(b), None) => Region::Box(region_box(&b)?),
            (None, Some(f)) => Region::Faces(f),
            _ => {
                return Err(PyTypeError::new_err(
                    "give one of region (a box: min x, y, z, max x, y, z) and faces (face indices)",
                ))
            }
        };
        let source = Source::new(source)?;
        let ran = sampler::run(py, "inpaint", progress, self.model.step_reports(opts), |hook| {
            let name = source.name();
            let mesh = source.mesh(max_input_faces)?;
            self.model
                .inpaint(&mesh, &region, k, &EditOptions { up, sampler: *opts, point_seed: opts.seed }, hook)
                .map_err(|e| model_error(e, name.as_deref()))
        })?;
        edit_result(py, ran, opts.seed)
    }

    /// Complete (`tssr generate --keep`): generate `faces` new faces that, with the mesh `keep` (a
    /// path or `(vertices, faces)`, kept face for face), fit `source` (a point cloud with normals, or
    /// a mesh standing for its surface). Returns ((vertices, faces), tokens, info).
    #[pyo3(signature = (source, keep, faces, options, *, up=String::from("y"), max_input_faces=DEFAULT_MAX_FACES, progress=None))]
    #[allow(clippy::too_many_arguments)]
    fn complete<'py>(
        &self,
        py: Python<'py>,
        source: SourceArg<'py>,
        keep: SourceArg<'py>,
        faces: usize,
        options: PyRef<'py, Options>,
        up: String,
        max_input_faces: usize,
        progress: Option<Py<PyAny>>,
    ) -> PyResult<Generated<'py>> {
        let count = FaceCount::new(faces).map_err(|e| invalid(format!("faces: {e}")))?;
        let up = up_axis(&up)?;
        let opts = &options.0;
        self.model.check_faces(count).map_err(|e| model_error(e, Some("faces")))?;
        let (source, keep) = (Source::new(source)?, Source::new(keep)?);
        let ran = sampler::run(py, "complete", progress, self.model.step_reports(opts), |hook| {
            // The CLI's `INPUT with KEEP: …`, of the files there are.
            let names: Vec<String> = [source.name(), keep.name()].into_iter().flatten().collect();
            let context = (!names.is_empty()).then(|| names.join(" with "));
            let input = source.input(max_input_faces)?;
            let kept = keep.mesh(max_input_faces)?;
            self.model
                .complete(&input, &kept, count, &EditOptions { up, sampler: *opts, point_seed: opts.seed }, hook)
                .map_err(|e| model_error(e, context.as_deref()))
        })?;
        edit_result(py, ran, opts.seed)
    }
}

/// `region` (min x, y, z, max x, y, z) as a box, each min at most its max: the CLI's `--region`
/// checks and messages.
fn region_box(v: &[f64]) -> PyResult<Aabb> {
    if !v.iter().all(|c| c.is_finite()) {
        return Err(invalid("region: expected six finite numbers MINX,MINY,MINZ,MAXX,MAXY,MAXZ"));
    }
    if v.len() != 6 {
        return Err(invalid(format!("region: expected six numbers MINX,MINY,MINZ,MAXX,MAXY,MAXZ, got {}", v.len())));
    }
    let (min, max) = ([v[0], v[1], v[2]], [v[3], v[4], v[5]]);
    if let Some(a) = (0..3).find(|&a| min[a] > max[a]) {
        return Err(invalid(format!(
            "region: the {} minimum {} is above its maximum {}",
            ["x", "y", "z"][a],
            min[a],
            max[a]
        )));
    }
    Ok(Aabb { min, max })
}

/// An edit's mesh, tokens (the result's tokenization) and info.
fn edit_result(py: Python<'_>, ran: Ran<Edit>, seed: u64) -> PyResult<Generated<'_>> {
    let edit = ran.value;
    let info = PyDict::new(py);
    info.set_item("kept_faces", edit.kept_faces)?;
    info.set_item("new_faces", edit.new_faces())?;
    info.set_item("new_asked", edit.new_asked)?;
    info.set_item("collapsed", edit.collapsed)?;
    info.set_item("non_manifold_dropped", edit.non_manifold_dropped)?;
    info.set_item("vertices_fitted", edit.fit.map(|f| f.vertices_moved))?;
    info.set_item("faces_turned", edit.orient.map(|o| o.faces_turned))?;
    set_choice(&info, edit.choice.as_ref())?;
    info.set_item("steps", ran.steps)?;
    info.set_item("seconds", ran.seconds)?;
    info.set_item("seed", seed)?;
    Ok((mesh_arrays(py, edit.mesh), tokens_array(py, &edit.tokens), info))
}

/// Tokens as an `(N, 9)` array.
fn tokens_array<'py>(py: Python<'py>, tokens: &TokenSeq) -> Bound<'py, numpy::PyArray2<u32>> {
    array(py, tokens.faces().copied().collect::<Vec<[u32; 9]>>())
}

/// `candidate` (the kept one, from 0) and `candidate_distances` (each one's Chamfer distance to the
/// input points, unit frame; inf for one that decoded to nothing): None without candidates.
fn set_choice(info: &Bound<'_, PyDict>, choice: Option<&tssr_model::Choice>) -> PyResult<()> {
    info.set_item("candidate", choice.map(|c| c.kept))?;
    info.set_item("candidate_distances", choice.map(|c| c.distances.clone()))
}

//! `tssr.load` and `Model.generate`: the CLI's `tssr generate` (crates/cli/src/commands/generate.rs)
//! as calls, with the same library calls in the same order, so the same seed writes the same file.
//!
//! The GIL is released while the model loads and runs. Between sampler steps the step hook takes it
//! back for a moment to run Python's signal handlers (Ctrl-C) and the `progress` callback; an
//! exception from either ends the run: the hook unwinds out of the sampler with
//! [`std::panic::resume_unwind`] (no panic message, nothing left behind: the sampler owns all it
//! allocated) and [`generate`] turns it back into the exception.

use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::time::Instant;

use numpy::PyReadonlyArray2;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tssr_mesh::io::{read_input, Input};
use tssr_mesh::tokenizer::{FaceCount, UpAxis};
use tssr_mesh::MeshError;
use tssr_model::{Condition, DeviceChoice, Method, SamplerOptions, StepReport};

use crate::convert::{array, mesh_arrays, mesh_from, points_from, MeshArrays};
use crate::errors::{file_error, invalid, model_error, os_error, panic_message, CheckpointError, GenerationError};

/// Refuse meshes with more faces than this (the CLI's default `--max-faces`).
pub const DEFAULT_MAX_FACES: usize = 2_000_000;

/// T of the released sampler when `steps` is not given (the CLI's, the release's).
const RELEASED_STEPS: usize = 200;

/// The most steps a run may take (the CLI's `--steps` range).
const MAX_STEPS: usize = 10_000;

/// The most welding distance in bins (the CLI's `--weld` range).
const MAX_WELD: u32 = 8;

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

/// Why a run ended early: an exception from the progress callback or a signal handler (Ctrl-C),
/// carried out of the sampler by unwinding.
struct Stop(PyErr);

/// What a run produced, besides the mesh.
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

    /// Generate `faces` faces for one input: `path` (a mesh or point-cloud file), or `vertices` with
    /// `faces_of` (a mesh), or `points` ((P, 6) with normals). Returns ((vertices, faces), tokens
    /// (N, 9), info). The sampler options are the CLI's flags; None is the CLI's default.
    #[pyo3(signature = (
        faces, *, path=None, vertices=None, faces_of=None, points=None, up=String::from("y"), steps=None, sigma=None,
        temperature=None, method=String::from("hybrid"), remask_invalid=None, face_grammar=None, early_stop=None, top_k=0,
        weld=None, manifold=None, seed=0, max_input_faces=DEFAULT_MAX_FACES, progress=None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn generate<'py>(
        &self,
        py: Python<'py>,
        faces: usize,
        path: Option<PathBuf>,
        vertices: Option<PyReadonlyArray2<'py, f32>>,
        faces_of: Option<PyReadonlyArray2<'py, u32>>,
        points: Option<PyReadonlyArray2<'py, f32>>,
        up: String,
        steps: Option<usize>,
        sigma: Option<f64>,
        temperature: Option<f64>,
        method: String,
        remask_invalid: Option<bool>,
        face_grammar: Option<bool>,
        early_stop: Option<bool>,
        top_k: usize,
        weld: Option<u32>,
        manifold: Option<bool>,
        seed: u64,
        max_input_faces: usize,
        progress: Option<Py<PyAny>>,
    ) -> PyResult<Generated<'py>> {
        // As the CLI: everything that can be refused is checked before the model runs.
        let count = FaceCount::new(faces).map_err(|e| invalid(format!("faces: {e}")))?;
        let up = up_axis(&up)?;
        let opts = options(
            steps,
            sigma,
            temperature,
            &method,
            remask_invalid,
            face_grammar,
            early_stop,
            top_k,
            weld,
            manifold,
            seed,
        )?;
        self.model.check_faces(count).map_err(|e| model_error(e, Some("faces")))?;
        // The arrays are copied out while the GIL is held; a path is read without it.
        let given = match (path, vertices, faces_of, points) {
            (Some(p), None, None, None) => Source::Path(p),
            (None, Some(v), Some(f), None) => Source::Input(Input::Mesh(mesh_from(&v, &f)?)),
            (None, None, None, Some(p)) => Source::Input(Input::Points(points_from(&p)?)),
            _ => return Err(invalid("give one input: path, vertices with faces_of, or points")),
        };
        py.check_signals()?;
        let total = self.model.network().step_reports(&opts);
        let start = Instant::now();
        let outcome = py.detach(|| {
            catch_unwind(AssertUnwindSafe(|| -> PyResult<_> {
                let (input, name) = match given {
                    Source::Path(p) => (read_input(&p).map_err(file_error)?, Some(p.display().to_string())),
                    Source::Input(i) => (i, None),
                };
                if let Input::Mesh(m) = &input {
                    m.validate(Some(max_input_faces)).map_err(|e| match &name {
                        Some(n) => file_error(e.at(n)),
                        None => crate::errors::mesh_error(e),
                    })?;
                }
                let cond = Condition::for_model(&input, up, self.model.config(), seed)
                    .map_err(|e| model_error(e, name.as_deref()))?;
                let mut ran = 0usize;
                let generation = self
                    .model
                    .generate(&cond, count, &opts, |r: &StepReport<'_>| {
                        ran += 1;
                        let step = r.step + 1;
                        let stop = Python::attach(|py| -> PyResult<()> {
                            py.check_signals()?;
                            if let Some(cb) = &progress {
                                cb.bind(py).call1((step, total))?;
                            }
                            Ok(())
                        });
                        if let Err(e) = stop {
                            resume_unwind(Box::new(Stop(e)));
                        }
                    })
                    .map_err(|e| model_error(e, None))?;
                Ok((generation, ran))
            }))
        });
        let (generation, ran) = match outcome {
            Ok(r) => r?,
            Err(payload) => match payload.downcast::<Stop>() {
                Ok(stop) => return Err(stop.0),
                Err(payload) => {
                    return Err(GenerationError::new_err(format!(
                        "internal error in generate (a bug in tssr, please report it): {}",
                        panic_message(payload.as_ref())
                    )))
                }
            },
        };
        let seconds = start.elapsed().as_secs_f64();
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
        info.set_item("steps", ran)?;
        info.set_item("non_manifold_dropped", generation.non_manifold_dropped)?;
        info.set_item("seconds", seconds)?;
        info.set_item("seed", seed)?;
        let tokens: Vec<[u32; 9]> = generation.tokens.faces().copied().collect();
        Ok((mesh_arrays(py, generation.mesh), array(py, tokens), info))
    }
}

/// Where an input comes from.
enum Source {
    Path(PathBuf),
    Input(Input),
}

/// The sampler options of the CLI's flags (crates/cli/src/args/sampler.rs), None for each default,
/// with the CLI's checks and messages (named as parameters, not flags).
#[allow(clippy::too_many_arguments)]
fn options(
    steps: Option<usize>,
    sigma: Option<f64>,
    temperature: Option<f64>,
    method: &str,
    remask_invalid: Option<bool>,
    face_grammar: Option<bool>,
    early_stop: Option<bool>,
    top_k: usize,
    weld: Option<u32>,
    manifold: Option<bool>,
    seed: u64,
) -> PyResult<SamplerOptions> {
    let d = SamplerOptions::default();
    let (method, default_steps) = match method.replace('_', "-").as_str() {
        "hybrid" => (Method::Hybrid, d.steps),
        "mask-only" => (Method::MaskOnly, d.steps),
        "released" => (Method::Released, RELEASED_STEPS),
        _ => return Err(invalid(format!("method must be \"hybrid\", \"mask-only\" or \"released\", got {method:?}"))),
    };
    let steps = steps.unwrap_or(default_steps);
    if !(1..=MAX_STEPS).contains(&steps) {
        return Err(invalid(format!("steps: {steps} is not in 1..={MAX_STEPS}")));
    }
    let sigma = sigma.unwrap_or(d.sigma);
    if !sigma.is_finite() {
        return Err(invalid(format!("sigma must be a finite number, got {sigma}")));
    }
    let temperature = temperature.unwrap_or(d.temperature);
    if !(temperature.is_finite() && temperature >= 0.0) {
        return Err(invalid(format!("temperature must be a finite number ≥ 0, got {temperature}")));
    }
    let weld = weld.unwrap_or(d.weld);
    if weld > MAX_WELD {
        return Err(invalid(format!("weld: {weld} is not in 0..={MAX_WELD}")));
    }
    Ok(SamplerOptions {
        method,
        steps,
        sigma,
        temperature,
        remask_invalid: remask_invalid.unwrap_or(d.remask_invalid),
        face_grammar: face_grammar.unwrap_or(d.face_grammar),
        // Not a parameter yet: the CLI's default (off; `--edge-rule` measured no gain).
        edge_rule: d.edge_rule,
        early_stop: early_stop.unwrap_or(d.early_stop),
        top_k,
        seed,
        weld,
        manifold: manifold.unwrap_or(d.manifold),
    })
}

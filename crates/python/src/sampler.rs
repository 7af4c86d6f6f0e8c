//! Running the sampler from Python: its options (the CLI's sampler flags, checked once for
//! `generate`, `inpaint` and `complete`), and [`run`], the one place that releases the GIL around a
//! sampler run, reports progress, and stops on Ctrl-C or an exception from the callback.
//!
//! The GIL is released while the model runs. Between sampler steps the step hook takes it back for a
//! moment to run Python's signal handlers (Ctrl-C) and the `progress` callback; an exception from
//! either ends the run: the hook unwinds out of the sampler with [`std::panic::resume_unwind`] (no
//! panic message, nothing left behind: the sampler owns all it allocated) and [`run`] turns it back
//! into the exception.

use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::time::Instant;

use pyo3::prelude::*;
use tssr_model::{Method, StepReport, Turn};

use crate::errors::{bug, invalid};

/// Sampler options: the CLI's sampler flags (crates/cli/src/args/sampler.rs) and `--seed`, None for
/// each default, with the CLI's checks and messages (named as parameters, not flags).
#[pyclass(module = "tssr._tssr", name = "SamplerOptions", frozen)]
pub struct Options(pub tssr_model::SamplerOptions);

#[pymethods]
impl Options {
    #[new]
    #[pyo3(signature = (
        *, steps=None, sigma=None, temperature=None, method=String::from("hybrid"), remask_invalid=None,
        face_grammar=None, early_stop=None, top_k=0, weld=None, manifold_weld=None, manifold=None, fit=None,
        orient=None, candidates=None, turn=None, seed=0
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        steps: Option<usize>,
        sigma: Option<f64>,
        temperature: Option<f64>,
        method: String,
        remask_invalid: Option<bool>,
        face_grammar: Option<bool>,
        early_stop: Option<bool>,
        top_k: usize,
        weld: Option<u32>,
        manifold_weld: Option<bool>,
        manifold: Option<bool>,
        fit: Option<f64>,
        orient: Option<bool>,
        candidates: Option<usize>,
        turn: Option<String>,
        seed: u64,
    ) -> PyResult<Self> {
        let method = method.parse::<Method>().map_err(|e| invalid(e.to_string()))?;
        let turn = turn.as_deref().map(str::parse::<Turn>).transpose().map_err(|e| invalid(e.to_string()))?;
        // The tuned defaults; the release's for the released sampler (the CLI's).
        let d = tssr_model::SamplerOptions::for_method(method);
        let opts = tssr_model::SamplerOptions {
            method,
            steps: steps.unwrap_or(d.steps),
            sigma: sigma.unwrap_or(d.sigma),
            temperature: temperature.unwrap_or(d.temperature),
            remask_invalid: remask_invalid.unwrap_or(d.remask_invalid),
            face_grammar: face_grammar.unwrap_or(d.face_grammar),
            // Not a parameter yet: the CLI's default (on since the last-step commit; weights/README.md).
            edge_rule: d.edge_rule,
            early_stop: early_stop.unwrap_or(d.early_stop),
            top_k,
            seed,
            weld: weld.unwrap_or(d.weld),
            manifold_weld: manifold_weld.unwrap_or(d.manifold_weld),
            manifold: manifold.unwrap_or(d.manifold),
            fit: fit.unwrap_or(d.fit),
            orient: orient.unwrap_or(d.orient),
            candidates: candidates.unwrap_or(d.candidates),
            turn: turn.unwrap_or(d.turn),
        };
        // The CLI's ranges and messages, named as parameters.
        opts.check().map_err(|e| invalid(e.to_string()))?;
        Ok(Options(opts))
    }
}

/// What [`run`] gives back besides its work's result.
pub struct Ran<T> {
    /// The work's result.
    pub value: T,
    /// Step reports the sampler made (steps run; fewer than T when it stopped early).
    pub steps: usize,
    /// Wall time of the work, reading the input included.
    pub seconds: f64,
}

/// Why a run ended early: an exception from the progress callback or a signal handler (Ctrl-C),
/// carried out of the sampler by unwinding.
struct Stop(PyErr);

/// The step hook [`run`] hands its work: pass it to the sampler as its `on_step`.
pub type Hook<'a> = &'a mut dyn FnMut(&StepReport<'_>);

/// Run `work` (named `what` in the message of a bug) with the GIL released, handing it the step hook
/// that calls `progress(step, total)` (step from 1) after each sampler step and runs Python's signal
/// handlers. An exception from either stops the sampler and is what this returns; a panic is a
/// `tssr.GenerationError` ("internal error …").
pub fn run<T: Send>(
    py: Python<'_>,
    what: &str,
    progress: Option<Py<PyAny>>,
    total: usize,
    work: impl FnOnce(Hook<'_>) -> PyResult<T> + Send,
) -> PyResult<Ran<T>> {
    py.check_signals()?;
    let start = Instant::now();
    let mut steps = 0usize;
    let outcome = py.detach(|| {
        catch_unwind(AssertUnwindSafe(|| {
            work(&mut |r: &StepReport<'_>| {
                steps += 1;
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
        }))
    });
    let value = match outcome {
        Ok(r) => r?,
        Err(payload) => match payload.downcast::<Stop>() {
            Ok(stop) => return Err(stop.0),
            Err(payload) => return Err(bug(what, payload.as_ref())),
        },
    };
    Ok(Ran { value, steps, seconds: start.elapsed().as_secs_f64() })
}

//! The TSSR model (method.md): the networks (the TSSR hourglass denoiser and the autoregressive
//! baseline), their training, inference and evaluation, on candle with fused CPU kernels.
//!
//! The root re-exports what a program that trains, runs or evaluates a model needs:
//! - configs and checkpoints: [`Config`], [`describe_checkpoint`], [`export_weights`],
//!   [`parameter_counts`];
//! - inference: [`Model`] (load, [`Model::generate`]) on a [`Condition`] (an input mesh or point cloud
//!   in the model's frame) → [`Generation`], with [`SamplerOptions`];
//! - editing: [`Model::inpaint`] a [`Region`] of a mesh, [`Model::complete`] a partial mesh → [`Edit`];
//! - training: [`Trainer`] with [`TrainSettings`] (data: [`data`]), writing a [`RunDir`];
//! - evaluation: [`evaluate`] a [`Case`] → [`Outcome`], [`summarize`] the [`Row`]s;
//! - where it runs: [`DeviceChoice`], [`open_device`].
//!
//! The layers beneath are documented modules for benchmarks and research code: [`nn`] (shared
//! layers), [`tssr`] (the denoiser, its losses, training step and sampler), [`ar`] (the baseline),
//! [`train`] (optimiser, batch, run directory), and [`kernels`] (the fused CPU kernels).
#![warn(missing_docs)]

pub mod ar;
mod arch;
pub mod builtin;
mod candidates;
mod checkpoint;
mod config;
pub mod data;
mod device;
mod edit;
mod error;
mod eval;
mod infer;
pub mod nn;
pub mod official;
mod params;
#[cfg(test)]
mod test_util;
pub mod train;
pub mod tssr;

pub use arch::{matched_config, Network};
pub use candidates::{candidate_seed, Choice};
pub use checkpoint::{
    average_weights, describe as describe_checkpoint, export_weights, AveragedFrom, CheckpointInfo, AVERAGED_FROM_KEY,
    OPTIMIZER_PREFIX,
};
pub use config::{Arch, Config, ContextKind, RopeDispatch, RopeKind, RopeSemantics, Windows, Wiring};
pub use device::{open as open_device, DeviceChoice, Opened};
pub use edit::{evaluate_edit, Edit, EditOptions, EditOutcome, EditRow, EditTask, Region};
pub use error::{ModelError, Result};
pub use eval::{
    ceiling, evaluate, folder_cases, procedural_cases, summarize, trained_distribution, Case, EvalOptions,
    FaceStrategy, GridOffsets, HeldOut, Outcome, Row, Summary,
};
pub use infer::{Condition, Generation, Model, Turned};
pub use params::{parameter_counts, parameter_shapes};
pub use train::loss::{StepLosses, Validation};
pub use train::optim::{AdamWConfig, Cooldown};
pub use train::run_dir::{LogLine, RunDir};
pub use train::schedule::{Schedule, ScheduleChange};
pub use train::trainer::{TrainSettings, Trainer};
pub use tssr::sampler::{InvalidOption, Method, SamplerOptions, StepReport, Turn, UnknownName};
pub use tssr::TrainOptions;
pub use tssr_kernels as kernels;

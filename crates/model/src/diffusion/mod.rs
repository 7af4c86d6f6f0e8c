//! Discrete diffusion on mesh tokens: the forward noise (method.md §2), the batch layout, the losses
//! and the decoupled training step (§4, Algorithm 1).

pub mod batch;
pub mod losses;
pub mod noise;
pub mod optim;
pub mod sampler;
pub mod train_step;

pub use batch::Batch;
pub use sampler::{sample, Method, SamplerOptions, StepReport};
pub use train_step::{train_step, train_step_phased, StepLosses, StepPhases, TrainOptions};

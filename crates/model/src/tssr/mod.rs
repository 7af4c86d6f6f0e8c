//! The TSSR model (method.md §2–§5): the denoiser network and its position signals, the forward
//! noise, the losses and the decoupled training step (§4, Algorithm 1), and the sampler (§5).

pub mod canvas;
pub mod losses;
pub mod network;
pub mod noise;
pub mod released_sampler;
pub mod sampler;
pub mod signals;
pub mod train_step;
pub mod validation;

pub use canvas::{Canvas, FaceTokens, Slot};
pub use sampler::{sample_canvas, sample_tokens, Method, SamplerOptions, StepReport};
pub use train_step::{train_step, train_step_phased, StepPhases, TrainOptions};

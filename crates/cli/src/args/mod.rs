//! Arguments shared by several commands: the model checkpoint and device, the sampler, the input
//! mesh, the model config.

pub mod checkpoint;
pub mod config;
pub mod input;
pub mod sampler;

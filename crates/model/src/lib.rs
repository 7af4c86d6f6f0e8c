//! The TSSR model (method.md): the networks (the TSSR hourglass denoiser and the autoregressive
#![warn(missing_docs)]
//! baseline), their training, inference and evaluation, on candle with fused CPU kernels.

pub mod ar;
pub mod arch;
pub mod checkpoint;
pub mod config;
pub mod data;
pub mod device;
pub mod error;
pub mod eval;
pub mod infer;
pub mod nn;
pub mod params;
#[cfg(test)]
mod test_util;
pub mod train;
pub mod tssr;

pub use config::Config;
pub use error::{ModelError, Result};
pub use tssr::network::TssrNet;

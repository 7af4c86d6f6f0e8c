//! The TSSR network (method.md §3) in candle: an hourglass transformer over token → vertex → face
//! levels with multi-level RoPE, level cross-attention and a Perceiver point encoder, plus a fused
//! FlashAttention-2 kernel for CPU.

pub mod ar;
pub mod arch;
pub mod attention;
pub mod block;
pub mod checkpoint;
pub mod config;
pub mod data;
pub mod device;
pub mod diffusion;
pub mod encoder;
pub mod error;
pub mod evaluate;
pub mod flops;
pub mod generate;
pub mod init;
pub mod layers;
pub mod network;
pub mod ops;
pub mod params;
pub mod rope;
pub mod signals;
#[cfg(test)]
mod test_util;
pub mod trainer;

pub use config::Config;
pub use error::{ModelError, Result};
pub use network::TssrNet;

//! The autoregressive baseline (method.md §7): its network, training step and KV-cached decoding.

pub mod decode;
pub mod network;
pub mod train;

pub use network::ArNet;

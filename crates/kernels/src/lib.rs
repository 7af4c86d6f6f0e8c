//! Fused CPU kernels for the tssr networks, each a candle custom op with its own backward pass:
//! bidirectional and causal attention with local windows ([`attention`], FlashAttention-2 tiles),
//! the element-wise chains and the optimiser update that dominate a candle training step on the CPU
//! ([`ops`]), and the matrix products of the linear layers and of the attention tiles, in f32 or in
//! bf16 ([`matmul`]). Every kernel falls back to an equivalent composite of candle ops on other
//! devices and dtypes; that composite is also its test oracle.
//!
//! This crate knows nothing of meshes or of the model: its inputs are tensors and shapes.
#![warn(missing_docs)]

pub mod attention;
pub mod matmul;
pub mod ops;
mod simd;
pub mod testing;

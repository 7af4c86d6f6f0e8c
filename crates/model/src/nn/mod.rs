//! Layers shared by the networks: linear, RMSNorm and SwiGLU, rotary tables, the attention block and
//! level stack, the point encoder and context, seeded initialisation, FLOP counts.

pub mod block;
pub mod encoder;
pub mod flops;
pub mod init;
pub mod layers;
pub mod rope;

//! Layers shared by the networks: linear, RMSNorm and SwiGLU, rotary tables, the attention block and
//! level stack, the point encoders (tssr's Perceiver, the released Michelangelo), the time and flag
//! embeddings and the context they make, seeded initialisation, FLOP counts.

pub mod block;
pub mod context;
pub mod encoder;
pub mod flops;
pub mod init;
pub mod layers;
pub mod michelangelo;
pub mod rope;
pub mod timestep;

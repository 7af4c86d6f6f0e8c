//! `tssr bench ...`: benchmarks whose numbers go into the notes (never timed tests). One file per
//! benchmark; `util` holds what they share (the timer, peak memory, the bench mesh and batch).

mod device;
mod generate;
mod mesh;
mod model;
mod util;

use anyhow::Result;

#[derive(clap::Subcommand)]
pub enum Bench {
    /// Geometry pipeline: tokenize, sample, FPS, metrics, reading; peak memory.
    Mesh(mesh::Args),
    /// The network: forward (sculptor + refiner) and train-step times, GFLOP/s against the matmul peak.
    Model(model::Args),
    /// Generation cost: hybrid TSSR (T steps) vs the KV-cached AR baseline of matched size, per N.
    Generate(generate::Args),
    /// A device against the CPU: ops and a forward pass (max abs difference), train-step times.
    Device(device::Args),
}

pub fn run(b: Bench) -> Result<()> {
    match b {
        Bench::Mesh(a) => mesh::run(a),
        Bench::Model(a) => model::run(a),
        Bench::Generate(a) => generate::run(a),
        Bench::Device(a) => device::run(a),
    }
}

//! Training, whichever the network: the run ([`trainer`]), the optimiser, the padded batch and the
//! losses both networks use.

pub mod batch;
pub mod loss;
pub mod optim;
pub mod run_dir;
pub mod schedule;
pub mod trainer;

//! Errors of the model crate.

/// What went wrong building, loading or running the network.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("invalid config: {0}")]
    Config(String),
    #[error("invalid input: {0}")]
    Input(String),
    #[error("device: {0}")]
    Device(String),
    #[error("checkpoint {path}: {problem}")]
    Checkpoint { path: String, problem: String },
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
    #[error(transparent)]
    Mesh(#[from] tssr_mesh::MeshError),
    #[error(transparent)]
    File(#[from] tssr_mesh::FileError),
    /// Reading or writing `path` failed (the message says it all; no separate source).
    #[error("{path}: {error}")]
    Io { path: String, error: std::io::Error },
}

pub type Result<T, E = ModelError> = std::result::Result<T, E>;

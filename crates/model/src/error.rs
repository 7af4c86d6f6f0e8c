//! Errors of the model crate.

/// What went wrong building, loading or running the network.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A config that breaks an invariant or does not parse.
    #[error("invalid config: {0}")]
    Config(String),
    /// An input, option or data source that cannot be used (shapes, face count, settings).
    #[error("invalid input: {0}")]
    Input(String),
    /// The requested device is not available or does not answer.
    #[error("device: {0}")]
    Device(String),
    /// A checkpoint that cannot be read or does not match the config.
    #[error("checkpoint {path}: {problem}")]
    Checkpoint {
        /// The checkpoint file.
        path: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A candle error (a tensor operation or a safetensors file).
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
    /// What is wrong with a mesh, point cloud or token file (from `tssr_mesh`).
    #[error(transparent)]
    Mesh(#[from] tssr_mesh::MeshError),
    /// A `tssr_mesh` error together with the file it is about.
    #[error(transparent)]
    File(#[from] tssr_mesh::FileError),
    /// Reading or writing `path` failed (the message says it all; no separate source).
    #[error("{path}: {error}")]
    Io {
        /// The file or directory.
        path: String,
        /// The I/O error.
        error: std::io::Error,
    },
}

/// The crate's result, with [`ModelError`] by default.
pub type Result<T, E = ModelError> = std::result::Result<T, E>;

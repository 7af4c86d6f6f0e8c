//! Errors of the geometry crate.
//!
//! [`MeshError`] says what is wrong with some content; [`FileError`] adds the file it came from, so a
//! user always reads `path: problem`.

use std::path::{Path, PathBuf};

/// What is wrong with a mesh, a point cloud or a token file.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// Reading or writing failed.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    #[error("not a valid {format} file: {detail}")]
    Parse { format: &'static str, detail: String },
    #[error("unsupported file extension {0:?} (expected one of: obj, ply, stl, off, gltf, glb)")]
    UnsupportedFormat(String),
    #[error("the mesh is empty (no faces)")]
    Empty,
    #[error("the point cloud is empty")]
    EmptyPoints,
    #[error("vertex {index} has a non-finite coordinate {value:?}")]
    NonFinite { index: usize, value: [f32; 3] },
    #[error("face {face} refers to vertex {index}, but there are only {vertices} vertices")]
    IndexOutOfRange { face: usize, index: u64, vertices: usize },
    #[error("face {face} has {corners} corners; a polygon needs at least 3")]
    BadPolygon { face: usize, corners: usize },
    #[error("every face has zero area")]
    ZeroArea,
    #[error("the mesh has {faces} faces, more than the limit of {max}")]
    TooManyFaces { faces: usize, max: usize },
    #[error("{0}")]
    Invalid(String),
}

impl MeshError {
    /// A parse error of the given format.
    pub fn parse(format: &'static str, detail: impl std::fmt::Display) -> Self {
        MeshError::Parse { format, detail: detail.to_string() }
    }

    /// Attach the file this error is about.
    pub fn at(self, path: impl AsRef<Path>) -> FileError {
        FileError { path: path.as_ref().to_path_buf(), error: self }
    }
}

/// A [`MeshError`] together with the file it is about. Its message is the whole story
/// (`path: problem`), so it has no separate source: a chain printer shows it once.
#[derive(Debug, thiserror::Error)]
#[error("{}: {error}", path.display())]
pub struct FileError {
    /// The file.
    pub path: PathBuf,
    /// What is wrong with it.
    pub error: MeshError,
}

/// Result of content-level operations.
pub type Result<T, E = MeshError> = std::result::Result<T, E>;

/// Extension to attach a path to a `Result<_, MeshError>`.
pub trait AtPath<T> {
    fn at(self, path: impl AsRef<Path>) -> Result<T, FileError>;
}

impl<T, E: Into<MeshError>> AtPath<T> for std::result::Result<T, E> {
    fn at(self, path: impl AsRef<Path>) -> Result<T, FileError> {
        self.map_err(|e| e.into().at(path))
    }
}

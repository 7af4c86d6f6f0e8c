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
    /// The content is not a valid file of the format.
    #[error("not a valid {format} file: {detail}")]
    Parse {
        /// The format name, e.g. `"STL"`.
        format: &'static str,
        /// What is wrong.
        detail: String,
    },
    /// The file extension is not a known mesh format.
    #[error("unsupported file extension {0:?} (expected one of: obj, ply, stl, off, gltf, glb)")]
    UnsupportedFormat(String),
    /// The mesh has no faces.
    #[error("the mesh is empty (no faces)")]
    Empty,
    /// The point cloud has no points.
    #[error("the point cloud is empty")]
    EmptyPoints,
    /// A vertex has a NaN or infinite coordinate.
    #[error("vertex {index} has a non-finite coordinate {value:?}")]
    NonFinite {
        /// The vertex index.
        index: usize,
        /// Its position.
        value: [f32; 3],
    },
    /// A face refers to a vertex that does not exist.
    #[error("face {face} refers to vertex {index}, but there are only {vertices} vertices")]
    IndexOutOfRange {
        /// The face index.
        face: usize,
        /// The vertex index it refers to.
        index: u64,
        /// The number of vertices.
        vertices: usize,
    },
    /// A polygon has fewer than 3 corners.
    #[error("face {face} has {corners} corners; a polygon needs at least 3")]
    BadPolygon {
        /// The face index.
        face: usize,
        /// Its number of corners.
        corners: usize,
    },
    /// Every face is degenerate.
    #[error("every face has zero area")]
    ZeroArea,
    /// The mesh has more faces than allowed.
    #[error("the mesh has {faces} faces, more than the limit of {max}")]
    TooManyFaces {
        /// The number of faces.
        faces: usize,
        /// The limit.
        max: usize,
    },
    /// Any other invalid content or argument, with its message.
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
    /// Attach the file the error is about.
    fn at(self, path: impl AsRef<Path>) -> Result<T, FileError>;
}

impl<T, E: Into<MeshError>> AtPath<T> for std::result::Result<T, E> {
    fn at(self, path: impl AsRef<Path>) -> Result<T, FileError> {
        self.map_err(|e| e.into().at(path))
    }
}

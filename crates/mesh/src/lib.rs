//! Geometry for tssr: everything around the network, with no ML dependency.
#![warn(missing_docs)]
//!
//! - [`io`]: read OBJ / PLY / STL / OFF / glTF / GLB (polygons ear-clipped), write OBJ / PLY / GLB.
//! - [`tokenizer`]: the Meshtron tokenizer of method.md §1 (normalise → quantise → clean → sort → emit),
//!   and the authors' released one (official-format.md §5, [`tokenizer::released`]).
//! - [`pointcloud`]: area-uniform surface samples with normals, farthest-point sampling, point IO.
//! - [`fit`]: decoded vertices moved (within a bin or two) to fit the input points.
//! - [`orient`]: decoded faces' windings made consistent and facing the input points' normals.
//! - [`metrics`]: HD, CD-L1, CD-L2, NC, F1 of method.md §6 through a [`bvh`]; the [`topology`] report.
//! - [`shapes`]: a seeded generator of artist-like low-poly shapes.
//! - `render` (default feature `render`): flat-shaded PNG renders, multi-view sheets, line charts.

pub mod error;
pub mod geom;
pub mod mesh;

pub use error::{AtPath, FileError, MeshError};
pub use mesh::Mesh;
pub mod atomic;
pub mod pointcloud;
pub use pointcloud::PointCloud;
pub mod bvh;
pub mod fit;
pub mod footprint;
pub mod io;
pub mod metrics;
pub mod orient;
#[cfg(feature = "render")]
pub mod render;
pub mod shapes;
pub mod tokenizer;
pub mod topology;
pub mod triangulate;
pub use io::{parse_mesh, read_mesh, write_mesh, Format};

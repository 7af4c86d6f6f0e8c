//! Arguments shared by commands that read a mesh, and the one place that reads and validates it.

use std::path::Path;

use anyhow::Result;
use tssr_mesh::tokenizer::UpAxis;
use tssr_mesh::{io, Mesh, MeshError, PointCloud};

/// Default `--max-faces`: far beyond any artist mesh, small enough to refuse a runaway file.
pub const DEFAULT_MAX_FACES: usize = 2_000_000;

#[derive(clap::Args, Clone, Copy, Debug)]
pub struct MeshInput {
    /// Refuse meshes with more faces than this.
    #[arg(long, default_value_t = DEFAULT_MAX_FACES)]
    pub max_faces: usize,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Up {
    #[default]
    Y,
    Z,
}

impl From<Up> for UpAxis {
    fn from(u: Up) -> UpAxis {
        match u {
            Up::Y => UpAxis::Y,
            Up::Z => UpAxis::Z,
        }
    }
}

impl MeshInput {
    /// Read and validate a mesh: non-empty, with area, at most `max_faces` faces.
    pub fn read(&self, path: &Path) -> Result<Mesh> {
        let mesh = io::read_mesh(path)?;
        mesh.validate(Some(self.max_faces)).map_err(|e: MeshError| e.at(path))?;
        Ok(mesh)
    }
}

fn rotate_to_z_up(v: [f32; 3], up: UpAxis) -> [f32; 3] {
    tssr_mesh::geom::to32(up.to_internal(tssr_mesh::geom::to64(v)))
}

/// The mesh in the internal z-up frame.
pub fn to_z_up(mesh: &Mesh, up: UpAxis) -> Result<Mesh> {
    Ok(mesh.map_vertices(|v| rotate_to_z_up(v, up))?)
}

/// The point cloud (points and normals) in the internal z-up frame.
pub fn points_to_z_up(cloud: &PointCloud, up: UpAxis) -> Result<PointCloud> {
    let rot = |v: &[f32; 3]| rotate_to_z_up(*v, up);
    Ok(PointCloud::new(cloud.points().iter().map(rot).collect(), Some(cloud.normals().iter().map(rot).collect()))?)
}

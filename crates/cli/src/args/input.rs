//! Arguments shared by commands that read a mesh, and the one place that reads and validates it.

use std::path::Path;

use anyhow::Result;
use tssr_mesh::io::Input;
use tssr_mesh::tokenizer::UpAxis;
use tssr_mesh::{io, Mesh, MeshError};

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

    /// Read a mesh (validated as by [`MeshInput::read`]) or a point cloud ([`io::read_input`]).
    pub fn read_input(&self, path: &Path) -> Result<Input> {
        let input = io::read_input(path)?;
        if let Input::Mesh(mesh) = &input {
            mesh.validate(Some(self.max_faces)).map_err(|e: MeshError| e.at(path))?;
        }
        Ok(input)
    }
}

//! Point-cloud files.
//!
//! - `.ply`: the `vertex` element's x/y/z and, when present, nx/ny/nz (ascii or binary; the faces
//!   of a PLY mesh are ignored). Written as binary little endian with float x y z nx ny nz.
//! - `.xyz` / `.txt`: one point per line, `x y z` or `x y z nx ny nz`, separated by spaces, tabs or
//!   commas; `#` comments and blank lines are skipped. Written with normals when the cloud has any.

use std::io::{self, Write};
use std::path::Path;

use super::{excerpt, number, text_lines, Format};
use crate::atomic::write_atomic;
use crate::error::{FileError, MeshError, Result};
use crate::pointcloud::PointCloud;

/// A point-cloud file kind, by extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Kind {
    Ply,
    Xyz,
}

impl Kind {
    pub(super) fn from_path(path: &Path) -> Result<Kind> {
        let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
        match ext.as_str() {
            "ply" => Ok(Kind::Ply),
            "xyz" | "txt" => Ok(Kind::Xyz),
            _ => Err(MeshError::Invalid(format!(
                "unsupported point-cloud file extension {ext:?} (expected one of: ply, xyz, txt)"
            ))),
        }
    }
}

/// Read a point cloud (`.ply`, `.xyz` or `.txt`). Points without normals get zero normals.
///
/// Errors name the file; an empty cloud is [`MeshError::EmptyPoints`].
pub fn read_points(path: &Path) -> Result<PointCloud, FileError> {
    let kind = Kind::from_path(path).map_err(|e| e.at(path))?;
    let bytes = std::fs::read(path).map_err(|e| MeshError::Io(e).at(path))?;
    parse_points(&bytes, kind).map_err(|e| e.at(path))
}

pub(super) fn parse_points(bytes: &[u8], kind: Kind) -> Result<PointCloud> {
    let (points, normals) = match kind {
        Kind::Ply => {
            let data = super::ply::read(bytes)?;
            (data.vertices, data.normals)
        }
        Kind::Xyz => parse_xyz(bytes)?,
    };
    if points.is_empty() {
        return Err(MeshError::EmptyPoints);
    }
    PointCloud::new(points, normals)
}

type Columns = (Vec<[f32; 3]>, Option<Vec<[f32; 3]>>);

fn parse_xyz(bytes: &[u8]) -> Result<Columns> {
    // Messages say "XYZ"; `MeshError::Parse` wants a static name.
    let err = |detail: std::fmt::Arguments| MeshError::parse("XYZ", detail);
    // Any text format stands in for XYZ here: images, archives, PLY and GLB files are refused.
    if let Some(what) = super::foreign_magic(bytes, Format::Obj) {
        return Err(err(format_args!("the content is {what}")));
    }
    if bytes.contains(&0) {
        return Err(err(format_args!("binary content")));
    }
    let mut points = Vec::new();
    let mut normals = Vec::new();
    let mut columns: Option<(usize, usize)> = None; // (count, first line)
    let mut values = Vec::with_capacity(6);
    for (line_no, line) in text_lines(bytes) {
        values.clear();
        for word in line.split(|&b| b.is_ascii_whitespace() || b == b',').filter(|w| !w.is_empty()) {
            let v: f32 = number(word).ok_or_else(|| {
                err(format_args!("line {line_no}: cannot read number `{}` in `{}`", excerpt(word), excerpt(line)))
            })?;
            values.push(v);
        }
        if values.is_empty() {
            continue;
        }
        match columns {
            None if values.len() == 3 || values.len() == 6 => columns = Some((values.len(), line_no)),
            None => {
                return Err(err(format_args!(
                    "line {line_no} has {} numbers; expected `x y z` or `x y z nx ny nz`",
                    values.len()
                )))
            }
            Some((n, first)) if n != values.len() => {
                return Err(err(format_args!("line {line_no} has {} numbers, but line {first} has {n}", values.len())))
            }
            Some(_) => {}
        }
        points.push([values[0], values[1], values[2]]);
        if values.len() == 6 {
            normals.push([values[3], values[4], values[5]]);
        }
    }
    let has_normals = columns.is_some_and(|(n, _)| n == 6);
    Ok((points, has_normals.then_some(normals)))
}

/// Write a point cloud (`.ply`, `.xyz` or `.txt`), atomically.
///
/// PLY files always carry normals (zeros where unknown); text files only when the cloud has some.
/// Coordinates round-trip exactly.
pub fn write_points(path: &Path, cloud: &PointCloud) -> Result<(), FileError> {
    let kind = Kind::from_path(path).map_err(|e| e.at(path))?;
    write_atomic(path, |w| match kind {
        Kind::Ply => super::ply::write_points(w, cloud.points(), cloud.normals()),
        Kind::Xyz => write_xyz(w, cloud),
    })
    .map_err(|e| MeshError::Io(e).at(path))
}

fn write_xyz(w: &mut dyn Write, cloud: &PointCloud) -> io::Result<()> {
    let normals = cloud.has_normals();
    writeln!(w, "# {} points: x y z{}", cloud.len(), if normals { " nx ny nz" } else { "" })?;
    for (p, n) in cloud.points().iter().zip(cloud.normals()) {
        if normals {
            writeln!(w, "{:?} {:?} {:?} {:?} {:?} {:?}", p[0], p[1], p[2], n[0], n[1], n[2])?;
        } else {
            writeln!(w, "{:?} {:?} {:?}", p[0], p[1], p[2])?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn xyz_msg(text: &str) -> String {
        parse_points(text.as_bytes(), Kind::Xyz).unwrap_err().to_string()
    }

    fn cloud(normals: bool) -> PointCloud {
        let p = vec![[0.1, -0.0, 1e-7], [1.0 / 3.0, 2.5e8, -7.25], [f32::MAX, 1.0, -1.0]];
        let n = normals.then(|| vec![[0., 0., 1.], [0.6, 0.8, 0.], [-1., 0., 0.]]);
        PointCloud::new(p, n).unwrap()
    }

    #[test]
    fn round_trips() {
        let dir = tempfile::tempdir().unwrap();
        for ext in ["ply", "xyz", "txt", "PLY"] {
            for normals in [false, true] {
                let path = dir.path().join(format!("c{normals}.{ext}"));
                write_points(&path, &cloud(normals)).unwrap();
                let back = read_points(&path).unwrap();
                assert_eq!(back, cloud(normals), "{ext} {normals}");
                assert_eq!(back.has_normals(), normals);
            }
        }
    }

    #[test]
    fn text_variants() {
        let c = parse_points(b"# header\n1,2,3\n\n4\t5 6 # trailing\r\n", Kind::Xyz).unwrap();
        assert_eq!(c.points(), &[[1., 2., 3.], [4., 5., 6.]]);
        assert!(!c.has_normals());
        let c = parse_points(b"1 2 3 0 0 1\n4 5 6 0 1 0\n", Kind::Xyz).unwrap();
        assert_eq!(c.normals()[1], [0., 1., 0.]);
    }

    #[test]
    fn ply_mesh_vertices_are_points() {
        let ply = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
                   element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
        let c = parse_points(ply.as_bytes(), Kind::Ply).unwrap();
        assert_eq!(c.len(), 3);
        assert!(!c.has_normals());
    }

    #[test]
    fn errors() {
        assert!(xyz_msg("1 2 3\n4 5 6 7\n").contains("line 2 has 4 numbers, but line 1 has 3"));
        assert!(xyz_msg("1 2 3 4\n").contains("expected `x y z` or `x y z nx ny nz`"));
        assert!(xyz_msg("1 2 x\n").contains("cannot read number `x`"));
        assert!(xyz_msg("# nothing\n").contains("point cloud is empty"));
        assert!(xyz_msg("").contains("point cloud is empty"));
        assert!(xyz_msg("1 2 3\0").contains("binary content"));
        assert!(xyz_msg("nan 0 0\n").contains("non-finite"));
        assert!(xyz_msg("0 0 0 inf 0 0\n").contains("non-finite"));
        let ply = b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
        assert!(matches!(parse_points(ply, Kind::Ply), Err(MeshError::EmptyPoints)));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.obj");
        let err = write_points(&path, &cloud(true)).unwrap_err().to_string();
        assert!(err.starts_with(&path.display().to_string()) && err.contains("point-cloud file extension"), "{err}");
    }
}

//! Reading and writing meshes and point clouds.
//!
//! | format | read | write |
//! | --- | --- | --- |
//! | OBJ (`.obj`) | positions and faces of every object and group; polygons ear-clipped | `v` / `f` text, floats written to round-trip exactly |
//! | PLY (`.ply`) | ascii and binary (both endians); `vertex` x/y/z of any numeric type; `face` `vertex_indices` (or `vertex_index`) of any integer type; polygons ear-clipped | binary little endian, float x/y/z, `uchar`/`int` face lists |
//! | STL (`.stl`) | ascii and binary; exactly equal corners are welded into shared vertices | no |
//! | OFF (`.off`) | `OFF` / `COFF` / `NOFF` / `STOFF` ... headers, `#` comments, polygons ear-clipped | no |
//! | glTF (`.gltf`, `.glb`) | every triangle / strip / fan primitive of the default scene (or of every scene), with node transforms; `data:` and external buffers, sparse accessors | `.glb` only: one mesh, one primitive |
//!
//! Readers never panic and never allocate more than the input justifies: every count and index in a
//! file is checked, and errors say what is wrong (`not a valid STL file: binary STL of 1000 triangles
//! needs 50084 bytes, file has 300`). A file whose content is another known kind (a PNG image named
//! `.obj`, an OBJ named `.ply`) is reported as such. [`read_mesh`] gives the mesh as the file has it:
//! it does not call [`Mesh::validate`], but a file without any face is an error ([`MeshError::Empty`]).
//!
//! Point clouds (`.ply`, `.xyz`, `.txt`) are read and written by [`read_points`] and [`write_points`].

mod gltf;
mod obj;
mod off;
mod ply;
mod points;
mod stl;

use std::fmt;
use std::io::Write;
use std::path::Path;

use crate::atomic::write_atomic;
use crate::error::{FileError, MeshError, Result};
use crate::mesh::Mesh;
use crate::pointcloud::PointCloud;
use crate::triangulate::triangulate_polygon;

pub use points::{read_points, write_points};

/// A mesh file format, known by its file extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Format {
    /// Wavefront OBJ (`.obj`).
    Obj,
    /// Stanford PLY (`.ply`), ascii or binary.
    Ply,
    /// STL (`.stl`), ascii or binary.
    Stl,
    /// Object File Format (`.off`).
    Off,
    /// glTF 2.0 JSON (`.gltf`), buffers embedded as `data:` URIs or in files beside it.
    Gltf,
    /// Binary glTF 2.0 (`.glb`).
    Glb,
}

impl Format {
    /// All formats, in the order of the table in the [module docs](self).
    pub const ALL: [Format; 6] = [Format::Obj, Format::Ply, Format::Stl, Format::Off, Format::Gltf, Format::Glb];

    /// The format of a file, from its extension (case-insensitive).
    ///
    /// An unknown or missing extension is [`MeshError::UnsupportedFormat`].
    pub fn from_path(path: &Path) -> Result<Format> {
        let ext = path.extension().map(|e| e.to_string_lossy().into_owned()).unwrap_or_default();
        Format::from_extension(&ext).ok_or(MeshError::UnsupportedFormat(ext))
    }

    /// The format of an extension such as `"obj"` or `"GLB"` (no dot; case-insensitive).
    pub fn from_extension(ext: &str) -> Option<Format> {
        Format::ALL.into_iter().find(|f| f.extension().eq_ignore_ascii_case(ext))
    }

    /// The usual file extension, lower case, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Obj => "obj",
            Format::Ply => "ply",
            Format::Stl => "stl",
            Format::Off => "off",
            Format::Gltf => "gltf",
            Format::Glb => "glb",
        }
    }

    /// The name used in messages, such as `"OBJ"` or `"glTF"`.
    pub fn name(self) -> &'static str {
        match self {
            Format::Obj => "OBJ",
            Format::Ply => "PLY",
            Format::Stl => "STL",
            Format::Off => "OFF",
            Format::Gltf => "glTF",
            Format::Glb => "GLB",
        }
    }

    /// Whether [`write_mesh`] can write this format (OBJ, PLY and GLB).
    pub fn can_write(self) -> bool {
        matches!(self, Format::Obj | Format::Ply | Format::Glb)
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Read a mesh file; the format comes from the extension.
///
/// External buffers of a `.gltf` are looked up beside it. The mesh is returned as the file has it
/// (not validated, see [`Mesh::validate`]); a file without faces is [`MeshError::Empty`]. Every error
/// names the file.
pub fn read_mesh(path: &Path) -> Result<Mesh, FileError> {
    let format = Format::from_path(path).map_err(|e| e.at(path))?;
    let bytes = std::fs::read(path).map_err(|e| MeshError::Io(e).at(path))?;
    let base_dir = path.parent().map(|d| if d.as_os_str().is_empty() { Path::new(".") } else { d });
    parse_mesh(&bytes, format, base_dir).map_err(|e| e.at(path))
}

/// What an input file holds: a mesh, or a point cloud.
#[derive(Clone, Debug)]
pub enum Input {
    /// A mesh (as the file has it: not validated, see [`Mesh::validate`]).
    Mesh(Mesh),
    /// A point cloud (zero normals where the file has none).
    Points(PointCloud),
}

/// Read a mesh or a point cloud, reading and parsing the file once: `.xyz` and `.txt` are points; a
/// `.ply` is a mesh when it has faces and a point cloud when it has none; every other extension is
/// a mesh ([`read_mesh`]). Every error names the file.
pub fn read_input(path: &Path) -> Result<Input, FileError> {
    let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    match ext.as_str() {
        "xyz" | "txt" | "ply" => {
            let bytes = std::fs::read(path).map_err(|e| MeshError::Io(e).at(path))?;
            let parsed = match ext.as_str() {
                "ply" => ply::parse_input(&bytes),
                _ => points::parse_points(&bytes, points::Kind::Xyz).map(Input::Points),
            };
            parsed.map_err(|e| e.at(path))
        }
        _ => read_mesh(path).map(Input::Mesh),
    }
}

/// Parse the bytes of a mesh file of the given format.
///
/// `base_dir` is where the external buffers of a `.gltf` are looked up; with `None` only embedded
/// (`data:`) buffers can be used. A result without faces is [`MeshError::Empty`].
pub fn parse_mesh(bytes: &[u8], format: Format, base_dir: Option<&Path>) -> Result<Mesh> {
    let mesh = match format {
        Format::Obj => obj::parse(bytes),
        Format::Ply => ply::parse_mesh(bytes),
        Format::Stl => stl::parse(bytes),
        Format::Off => off::parse(bytes),
        Format::Gltf | Format::Glb => gltf::parse(bytes, format, base_dir),
    }?;
    if mesh.is_empty() {
        return Err(MeshError::Empty);
    }
    Ok(mesh)
}

/// Write a mesh file, atomically; the format comes from the extension (`.obj`, `.ply` or `.glb`).
///
/// Writing then reading gives back the same vertices, in the same order, and the same faces.
pub fn write_mesh(path: &Path, mesh: &Mesh) -> Result<(), FileError> {
    let format = Format::from_path(path).map_err(|e| e.at(path))?;
    check_writable(format, mesh).map_err(|e| e.at(path))?;
    write_atomic(path, |w| write_unchecked(w, mesh, format)).map_err(|e| MeshError::Io(e).at(path))
}

/// Write a mesh in the given format (OBJ, PLY or GLB) to any writer.
pub fn write_mesh_to(w: &mut dyn Write, mesh: &Mesh, format: Format) -> Result<()> {
    check_writable(format, mesh)?;
    Ok(write_unchecked(w, mesh, format)?)
}

fn check_writable(format: Format, mesh: &Mesh) -> Result<()> {
    if !format.can_write() {
        return Err(MeshError::Invalid(format!(
            "cannot write {} files; write .obj, .ply or .glb instead",
            format.name()
        )));
    }
    if format == Format::Ply && mesh.num_vertices() > i32::MAX as usize {
        return Err(MeshError::Invalid(format!("{} vertices are too many for a PLY file", mesh.num_vertices())));
    }
    if format == Format::Glb {
        gltf::check_writable(mesh)?;
    }
    Ok(())
}

fn write_unchecked(w: &mut dyn Write, mesh: &Mesh, format: Format) -> std::io::Result<()> {
    match format {
        Format::Obj => obj::write(w, mesh),
        Format::Ply => ply::write_mesh(w, mesh),
        Format::Glb => gltf::write_glb(w, mesh),
        Format::Stl | Format::Off | Format::Gltf => {
            Err(std::io::Error::new(std::io::ErrorKind::Unsupported, format!("cannot write {format} files")))
        }
    }
}

/// A parse error of `format`.
pub(crate) fn parse_error(format: Format, detail: impl fmt::Display) -> MeshError {
    MeshError::parse(format.name(), detail)
}

/// A parse error of `format`, saying what the content looks like when it looks like something else.
pub(crate) fn parse_error_hinted(format: Format, bytes: &[u8], detail: impl fmt::Display) -> MeshError {
    match describe(bytes) {
        // Binary formats are binary data; saying so would not help.
        Some((_, "binary data")) if matches!(format, Format::Stl | Format::Ply | Format::Glb) => {
            parse_error(format, detail)
        }
        Some((kind, what)) if kind != Some(format) => {
            parse_error(format, format_args!("{detail} (the content looks like {what})"))
        }
        _ => parse_error(format, detail),
    }
}

/// Refuse text formats with binary content (NUL bytes), and content that is clearly another kind of
/// file (an image, an archive, another binary mesh format).
pub(crate) fn check_text(bytes: &[u8], format: Format) -> Result<()> {
    if let Some(what) = foreign_magic(bytes, format) {
        return Err(parse_error(format, format_args!("the content is {what}")));
    }
    if bytes.contains(&0) {
        return Err(parse_error(format, "binary content (NUL bytes)"));
    }
    Ok(())
}

/// The kind of content whose signature `bytes` starts with, when it is unmistakably not `format`.
pub(crate) fn foreign_magic(bytes: &[u8], format: Format) -> Option<&'static str> {
    const MAGIC: &[(&[u8], &str)] = &[
        (b"\x89PNG\r\n\x1a\n", "a PNG image"),
        (b"\xff\xd8\xff", "a JPEG image"),
        (b"GIF87a", "a GIF image"),
        (b"GIF89a", "a GIF image"),
        (b"PK\x03\x04", "a ZIP archive"),
        (b"\x1f\x8b", "a gzip archive"),
        (b"7z\xbc\xaf\x27\x1c", "a 7-Zip archive"),
        (b"%PDF-", "a PDF document"),
        (b"Kaydara FBX Binary", "an FBX file"),
    ];
    if let Some((_, what)) = MAGIC.iter().find(|(m, _)| bytes.starts_with(m)) {
        return Some(what);
    }
    if bytes.starts_with(b"glTF") && !matches!(format, Format::Glb | Format::Gltf) {
        return Some("a GLB (binary glTF) file");
    }
    if (bytes.starts_with(b"ply\n") || bytes.starts_with(b"ply\r\n")) && format != Format::Ply {
        return Some("a PLY file");
    }
    None
}

/// A guess at what some bytes are, for error messages: the format, if a mesh format, and a description.
fn describe(bytes: &[u8]) -> Option<(Option<Format>, &'static str)> {
    if let Some(what) = foreign_magic(bytes, Format::Obj) {
        let kind = match what {
            "a GLB (binary glTF) file" => Some(Format::Glb),
            "a PLY file" => Some(Format::Ply),
            _ => None,
        };
        return Some((kind, what));
    }
    let head = &bytes[..bytes.len().min(4096)];
    let text = match std::str::from_utf8(head) {
        Ok(t) => t,
        // A cut in the middle of a UTF-8 sequence at the end of the head is still text.
        Err(e) if e.valid_up_to() + 4 >= head.len() && e.error_len().is_none() => {
            std::str::from_utf8(&head[..e.valid_up_to()]).unwrap_or_default()
        }
        Err(_) => return Some((None, "binary data")),
    };
    if text.chars().any(|c| c.is_control() && !c.is_whitespace()) {
        return Some((None, "binary data"));
    }
    let trimmed = text.trim_start();
    if trimmed.starts_with('{') {
        return Some(if trimmed.contains("\"asset\"") { (Some(Format::Gltf), "glTF JSON") } else { (None, "JSON") });
    }
    if trimmed.starts_with("solid") {
        return Some((Some(Format::Stl), "an ASCII STL file"));
    }
    if trimmed.split_ascii_whitespace().next().is_some_and(off::is_header_keyword) {
        return Some((Some(Format::Off), "an OFF file"));
    }
    let mut lines = text.lines().map(str::trim_start);
    if lines.any(|l| l.starts_with("v ") || l.starts_with("f ")) {
        return Some((Some(Format::Obj), "an OBJ file"));
    }
    if trimmed.is_empty() {
        return None;
    }
    Some((None, "plain text"))
}

/// Polygons gathered into a triangle mesh: indices checked, polygons ear-clipped.
#[derive(Default)]
pub(crate) struct Builder {
    pub vertices: Vec<[f32; 3]>,
    pub faces: Vec<[u32; 3]>,
    polygons: usize,
}

impl Builder {
    pub fn new(vertices: Vec<[f32; 3]>) -> Builder {
        Builder { vertices, faces: Vec::new(), polygons: 0 }
    }

    /// Add a polygon: at least 3 corners, each a vertex index in range. Polygons are numbered from 0
    /// in the order they are added, for error messages.
    pub fn polygon(&mut self, corners: &[u32]) -> Result<()> {
        let face = self.polygons;
        self.polygons += 1;
        if corners.len() < 3 {
            return Err(MeshError::BadPolygon { face, corners: corners.len() });
        }
        let n = self.vertices.len();
        if let Some(&index) = corners.iter().find(|&&i| i as usize >= n) {
            return Err(MeshError::IndexOutOfRange { face, index: index as u64, vertices: n });
        }
        match *corners {
            [a, b, c] => self.faces.push([a, b, c]),
            _ => self.faces.extend(triangulate_polygon(&self.vertices, corners)),
        }
        Ok(())
    }

    pub fn finish(self) -> Result<Mesh> {
        Mesh::new(self.vertices, self.faces)
    }
}

/// Check that every coordinate is finite (before triangulating with them).
pub(crate) fn check_finite(vertices: &[[f32; 3]]) -> Result<()> {
    match vertices.iter().position(|v| !v.iter().all(|c| c.is_finite())) {
        Some(index) => Err(MeshError::NonFinite { index, value: vertices[index] }),
        None => Ok(()),
    }
}

/// A short, printable excerpt of a line of a text file, for error messages.
pub(crate) fn excerpt(line: &[u8]) -> String {
    let s = String::from_utf8_lossy(line);
    let s = s.trim();
    match s.char_indices().nth(60) {
        Some((cut, _)) => format!("{}...", &s[..cut]),
        None => s.to_string(),
    }
}

/// Lines of a text file (`\n`, `\r\n` or old Mac `\r` endings), numbered from 1, with `#` comments
/// removed.
pub(crate) fn text_lines(bytes: &[u8]) -> impl Iterator<Item = (usize, &[u8])> {
    let sep = if bytes.contains(&b'\n') { b'\n' } else { b'\r' };
    bytes.split(move |&b| b == sep).enumerate().map(|(i, line)| {
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        let line = match line.iter().position(|&b| b == b'#') {
            Some(p) => &line[..p],
            None => line,
        };
        (i + 1, line)
    })
}

/// Whitespace-separated tokens of a line.
pub(crate) fn tokens(line: &[u8]) -> impl Iterator<Item = &[u8]> {
    line.split(|b| b.is_ascii_whitespace()).filter(|t| !t.is_empty())
}

/// Parse a number token.
pub(crate) fn number<T: std::str::FromStr>(token: &[u8]) -> Option<T> {
    std::str::from_utf8(token).ok()?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn cube_quads() -> (Vec<[f32; 3]>, Vec<Vec<u32>>) {
        let v = vec![
            [0., 0., 0.],
            [1., 0., 0.],
            [1., 1., 0.],
            [0., 1., 0.],
            [0., 0., 1.],
            [1., 0., 1.],
            [1., 1., 1.],
            [0., 1., 1.],
        ];
        let f = vec![
            vec![0, 3, 2, 1],
            vec![4, 5, 6, 7],
            vec![0, 1, 5, 4],
            vec![1, 2, 6, 5],
            vec![2, 3, 7, 6],
            vec![3, 0, 4, 7],
        ];
        (v, f)
    }

    /// A mesh whose vertex order is not the order faces first use them, with an unused vertex and
    /// values that do not print short.
    pub(crate) fn awkward_mesh() -> Mesh {
        let vertices = vec![
            [0.1, -0.0, 1e-7],
            [1.0 / 3.0, 2.5e8, -7.25],
            [f32::MAX, f32::MIN_POSITIVE, 123456.79],
            [9.0, 9.0, 9.0],
            [-1.5, 0.333, 1e-30],
        ];
        Mesh::new(vertices, vec![[2, 1, 0], [4, 2, 1], [0, 4, 2]]).unwrap()
    }

    #[test]
    fn format_from_path() {
        assert_eq!(Format::from_path(Path::new("a/b.OBJ")).unwrap(), Format::Obj);
        assert_eq!(Format::from_path(Path::new("x.Glb")).unwrap(), Format::Glb);
        assert_eq!(Format::from_path(Path::new("x.gltf")).unwrap(), Format::Gltf);
        assert!(matches!(Format::from_path(Path::new("x.fbx")), Err(MeshError::UnsupportedFormat(e)) if e == "fbx"));
        assert!(matches!(Format::from_path(Path::new("noext")), Err(MeshError::UnsupportedFormat(e)) if e.is_empty()));
        for f in Format::ALL {
            assert_eq!(Format::from_extension(f.extension()), Some(f));
        }
    }

    #[test]
    fn round_trips_through_files_are_exact() {
        let dir = tempfile::tempdir().unwrap();
        let mesh = awkward_mesh();
        for ext in ["obj", "ply", "glb"] {
            let path = dir.path().join(format!("m.{ext}"));
            write_mesh(&path, &mesh).unwrap();
            let back = read_mesh(&path).unwrap();
            assert_eq!(back, mesh, "{ext}");
            // Signs of zeros survive too.
            assert_eq!(back.vertices()[0][1].to_bits(), (-0.0f32).to_bits(), "{ext}");
        }
    }

    #[test]
    fn writing_other_formats_is_refused_without_creating_a_file() {
        let dir = tempfile::tempdir().unwrap();
        for ext in ["stl", "off", "gltf", "fbx"] {
            let path = dir.path().join(format!("m.{ext}"));
            let err = write_mesh(&path, &awkward_mesh()).unwrap_err();
            assert!(err.to_string().starts_with(&path.display().to_string()), "{err}");
            assert!(!path.exists());
        }
    }

    #[test]
    fn read_errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("missing.obj");
        let err = read_mesh(&missing).unwrap_err();
        assert!(err.to_string().starts_with(&missing.display().to_string()), "{err}");
        assert!(matches!(err.error, MeshError::Io(_)));
        let only_vertices = dir.path().join("v.obj");
        std::fs::write(&only_vertices, "v 0 0 0\nv 1 0 0\n").unwrap();
        assert!(matches!(read_mesh(&only_vertices).unwrap_err().error, MeshError::Empty));
    }

    /// A missing file is said once: the error has no source chain repeating the OS message.
    #[test]
    fn a_missing_file_is_said_once() {
        let missing = std::path::Path::new("no-such-dir/nonexist.obj");
        let err = read_input(missing).unwrap_err();
        let mut chain = err.to_string();
        let mut source = std::error::Error::source(&err);
        while let Some(s) = source {
            chain.push_str(&format!(": {s}"));
            source = s.source();
        }
        assert_eq!(chain.matches("no-such-dir/nonexist.obj").count(), 1, "{chain}");
        assert_eq!(chain.matches("(os error").count(), 1, "{chain}");
    }

    /// `read_input`: a PLY with faces is a mesh, one without faces a cloud, `.xyz` a cloud.
    #[test]
    fn inputs_are_meshes_or_points_by_content() {
        let dir = tempfile::tempdir().unwrap();
        let mesh_ply = dir.path().join("m.ply");
        write_mesh(&mesh_ply, &awkward_mesh()).unwrap();
        assert!(
            matches!(read_input(&mesh_ply).unwrap(), Input::Mesh(m) if m.num_faces() == awkward_mesh().num_faces())
        );
        let cloud = PointCloud::new(vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], Some(vec![[0.0, 0.0, 1.0]; 2])).unwrap();
        for name in ["p.ply", "p.xyz"] {
            let p = dir.path().join(name);
            write_points(&p, &cloud).unwrap();
            match read_input(&p).unwrap() {
                Input::Points(c) => assert_eq!((c.points(), c.normals()), (cloud.points(), cloud.normals()), "{name}"),
                Input::Mesh(_) => panic!("{name} read as a mesh"),
            }
        }
    }

    #[test]
    fn foreign_content_is_named() {
        let png = b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR";
        for format in Format::ALL {
            let err = parse_mesh(png, format, None).unwrap_err().to_string();
            assert!(err.contains("PNG image"), "{format}: {err}");
            assert!(err.starts_with(&format!("not a valid {} file", format.name())), "{err}");
        }
        let obj = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
        let err = parse_mesh(obj, Format::Ply, None).unwrap_err().to_string();
        assert!(err.contains("OBJ file"), "{err}");
        let err = parse_mesh(b"hello, world\n", Format::Glb, None).unwrap_err().to_string();
        assert!(err.contains("plain text"), "{err}");
    }

    #[test]
    fn builder_checks_polygons() {
        let (v, f) = cube_quads();
        let mut b = Builder::new(v);
        for p in &f {
            b.polygon(p).unwrap();
        }
        assert!(matches!(b.polygon(&[0, 1]), Err(MeshError::BadPolygon { face: 6, corners: 2 })));
        assert!(matches!(b.polygon(&[0, 1, 8]), Err(MeshError::IndexOutOfRange { face: 7, index: 8, vertices: 8 })));
        let m = b.finish().unwrap();
        assert_eq!(m.num_faces(), 12);
        assert!((m.total_area() - 6.0).abs() < 1e-12);
    }
}

//! Stanford PLY, read through `ply-rs`, written by hand.
//!
//! The header is checked here before `ply-rs` sees the file: `ply-rs` panics on numbers too large
//! for 64 bits in the header, and would loop over a declared count of 10^12 property-less elements.
//! Here every element count must fit in what follows the header.

use std::io::{self, Write};

use ply_rs::parser::Parser;
use ply_rs::ply::{Property, PropertyAccess};

use super::{excerpt, parse_error, parse_error_hinted, Builder, Format};
use crate::error::{MeshError, Result};
use crate::mesh::Mesh;

fn error(detail: impl std::fmt::Display) -> MeshError {
    parse_error(Format::Ply, detail)
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Encoding {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &[u8]) -> Option<Scalar> {
        Some(match name {
            b"char" | b"int8" => Scalar::I8,
            b"uchar" | b"uint8" => Scalar::U8,
            b"short" | b"int16" => Scalar::I16,
            b"ushort" | b"uint16" => Scalar::U16,
            b"int" | b"int32" => Scalar::I32,
            b"uint" | b"uint32" => Scalar::U32,
            b"float" | b"float32" => Scalar::F32,
            b"double" | b"float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> u64 {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_int(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug)]
struct PropertyDef {
    name: String,
    kind: Kind,
}

#[derive(Debug)]
struct ElementDef {
    name: String,
    count: u64,
    properties: Vec<PropertyDef>,
}

impl ElementDef {
    fn property(&self, name: &str) -> Option<&PropertyDef> {
        self.properties.iter().find(|p| p.name == name)
    }

    /// A scalar property, or an error naming what is missing.
    fn scalar(&self, name: &str) -> Result<()> {
        match self.property(name) {
            Some(PropertyDef { kind: Kind::Scalar(_), .. }) => Ok(()),
            Some(_) => Err(error(format_args!("`{}` property `{name}` is a list, not a number", self.name))),
            None => Err(error(format_args!("the `{}` element has no `{name}` property", self.name))),
        }
    }

    /// The fewest bytes one element takes in the payload.
    fn min_size(&self, encoding: Encoding) -> u64 {
        let bytes: u64 = match encoding {
            // At least one digit or separator per property.
            Encoding::Ascii => self.properties.len() as u64,
            _ => self
                .properties
                .iter()
                .map(|p| match p.kind {
                    Kind::Scalar(s) => s.size(),
                    Kind::List { count, .. } => count.size(),
                })
                .sum(),
        };
        bytes.max(1)
    }
}

#[derive(Debug)]
struct Header {
    encoding: Encoding,
    elements: Vec<ElementDef>,
}

impl Header {
    fn element(&self, name: &str) -> Option<&ElementDef> {
        self.elements.iter().find(|e| e.name == name)
    }
}

/// Every run of digits of a `format` or `element` line fits in a `u64` (`ply-rs` panics otherwise).
fn digits_fit(line: &[u8]) -> bool {
    line.split(|b| !b.is_ascii_digit()).filter(|run| !run.is_empty()).all(|run| super::number::<u64>(run).is_some())
}

/// Read and check the header; also check that the declared counts fit in the payload.
fn parse_header(bytes: &[u8]) -> Result<Header> {
    let mut lines = bytes.split(|&b| b == b'\n');
    let first = lines.next().unwrap_or_default();
    if first.strip_suffix(b"\r").unwrap_or(first).trim_ascii_end() != b"ply" {
        return Err(parse_error_hinted(Format::Ply, bytes, "does not start with `ply`"));
    }
    let mut offset = first.len() + 1;
    let mut encoding = None;
    let mut elements: Vec<ElementDef> = Vec::new();
    let mut ended = false;
    for (i, raw) in lines.enumerate() {
        let line_no = i + 2;
        offset += raw.len() + 1;
        let line = raw.strip_suffix(b"\r").unwrap_or(raw);
        let words: Vec<&[u8]> = super::tokens(line).collect();
        let bad = || error(format_args!("header line {line_no} `{}` is not valid", excerpt(line)));
        if (line.starts_with(b"format") || line.starts_with(b"element")) && !digits_fit(line) {
            return Err(error(format_args!("header line {line_no} `{}` has a number too large", excerpt(line))));
        }
        match words.as_slice() {
            [] => {}
            [b"end_header"] => {
                ended = true;
                break;
            }
            [b"comment" | b"obj_info", ..] => {}
            [b"format", enc, version] => {
                let e = match *enc {
                    b"ascii" => Encoding::Ascii,
                    b"binary_little_endian" => Encoding::BinaryLittleEndian,
                    b"binary_big_endian" => Encoding::BinaryBigEndian,
                    _ => return Err(error(format_args!("unknown format `{}`", excerpt(enc)))),
                };
                if !version.split(|&b| b == b'.').all(|p| !p.is_empty() && p.iter().all(u8::is_ascii_digit)) {
                    return Err(bad());
                }
                if encoding.is_some_and(|old| old != e) {
                    return Err(error(format_args!("header line {line_no}: a second, different `format` line")));
                }
                encoding = Some(e);
            }
            [b"element", name, count] => {
                let count = super::number::<u64>(count).ok_or_else(bad)?;
                let name = String::from_utf8_lossy(name).into_owned();
                elements.push(ElementDef { name, count, properties: Vec::new() });
            }
            [b"property", rest @ ..] => {
                let (kind, name) = match rest {
                    [b"list", count, item, name] => {
                        let (count, item) = (Scalar::parse(count), Scalar::parse(item));
                        match (count, item) {
                            (Some(count), Some(item)) if count.is_int() => (Kind::List { count, item }, name),
                            _ => return Err(bad()),
                        }
                    }
                    [ty, name] => (Kind::Scalar(Scalar::parse(ty).ok_or_else(bad)?), name),
                    _ => return Err(bad()),
                };
                let element = elements
                    .last_mut()
                    .ok_or_else(|| error(format_args!("header line {line_no}: a property before any element")))?;
                element.properties.push(PropertyDef { name: String::from_utf8_lossy(name).into_owned(), kind });
            }
            _ => return Err(bad()),
        }
    }
    if !ended {
        return Err(error("the header has no `end_header` line"));
    }
    let encoding = encoding.ok_or_else(|| error("the header has no `format` line"))?;
    let payload = bytes.len().saturating_sub(offset) as u64;
    let mut needed = 0u64;
    for e in &elements {
        let size = e.min_size(encoding);
        needed = needed.saturating_add(e.count.saturating_mul(size));
        if needed > payload {
            return Err(error(format_args!(
                "the header declares {} `{}` elements of at least {size} bytes each, but only {payload} bytes \
                 follow the header",
                e.count, e.name
            )));
        }
    }
    Ok(Header { encoding, elements })
}

/// What this module keeps of one element: the coordinates and normals of a vertex, the index list of
/// a face.
#[derive(Default)]
struct Element {
    position: [f64; 3],
    normal: [f64; 3],
    indices: Vec<i64>,
}

fn scalar_value(p: &Property) -> f64 {
    match *p {
        Property::Char(v) => v as f64,
        Property::UChar(v) => v as f64,
        Property::Short(v) => v as f64,
        Property::UShort(v) => v as f64,
        Property::Int(v) => v as f64,
        Property::UInt(v) => v as f64,
        Property::Float(v) => v as f64,
        Property::Double(v) => v,
        _ => f64::NAN,
    }
}

fn int_list(p: Property) -> Vec<i64> {
    match p {
        Property::ListChar(v) => v.into_iter().map(i64::from).collect(),
        Property::ListUChar(v) => v.into_iter().map(i64::from).collect(),
        Property::ListShort(v) => v.into_iter().map(i64::from).collect(),
        Property::ListUShort(v) => v.into_iter().map(i64::from).collect(),
        Property::ListInt(v) => v.into_iter().map(i64::from).collect(),
        Property::ListUInt(v) => v.into_iter().map(i64::from).collect(),
        _ => Vec::new(),
    }
}

impl PropertyAccess for Element {
    fn new() -> Self {
        Element::default()
    }

    fn set_property(&mut self, name: String, property: Property) {
        match name.as_str() {
            "x" => self.position[0] = scalar_value(&property),
            "y" => self.position[1] = scalar_value(&property),
            "z" => self.position[2] = scalar_value(&property),
            "nx" => self.normal[0] = scalar_value(&property),
            "ny" => self.normal[1] = scalar_value(&property),
            "nz" => self.normal[2] = scalar_value(&property),
            "vertex_indices" | "vertex_index" => self.indices = int_list(property),
            _ => {}
        }
    }
}

/// The content of a PLY file this crate uses.
pub(super) struct PlyData {
    pub vertices: Vec<[f32; 3]>,
    /// Vertex normals, when the vertices have `nx`, `ny` and `nz`.
    pub normals: Option<Vec<[f32; 3]>>,
    /// Face index lists, when there is a `face` element.
    pub faces: Option<Vec<Vec<i64>>>,
}

/// Read the vertices (and normals) and faces of a PLY file.
pub(super) fn read(bytes: &[u8]) -> Result<PlyData> {
    let header = parse_header(bytes)?;
    let vertex = header.element("vertex").ok_or_else(|| error("the header has no `vertex` element"))?;
    for name in ["x", "y", "z"] {
        vertex.scalar(name)?;
    }
    let has_normals = ["nx", "ny", "nz"].iter().all(|n| vertex.scalar(n).is_ok());
    let face = header.element("face");
    if let Some(face) = face {
        let list = face.property("vertex_indices").or_else(|| face.property("vertex_index"));
        match list.map(|p| p.kind) {
            Some(Kind::List { item, .. }) if item.is_int() => {}
            Some(_) => return Err(error("the `face` vertex index list is not a list of integers")),
            None if face.count == 0 => {}
            None => return Err(error("the `face` element has no `vertex_indices` list")),
        }
    }

    let mut reader = bytes;
    let ply = Parser::<Element>::new().read_ply(&mut reader).map_err(|e| {
        // ply-rs reports some early ends as InvalidInput with the EOF error in the message.
        if e.kind() == io::ErrorKind::UnexpectedEof || e.to_string().contains("UnexpectedEof") {
            let what = match header.encoding {
                Encoding::Ascii => "ascii",
                _ => "binary",
            };
            error(format_args!("the {what} data ends before all the elements the header declares (truncated?)"))
        } else {
            let msg = e.to_string().replace("\n\t", "; ").replace('\n', "; ");
            error(msg)
        }
    })?;
    let empty = Vec::new();
    let vertex_data = ply.payload.get("vertex").unwrap_or(&empty);
    let vertices: Vec<[f32; 3]> = vertex_data.iter().map(|e| e.position.map(|c| c as f32)).collect();
    let normals = has_normals.then(|| vertex_data.iter().map(|e| e.normal.map(|c| c as f32)).collect());
    let faces = face.map(|_| {
        let mut data = ply.payload.into_iter().find(|(k, _)| k == "face").map(|(_, v)| v).unwrap_or_default();
        data.iter_mut().map(|e| std::mem::take(&mut e.indices)).collect()
    });
    Ok(PlyData { vertices, normals, faces })
}

/// Parse a PLY mesh: the `vertex` and `face` elements; polygons are ear-clipped.
pub(super) fn parse_mesh(bytes: &[u8]) -> Result<Mesh> {
    mesh_of(read(bytes)?)
}

/// A PLY file with at least one face is a mesh, one without faces a point cloud.
pub(super) fn parse_input(bytes: &[u8]) -> Result<super::Input> {
    let data = read(bytes)?;
    if data.faces.as_ref().is_none_or(|f| f.is_empty()) {
        if data.vertices.is_empty() {
            return Err(MeshError::EmptyPoints);
        }
        super::check_finite(&data.vertices)?;
        return Ok(super::Input::Points(crate::pointcloud::PointCloud::new(data.vertices, data.normals)?));
    }
    Ok(super::Input::Mesh(mesh_of(data)?))
}

fn mesh_of(data: PlyData) -> Result<Mesh> {
    super::check_finite(&data.vertices)?;
    let n = data.vertices.len();
    let mut builder = Builder::new(data.vertices);
    let mut corners = Vec::new();
    for (face, list) in data.faces.unwrap_or_default().iter().enumerate() {
        corners.clear();
        for &i in list {
            if i < 0 {
                return Err(error(format_args!("face {face} has a negative vertex index {i}")));
            }
            let i = u32::try_from(i).map_err(|_| MeshError::IndexOutOfRange { face, index: i as u64, vertices: n })?;
            corners.push(i);
        }
        builder.polygon(&corners)?;
    }
    builder.finish()
}

fn write_header(
    w: &mut dyn Write,
    vertices: usize,
    vertex_properties: &[&str],
    faces: Option<usize>,
) -> io::Result<()> {
    writeln!(w, "ply\nformat binary_little_endian 1.0\ncomment written by tssr\nelement vertex {vertices}")?;
    for p in vertex_properties {
        writeln!(w, "property float {p}")?;
    }
    if let Some(faces) = faces {
        writeln!(w, "element face {faces}\nproperty list uchar int vertex_indices")?;
    }
    writeln!(w, "end_header")
}

/// Write a binary little-endian PLY: float x/y/z vertices, `uchar`/`int` face lists.
pub(super) fn write_mesh(w: &mut dyn Write, mesh: &Mesh) -> io::Result<()> {
    write_header(w, mesh.num_vertices(), &["x", "y", "z"], Some(mesh.num_faces()))?;
    for v in mesh.vertices() {
        for c in v {
            w.write_all(&c.to_le_bytes())?;
        }
    }
    for f in mesh.faces() {
        w.write_all(&[3])?;
        for &i in f {
            w.write_all(&(i as i32).to_le_bytes())?;
        }
    }
    Ok(())
}

/// Write a binary little-endian PLY of points with float x/y/z and nx/ny/nz.
pub(super) fn write_points(w: &mut dyn Write, points: &[[f32; 3]], normals: &[[f32; 3]]) -> io::Result<()> {
    write_header(w, points.len(), &["x", "y", "z", "nx", "ny", "nz"], None)?;
    for (p, n) in points.iter().zip(normals) {
        for c in p.iter().chain(n) {
            w.write_all(&c.to_le_bytes())?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::parse_mesh as parse;

    fn ply(bytes: &[u8]) -> Result<Mesh> {
        parse(bytes, Format::Ply, None)
    }

    const ASCII: &str = "ply\nformat ascii 1.0\ncomment a unit square and a triangle\n\
        element vertex 5\nproperty float x\nproperty float y\nproperty float z\n\
        element face 2\nproperty list uchar int vertex_indices\nend_header\n\
        0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 2 2\n4 0 1 2 3\n3 0 1 4\n";

    /// A binary PLY with double coordinates, an extra property, a short/ushort face list, and an
    /// `edge` element after the faces.
    fn binary(big_endian: bool) -> Vec<u8> {
        let enc = if big_endian { "binary_big_endian" } else { "binary_little_endian" };
        let mut b = format!(
            "ply\r\nformat {enc} 1.0\r\nelement vertex 4\r\nproperty double x\r\nproperty double y\r\n\
             property double z\r\nproperty uchar red\r\nelement face 1\r\nproperty list short ushort vertex_index\r\n\
             element edge 1\r\nproperty int vertex1\r\nproperty int vertex2\r\nend_header\r\n"
        )
        .into_bytes();
        let f64b = |v: f64| if big_endian { v.to_be_bytes() } else { v.to_le_bytes() };
        for p in [[0., 0., 0.], [2., 0., 0.], [2., 2., 0.], [0., 2., 0.]] {
            for c in p {
                b.extend_from_slice(&f64b(c));
            }
            b.push(200);
        }
        let u16b = |v: u16| if big_endian { v.to_be_bytes() } else { v.to_le_bytes() };
        b.extend_from_slice(&u16b(4));
        for i in [0u16, 1, 2, 3] {
            b.extend_from_slice(&u16b(i));
        }
        let i32b = |v: i32| if big_endian { v.to_be_bytes() } else { v.to_le_bytes() };
        b.extend_from_slice(&i32b(0));
        b.extend_from_slice(&i32b(1));
        b
    }

    #[test]
    fn ascii_with_polygons() {
        let m = ply(ASCII.as_bytes()).unwrap();
        assert_eq!(m.num_vertices(), 5);
        assert_eq!(m.num_faces(), 3);
        assert!((m.total_area() - (1.0 + m.face_area(2))).abs() < 1e-12);
    }

    #[test]
    fn binary_both_endians() {
        for big in [false, true] {
            let m = ply(&binary(big)).unwrap();
            assert_eq!(m.vertices()[2], [2., 2., 0.]);
            assert_eq!(m.num_faces(), 2);
            assert!((m.total_area() - 4.0).abs() < 1e-12);
        }
    }

    #[test]
    fn write_then_read() {
        let mesh = crate::io::tests::awkward_mesh();
        let mut out = Vec::new();
        write_mesh(&mut out, &mesh).unwrap();
        assert_eq!(parse_mesh(&out).unwrap(), mesh);
    }

    #[test]
    fn points_with_and_without_normals() {
        let mut out = Vec::new();
        write_points(&mut out, &[[1., 2., 3.], [4., 5., 6.]], &[[0., 0., 1.], [1., 0., 0.]]).unwrap();
        let d = read(&out).unwrap();
        assert_eq!(d.vertices, vec![[1., 2., 3.], [4., 5., 6.]]);
        assert_eq!(d.normals, Some(vec![[0., 0., 1.], [1., 0., 0.]]));
        assert!(d.faces.is_none());
        let d = read(ASCII.as_bytes()).unwrap();
        assert!(d.normals.is_none());
        assert_eq!(d.faces.unwrap().len(), 2);
    }

    #[test]
    fn errors() {
        let msg = |b: &[u8]| ply(b).unwrap_err().to_string();
        let huge = ASCII.replace("element vertex 5", "element vertex 1000000000000");
        assert!(msg(huge.as_bytes()).contains("declares 1000000000000 `vertex` elements"), "{}", msg(huge.as_bytes()));
        let overflow = ASCII.replace("element vertex 5", "element vertex 99999999999999999999999");
        assert!(msg(overflow.as_bytes()).contains("number too large"));
        let no_props = "ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nend_header\n";
        assert!(msg(no_props.as_bytes()).contains("declares 4000000000"));
        let no_z = ASCII.replace("property float z\n", "");
        assert!(msg(no_z.as_bytes()).contains("the `vertex` element has no `z` property"));
        let out_of_range = ASCII.replace("3 0 1 4\n", "3 0 1 7\n");
        assert!(matches!(
            ply(out_of_range.as_bytes()),
            Err(MeshError::IndexOutOfRange { face: 1, index: 7, vertices: 5 })
        ));
        let negative = ASCII.replace("3 0 1 4\n", "3 0 1 -1\n");
        assert!(msg(negative.as_bytes()).contains("negative vertex index -1"));
        let two = ASCII.replace("3 0 1 4\n", "2 0 1\n");
        assert!(matches!(ply(two.as_bytes()), Err(MeshError::BadPolygon { face: 1, corners: 2 })));
        let nan = ASCII.replace("2 2 2\n", "nan 2 2\n");
        assert!(msg(nan.as_bytes()).contains("not a valid PLY file"));
        let mut nan_bin = binary(false);
        let at = nan_bin.len() - 8 - 4 * 2 - 2 - (8 * 3 + 1) * 4;
        nan_bin[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
        assert!(matches!(ply(&nan_bin), Err(MeshError::NonFinite { index: 0, .. })));
        let mut cut = binary(false);
        cut.truncate(cut.len() - 5);
        assert!(msg(&cut).contains("ends before"), "{}", msg(&cut));
        cut.truncate(cut.len() - 25);
        assert!(msg(&cut).contains("but only 88 bytes follow the header"), "{}", msg(&cut));
        assert!(msg(b"ply\nformat ascii 1.0\n").contains("no `end_header`"));
        assert!(msg(b"").contains("does not start with `ply`"));
        let only_vertices = ASCII.replace("element face 2\nproperty list uchar int vertex_indices\n", "");
        let only_vertices = only_vertices.replace("4 0 1 2 3\n3 0 1 4\n", "");
        assert!(matches!(ply(only_vertices.as_bytes()), Err(MeshError::Empty)));
        let float_list = ASCII.replace("list uchar int", "list uchar float");
        assert!(msg(float_list.as_bytes()).contains("not a list of integers"));
    }
}

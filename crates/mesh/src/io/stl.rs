//! STL, ascii (through `stl_io`) and binary.
//!
//! STL stores three corners per triangle and no shared vertices; corners with exactly equal
//! coordinates are welded into one vertex (`-0.0` and `0.0` count as equal), numbered in order of
//! first appearance.
//!
//! A file is binary when its size is exactly what the triangle count at byte 80 says (even when
//! its 80-byte header starts with `solid`, as many exporters write), ascii when it starts with
//! `solid`, and binary otherwise.

use std::collections::HashMap;
use std::io::Cursor;

use super::{foreign_magic, parse_error, parse_error_hinted, Format};
use crate::error::{MeshError, Result};
use crate::mesh::Mesh;

const HEADER: usize = 84;
const TRIANGLE: usize = 50;

fn error(detail: impl std::fmt::Display) -> MeshError {
    parse_error(Format::Stl, detail)
}

/// Parse an STL file.
pub(super) fn parse(bytes: &[u8]) -> Result<Mesh> {
    let declared = bytes.get(80..HEADER).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as u64);
    let needed = declared.map(|n| HEADER as u64 + TRIANGLE as u64 * n);
    if needed == Some(bytes.len() as u64) {
        return parse_binary(bytes);
    }
    let text = bytes.trim_ascii_start();
    if text.starts_with(b"solid") {
        return parse_ascii(bytes, text);
    }
    if let Some(what) = foreign_magic(bytes, Format::Stl) {
        return Err(error(format_args!("the content is {what}")));
    }
    match (declared, needed) {
        (Some(n), Some(needed)) if needed > bytes.len() as u64 => Err(parse_error_hinted(
            Format::Stl,
            bytes,
            format_args!("binary STL of {n} triangles needs {needed} bytes, file has {}", bytes.len()),
        )),
        (Some(_), _) => parse_binary(bytes),
        (None, _) => Err(parse_error_hinted(
            Format::Stl,
            bytes,
            format_args!("file has {} bytes, too short for a binary STL (84 bytes at least)", bytes.len()),
        )),
    }
}

/// Weld corners into shared vertices.
#[derive(Default)]
struct Welder {
    vertices: Vec<[f32; 3]>,
    faces: Vec<[u32; 3]>,
    index: HashMap<[u32; 3], u32>,
}

impl Welder {
    fn with_capacity(triangles: usize) -> Welder {
        Welder {
            vertices: Vec::with_capacity(triangles / 2 + 3),
            faces: Vec::with_capacity(triangles),
            index: HashMap::with_capacity(triangles / 2 + 3),
        }
    }

    fn vertex(&mut self, v: [f32; 3]) -> u32 {
        // `+ 0.0` turns -0.0 into 0.0, so that both weld together.
        let key = v.map(|c| (c + 0.0).to_bits());
        let next = self.vertices.len() as u32;
        let i = *self.index.entry(key).or_insert(next);
        if i == next {
            self.vertices.push(v);
        }
        i
    }

    fn triangle(&mut self, corners: [[f32; 3]; 3]) -> Result<()> {
        if self.vertices.len() > u32::MAX as usize - 3 {
            return Err(error("more vertices than 32-bit indices allow"));
        }
        let f = corners.map(|c| self.vertex(c));
        self.faces.push(f);
        Ok(())
    }

    fn finish(self) -> Result<Mesh> {
        Mesh::new(self.vertices, self.faces)
    }
}

fn parse_binary(bytes: &[u8]) -> Result<Mesh> {
    let n = (bytes.len() - HEADER) / TRIANGLE;
    let declared = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
    let n = n.min(declared);
    let mut welder = Welder::with_capacity(n);
    for t in bytes[HEADER..].chunks_exact(TRIANGLE).take(n) {
        let f = |k: usize| f32::from_le_bytes([t[k], t[k + 1], t[k + 2], t[k + 3]]);
        // Bytes 0..12 are the normal, recomputed by whoever needs it; 48..50 the attribute.
        let corner = |c: usize| [f(12 + 12 * c), f(16 + 12 * c), f(20 + 12 * c)];
        welder.triangle([corner(0), corner(1), corner(2)])?;
    }
    welder.finish()
}

fn parse_ascii(bytes: &[u8], text: &[u8]) -> Result<Mesh> {
    if bytes.contains(&0) {
        return Err(error("starts with `solid` like an ascii STL, but has binary content (NUL bytes)"));
    }
    // `stl_io` wants the file to start with exactly "solid "; some writers put "solid\n".
    let owned;
    let data = if bytes.starts_with(b"solid ") {
        bytes
    } else {
        owned = [b"solid ", &text[5..]].concat();
        &owned[..]
    };
    let mut cursor = Cursor::new(data);
    let reader = stl_io::create_stl_reader(&mut cursor).map_err(|e| error(format_args!("ascii STL: {e}")))?;
    let mut welder = Welder::default();
    for (i, t) in reader.enumerate() {
        let t = t.map_err(|e| error(format_args!("ascii STL, facet {}: {e}", i + 1)))?;
        welder.triangle([t.vertices[0].0, t.vertices[1].0, t.vertices[2].0])?;
    }
    welder.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::parse_mesh;

    const TETRA: [[[f32; 3]; 3]; 4] = [
        [[0., -0.0, 0.], [0., 1., 0.], [1., 0., 0.]],
        [[0., 0., 0.], [1., 0., 0.], [0., 0., 1.]],
        [[0., 0., 0.], [0., 0., 1.], [0., 1., 0.]],
        [[1., 0., 0.], [0., 1., 0.], [0., 0., 1.]],
    ];

    fn binary(header: &[u8], triangles: &[[[f32; 3]; 3]]) -> Vec<u8> {
        let mut b = vec![b' '; 80];
        b[..header.len()].copy_from_slice(header);
        b.extend_from_slice(&(triangles.len() as u32).to_le_bytes());
        for t in triangles {
            b.extend_from_slice(&[0; 12]);
            for c in t.iter().flatten() {
                b.extend_from_slice(&c.to_le_bytes());
            }
            b.extend_from_slice(&[0, 0]);
        }
        b
    }

    fn ascii(triangles: &[[[f32; 3]; 3]], first_line: &str) -> String {
        let mut s = format!("{first_line}\n");
        for t in triangles {
            s += "  facet normal 0 0 0\n    outer loop\n";
            for c in t {
                s += &format!("      vertex {:e} {:e} {:e}\n", c[0], c[1], c[2]);
            }
            s += "    endloop\n  endfacet\n";
        }
        s + "endsolid tetra\n"
    }

    fn check_tetra(m: &Mesh) {
        assert_eq!(m.num_vertices(), 4, "corners welded");
        assert_eq!(m.num_faces(), 4);
        assert_eq!(m.faces()[3], [2, 1, 3]);
        assert!((m.total_area() - (1.5 + 3f64.sqrt() / 2.0)).abs() < 1e-6);
    }

    #[test]
    fn binary_and_ascii() {
        check_tetra(&parse_mesh(&binary(b"made by X", &TETRA), Format::Stl, None).unwrap());
        // A binary file whose header starts with "solid" is still binary.
        check_tetra(&parse_mesh(&binary(b"solid tetra", &TETRA), Format::Stl, None).unwrap());
        check_tetra(&parse_mesh(ascii(&TETRA, "solid tetra").as_bytes(), Format::Stl, None).unwrap());
        check_tetra(&parse_mesh(ascii(&TETRA, "solid").as_bytes(), Format::Stl, None).unwrap());
        check_tetra(&parse_mesh(ascii(&TETRA, "  solid\r").as_bytes(), Format::Stl, None).unwrap());
    }

    #[test]
    fn binary_errors() {
        let msg = |b: &[u8]| parse_mesh(b, Format::Stl, None).unwrap_err().to_string();
        let mut b = binary(b"", &[TETRA; 2].concat());
        b[80..84].copy_from_slice(&1000u32.to_le_bytes());
        b.truncate(300);
        assert_eq!(msg(&b), "not a valid STL file: binary STL of 1000 triangles needs 50084 bytes, file has 300");
        assert!(msg(&[1, 2, 3]).contains("too short for a binary STL"));
        assert!(matches!(parse_mesh(&binary(b"", &[]), Format::Stl, None), Err(MeshError::Empty)));
        let nan = binary(b"", &[[[f32::NAN, 0., 0.], [1., 0., 0.], [0., 1., 0.]]]);
        assert!(matches!(parse_mesh(&nan, Format::Stl, None), Err(MeshError::NonFinite { index: 0, .. })));
        // Trailing bytes after the declared triangles are ignored.
        let mut padded = binary(b"", &TETRA);
        padded.extend_from_slice(&[0; 7]);
        check_tetra(&parse_mesh(&padded, Format::Stl, None).unwrap());
    }

    #[test]
    fn ascii_errors() {
        let msg = |s: &str| parse_mesh(s.as_bytes(), Format::Stl, None).unwrap_err().to_string();
        let text = ascii(&TETRA, "solid t");
        assert!(msg(&text.replacen("vertex 0e0 1e0 0e0", "vertex 0 1", 1)).contains("facet 1"));
        assert!(msg(&text.replacen("vertex 0e0 1e0 0e0", "vertex nan 1 0", 1)).contains("finite"));
        assert!(msg(&text[..text.len() - 60]).contains("not a valid STL file: ascii STL"));
    }
}

//! Wavefront OBJ: `v` positions and `f` faces; everything else (normals, texture coordinates,
//! materials, groups, lines, curves) is skipped.
//!
//! OBJ indices are global to the file, so every object and group lands in one vertex list, in file
//! order. Faces may use `v`, `v/vt`, `v//vn`, `v/vt/vn` corners and negative (relative) indices.

use std::io::{self, Write};

use super::{check_text, excerpt, number, parse_error, parse_error_hinted, text_lines, tokens, Builder, Format};
use crate::error::{MeshError, Result};
use crate::mesh::Mesh;

fn at_line(line: usize, detail: impl std::fmt::Display) -> MeshError {
    parse_error(Format::Obj, format_args!("line {line}: {detail}"))
}

/// Parse an OBJ file.
pub(super) fn parse(bytes: &[u8]) -> Result<Mesh> {
    check_text(bytes, Format::Obj)?;

    // First pass: the positions, so that faces may refer to vertices defined after them.
    let mut vertices: Vec<[f32; 3]> = Vec::new();
    let mut any_face = false;
    for (line_no, line) in text_lines(bytes) {
        let mut words = tokens(line);
        match words.next() {
            Some(b"v") => {
                let mut xyz = [0f32; 3];
                for c in &mut xyz {
                    *c = words.next().and_then(number::<f32>).ok_or_else(|| {
                        at_line(line_no, format_args!("cannot read vertex `{}` (3 numbers expected)", excerpt(line)))
                    })?;
                }
                if !xyz.iter().all(|c| c.is_finite()) {
                    return Err(MeshError::NonFinite { index: vertices.len(), value: xyz });
                }
                vertices.push(xyz);
            }
            Some(b"f") => any_face = true,
            _ => {}
        }
    }
    if vertices.is_empty() && !any_face {
        return Err(parse_error_hinted(Format::Obj, bytes, "no vertices or faces (`v` / `f` lines)"));
    }
    let total = vertices.len();
    if total > u32::MAX as usize {
        return Err(parse_error(Format::Obj, format_args!("{total} vertices are more than 32-bit indices allow")));
    }

    // Second pass: the faces.
    let mut builder = Builder::new(vertices);
    let mut seen = 0i64; // vertices defined before the current line, for relative indices
    let mut corners = Vec::new();
    for (line_no, line) in text_lines(bytes) {
        let mut words = tokens(line);
        match words.next() {
            Some(b"v") => seen += 1,
            Some(b"f") => {
                corners.clear();
                for word in words {
                    let position = word.split(|&b| b == b'/').next().unwrap_or(word);
                    let i: i64 = number(position)
                        .ok_or_else(|| at_line(line_no, format_args!("cannot read face corner `{}`", excerpt(word))))?;
                    let index = match i {
                        0 => return Err(at_line(line_no, "face refers to vertex 0, but OBJ indices start at 1")),
                        i if i > 0 => i - 1,
                        i => seen + i,
                    };
                    if index < 0 {
                        return Err(at_line(
                            line_no,
                            format_args!("relative index {i} goes before the first vertex ({seen} defined so far)"),
                        ));
                    }
                    if index >= total as i64 {
                        return Err(at_line(
                            line_no,
                            format_args!("face refers to vertex {}, but there are only {total} vertices", index + 1),
                        ));
                    }
                    corners.push(index as u32);
                }
                if corners.len() < 3 {
                    return Err(at_line(
                        line_no,
                        format_args!("face has {} corners; a polygon needs at least 3", corners.len()),
                    ));
                }
                builder.polygon(&corners)?;
            }
            _ => {}
        }
    }
    builder.finish()
}

/// Write `v` / `f` lines. Coordinates are printed in the shortest form that reads back as the same
/// `f32`, so a write / read round trip is exact.
pub(super) fn write(w: &mut dyn Write, mesh: &Mesh) -> io::Result<()> {
    writeln!(w, "# {} vertices, {} faces", mesh.num_vertices(), mesh.num_faces())?;
    for [x, y, z] in mesh.vertices() {
        writeln!(w, "v {x:?} {y:?} {z:?}")?;
    }
    for [a, b, c] in mesh.faces() {
        writeln!(w, "f {} {} {}", *a as u64 + 1, *b as u64 + 1, *c as u64 + 1)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::parse_mesh;

    fn obj(text: &str) -> Result<Mesh> {
        parse_mesh(text.as_bytes(), Format::Obj, None)
    }

    #[test]
    fn triangles_quads_and_polygons() {
        let m = obj("# a quad and an L-shaped hexagon\n\
             v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n\
             f 1 2 3 4\n\
             v 0 0 1\nv 2 0 1\nv 2 1 1\nv 1 1 1\nv 1 2 1\nv 0 2 1\n\
             f 5 6 7 8 9 10\n\
             f 1 2 3\n")
        .unwrap();
        assert_eq!(m.num_vertices(), 10);
        assert_eq!(m.num_faces(), 2 + 4 + 1);
        assert!((m.total_area() - (1.0 + 3.0 + 0.5)).abs() < 1e-9);
        assert!((0..m.num_faces()).all(|f| m.face_normal(f)[2] > 0.99), "winding kept");
    }

    #[test]
    fn corner_forms_relative_indices_groups_and_junk() {
        let text = "mtllib x.mtl\r\no first\r\nv 0 0 0 1\r\nv 1 0 0 0.5 0.5 0.5\r\nvt 0 0\r\nvn 0 0 1\r\nv 0 1 0\r\n\
                    g second\r\nusemtl red\r\ns off\r\nf 1/1/1 2/1/1 3/1/1\r\nf -3//1 -2//1 -1//1 # comment\r\n\
                    l 1 2 3\r\np 1\r\nv 5 5 5\r\nf 1/1 3/1 4/1\r\n";
        let m = obj(text).unwrap();
        assert_eq!(m.vertices(), &[[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [5., 5., 5.]]);
        assert_eq!(m.faces(), &[[0, 1, 2], [0, 1, 2], [0, 2, 3]]);
        // A face may use a vertex defined after it.
        let m = obj("f 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 1 0\n").unwrap();
        assert_eq!(m.num_faces(), 1);
    }

    #[test]
    fn errors_say_what_and_where() {
        let msg = |t: &str| obj(t).unwrap_err().to_string();
        assert_eq!(
            msg("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 17\n"),
            "not a valid OBJ file: line 4: face refers to vertex 17, but there are only 3 vertices"
        );
        assert!(msg("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n").contains("line 4: face refers to vertex 0"));
        assert!(msg("v 0 0 0\nf -1 -2 -3\n").contains("relative index -2 goes before the first vertex"));
        assert!(msg("v 0 0 0\nv 1 0 0\nf 1 2\n").contains("line 3: face has 2 corners"));
        assert!(msg("v 0 0\n").contains("line 1: cannot read vertex `v 0 0`"));
        assert!(msg("v 0 0 0\nf 1 a 1\n").contains("cannot read face corner `a`"));
        assert!(msg("hello\nworld\n").contains("no vertices or faces"));
        assert!(msg("v 0 0 0\0\n").contains("binary content"));
        assert!(matches!(obj("v 0 0 0\nv 1 0 0\n"), Err(MeshError::Empty)));
        assert!(matches!(obj("v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n"), Err(MeshError::NonFinite { index: 1, .. })));
        assert!(matches!(obj("v inf 0 0\n"), Err(MeshError::NonFinite { index: 0, .. })));
    }

    #[test]
    fn non_utf8_comments_are_fine() {
        let mut bytes = b"# export\xe9 par \xc9tienne\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec();
        bytes.extend_from_slice(b"o \xff\xfe\n");
        assert_eq!(parse_mesh(&bytes, Format::Obj, None).unwrap().num_faces(), 1);
    }

    #[test]
    fn write_then_read() {
        let mesh = crate::io::tests::awkward_mesh();
        let mut out = Vec::new();
        write(&mut out, &mesh).unwrap();
        let text = String::from_utf8(out.clone()).unwrap();
        assert!(text.contains("\nf 3 2 1\n"), "{text}");
        assert_eq!(parse(&out).unwrap(), mesh);
    }
}

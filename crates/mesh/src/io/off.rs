//! Object File Format (OFF), ascii.
//!
//! ```text
//! [ST][C][N]OFF [#vertices #faces #edges]
//! #vertices #faces #edges          (when not on the header line)
//! x y z [normal] [colour] [s t]    one line per vertex
//! n i1 .. in [colour]              one line per face
//! ```
//!
//! `#` starts a comment; blank lines are skipped. Only the first three numbers of a vertex line and
//! the indices of a face line are used. The header keyword may be missing (the file then starts with
//! the counts). 4D (`4OFF`), n-dimensional (`nOFF`) and binary OFF are not supported.

use super::{check_finite, excerpt, number, parse_error, parse_error_hinted, text_lines, tokens, Builder, Format};
use crate::error::{MeshError, Result};
use crate::mesh::Mesh;

fn error(detail: impl std::fmt::Display) -> MeshError {
    parse_error(Format::Off, detail)
}

fn at_line(line: usize, detail: impl std::fmt::Display) -> MeshError {
    error(format_args!("line {line}: {detail}"))
}

/// The header keyword `[ST][C][N][4][n]OFF`: `Some(supported)` when `word` is one.
fn header_keyword(word: &[u8]) -> Option<bool> {
    let mut w = word;
    for prefix in [&b"ST"[..], b"C", b"N"] {
        w = w.strip_prefix(prefix).unwrap_or(w);
    }
    let mut supported = true;
    for prefix in [&b"4"[..], b"n"] {
        if let Some(rest) = w.strip_prefix(prefix) {
            w = rest;
            supported = false;
        }
    }
    (w == b"OFF").then_some(supported)
}

/// Whether `word` is an OFF header keyword (`OFF`, `COFF`, `NOFF`, `STOFF`, ...).
pub(super) fn is_header_keyword(word: &str) -> bool {
    header_keyword(word.as_bytes()).is_some()
}

/// Parse an OFF file.
pub(super) fn parse(bytes: &[u8]) -> Result<Mesh> {
    let mut lines = text_lines(bytes)
        .map(|(n, l)| (n, l.trim_ascii()))
        .filter(|(_, l)| !l.is_empty())
        .map(|(n, l)| (n, l, tokens(l).collect::<Vec<_>>()));

    // The header keyword, and the counts on the same line or the next.
    let Some((line_no, first, words)) = lines.next() else {
        return Err(parse_error_hinted(Format::Off, bytes, "no header (the file is empty)"));
    };
    let head = words.first().copied().unwrap_or_default();
    let mut counts: Vec<&[u8]> = match header_keyword(head) {
        Some(false) => return Err(error(format_args!("`{}` (4D or n-dimensional) is not supported", excerpt(head)))),
        Some(true) => words[1..].to_vec(),
        None if number::<u64>(head).is_some() => words.clone(),
        None => {
            return Err(parse_error_hinted(
                Format::Off,
                bytes,
                format_args!("line {line_no}: `{}` is not an OFF header", excerpt(first)),
            ))
        }
    };
    if counts.first() == Some(&&b"BINARY"[..]) {
        return Err(error("binary OFF is not supported"));
    }
    super::check_text(bytes, Format::Off)?;
    let mut counts_line = line_no;
    if counts.is_empty() {
        let (n, _, words) = lines.next().ok_or_else(|| error("the file ends before the vertex and face counts"))?;
        counts_line = n;
        counts = words;
    }
    let (nv, nf) = match counts.as_slice() {
        [v, f, ..] => match (number::<u64>(v), number::<u64>(f)) {
            (Some(v), Some(f)) => (v, f),
            _ => return Err(at_line(counts_line, "cannot read the vertex and face counts")),
        },
        _ => return Err(at_line(counts_line, "expected the vertex, face (and edge) counts")),
    };
    if nv > u32::MAX as u64 {
        return Err(at_line(counts_line, format_args!("{nv} vertices are more than 32-bit indices allow")));
    }

    // Each vertex takes at least 6 bytes ("0 0 0\n"): never reserve more than the file can hold.
    let mut vertices = Vec::with_capacity((nv as usize).min(bytes.len() / 6));
    for k in 0..nv {
        let (n, line, words) = lines
            .next()
            .ok_or_else(|| error(format_args!("the header declares {nv} vertices, but the file ends after {k}")))?;
        let xyz: Option<Vec<f32>> = words.iter().take(3).map(|w| number::<f32>(w)).collect();
        match xyz.as_deref() {
            Some(&[x, y, z]) => vertices.push([x, y, z]),
            _ => return Err(at_line(n, format_args!("cannot read vertex {k} from `{}`", excerpt(line)))),
        }
    }
    check_finite(&vertices)?;

    let mut builder = Builder::new(vertices);
    let mut corners = Vec::new();
    for face in 0..nf {
        let (n, line, words) = lines
            .next()
            .ok_or_else(|| error(format_args!("the header declares {nf} faces, but the file ends after {face}")))?;
        let face = face as usize;
        let count: u64 = words.first().and_then(|w| number(w)).ok_or_else(|| {
            at_line(n, format_args!("cannot read the corner count of face {face} from `{}`", excerpt(line)))
        })?;
        let listed = words.len().saturating_sub(1);
        if count > listed as u64 {
            return Err(at_line(n, format_args!("face {face} has {count} corners but lists only {listed} indices")));
        }
        corners.clear();
        for w in words.iter().skip(1).take(count as usize) {
            let i: i64 = number(w)
                .ok_or_else(|| at_line(n, format_args!("cannot read vertex index `{}` of face {face}", excerpt(w))))?;
            if i < 0 {
                return Err(at_line(n, format_args!("face {face} has a negative vertex index {i}")));
            }
            let i = u32::try_from(i).map_err(|_| MeshError::IndexOutOfRange {
                face,
                index: i as u64,
                vertices: builder.vertices.len(),
            })?;
            corners.push(i);
        }
        builder.polygon(&corners)?;
    }
    if let Some((n, line, _)) = lines.next() {
        return Err(at_line(
            n,
            format_args!(
                "`{}` after the {nv} vertices and {nf} faces the header declares (wrong counts?)",
                excerpt(line)
            ),
        ));
    }
    builder.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::parse_mesh;

    fn off(text: &str) -> Result<Mesh> {
        parse_mesh(text.as_bytes(), Format::Off, None)
    }

    const CUBE: &str = "OFF\n# a unit cube\n8 6 12\n\
        0 0 0\n1 0 0\n1 1 0\n0 1 0\n0 0 1\n1 0 1\n1 1 1\n0 1 1\n\
        4 0 3 2 1\n4 4 5 6 7  # top\n4 0 1 5 4\n4 1 2 6 5\n4 2 3 7 6\n4 3 0 4 7\n";

    #[test]
    fn cube_of_quads() {
        let m = off(CUBE).unwrap();
        assert_eq!(m.num_vertices(), 8);
        assert_eq!(m.num_faces(), 12);
        assert!((m.total_area() - 6.0).abs() < 1e-12);
        // Outward normals kept: the bottom face points down.
        assert_eq!(m.face_normal(0), [0., 0., -1.]);
    }

    #[test]
    fn header_variants_colours_and_comments() {
        let text = "COFF 3 1 0 # counts on the header line\n\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n\
                    0 1 0 0 0 255 255\n3 0 1 2 0.5 0.5 0.5\n";
        assert_eq!(off(text).unwrap().num_faces(), 1);
        let text = "# leading comment\r\nSTCNOFF\r\n3 1 3\r\n0 0 0 0 0 1 1 1 1 1 0 0\r\n1 0 0 0 0 1 1 1 1 1 1 0\r\n\
                    0 1 0 0 0 1 1 1 1 1 0 1\r\n3 0 1 2\r\n";
        assert_eq!(off(text).unwrap().vertices()[1], [1., 0., 0.]);
        // No header keyword at all.
        assert_eq!(off("3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n").unwrap().num_faces(), 1);
    }

    #[test]
    fn errors() {
        let msg = |t: &str| off(t).unwrap_err().to_string();
        assert!(msg("OFF\n8 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
            .contains("declares 8 vertices, but the file ends after 4"));
        assert!(msg("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 2\n").contains("wrong counts"));
        assert!(matches!(
            off("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n"),
            Err(MeshError::BadPolygon { face: 0, corners: 2 })
        ));
        assert!(matches!(
            off("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n"),
            Err(MeshError::IndexOutOfRange { face: 0, index: 3, vertices: 3 })
        ));
        assert!(msg("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n4 0 1 2\n").contains("lists only 3 indices"));
        assert!(msg("OFF\n3 1 0\n0 0 0\n1 0\n0 1 0\n3 0 1 2\n").contains("line 4: cannot read vertex 1"));
        assert!(msg("OFF BINARY\n").contains("binary OFF"));
        assert!(msg("4OFF\n").contains("not supported"));
        assert!(msg("hello\n").contains("not an OFF header"));
        assert!(msg("OFF\n1000000000000 1 0\n0 0 0\n").contains("more than 32-bit"));
        assert!(msg("OFF\n100000000 1 0\n0 0 0\n").contains("declares 100000000 vertices"));
        assert!(matches!(
            off("OFF\n3 1 0\nnan 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
            Err(MeshError::NonFinite { index: 0, .. })
        ));
        assert!(matches!(off("OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n"), Err(MeshError::Empty)));
    }
}

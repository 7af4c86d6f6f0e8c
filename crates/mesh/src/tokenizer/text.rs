//! The token text format: one face per line, 9 integers separated by whitespace.

use std::path::Path;

use crate::atomic::write_atomic;
use crate::error::{AtPath, FileError, MeshError, Result};

use super::seq::TokenSeq;

/// Parse token text. Blank lines and `#` comments are skipped.
pub fn parse_tokens(text: &str) -> Result<TokenSeq> {
    let mut ids = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let before = ids.len();
        for word in line.split_whitespace() {
            let id = word
                .parse::<u32>()
                .map_err(|_| MeshError::parse("token", format!("line {}: {word:?} is not a token id", n + 1)))?;
            ids.push(id);
        }
        if ids.len() - before != 9 {
            return Err(MeshError::parse(
                "token",
                format!("line {}: a face has 9 tokens, this line has {}", n + 1, ids.len() - before),
            ));
        }
    }
    TokenSeq::new(ids)
}

/// Read a token file.
pub fn read_tokens(path: &Path) -> Result<TokenSeq, FileError> {
    let bytes = std::fs::read(path).at(path)?;
    let text = std::str::from_utf8(&bytes).map_err(|_| MeshError::parse("token", "binary content").at(path))?;
    parse_tokens(text).at(path)
}

/// Write a token file atomically, one face per line.
pub fn write_tokens(path: &Path, tokens: &TokenSeq) -> Result<(), FileError> {
    write_atomic(path, |w| {
        for f in tokens.faces() {
            let line: Vec<String> = f.iter().map(u32::to_string).collect();
            writeln!(w, "{}", line.join(" "))?;
        }
        Ok(())
    })
    .at(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.txt");
        let seq = TokenSeq::new((0..18).collect()).unwrap();
        write_tokens(&p, &seq).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap().lines().count(), 2);
        assert_eq!(read_tokens(&p).unwrap(), seq);
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse_tokens("1 2 3 4 5 6 7 8 9\n1 2 3\n").unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("has 3"), "{e}");
        let e = parse_tokens("1 2 3 4 5 6 7 8 x\n").unwrap_err().to_string();
        assert!(e.contains("\"x\""), "{e}");
        assert!(parse_tokens("# comment\n\n").unwrap().is_empty());
    }
}

//! Token sequences: always a whole number of faces (9 tokens each), with per-token positions
//! (method.md §1, "Position of token i") and the shared-vertex groups of the connection loss (§1.8).

use std::collections::HashMap;
use std::num::NonZeroUsize;

use crate::error::{MeshError, Result};

/// 3 vertices × (z, y, x).
pub const TOKENS_PER_FACE: usize = 9;

/// A requested number of faces: at least 1.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct FaceCount(NonZeroUsize);

impl FaceCount {
    /// `n` faces; errors when `n` is 0.
    pub fn new(n: usize) -> Result<FaceCount> {
        NonZeroUsize::new(n)
            .map(FaceCount)
            .ok_or_else(|| MeshError::Invalid("the face count must be at least 1".into()))
    }
    /// N, the number of faces.
    pub fn get(self) -> usize {
        self.0.get()
    }
    /// 9N.
    pub fn tokens(self) -> usize {
        self.0.get() * TOKENS_PER_FACE
    }
}

/// Where token `i` sits: face `i/9`, vertex `(i/3) mod 3` within the face, coordinate `i mod 3` (0 = z).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TokenPos {
    /// The face, `i / 9`.
    pub face: u32,
    /// The corner within the face, 0–2.
    pub vertex: u8,
    /// The coordinate within the corner: 0 = z, 1 = y, 2 = x.
    pub coord: u8,
}

impl TokenPos {
    /// The position of token `i`.
    #[inline]
    pub fn of(i: usize) -> TokenPos {
        TokenPos { face: (i / 9) as u32, vertex: ((i / 3) % 3) as u8, coord: (i % 3) as u8 }
    }
}

/// A sequence of token ids whose length is a multiple of 9.
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash)]
pub struct TokenSeq(Vec<u32>);

impl TokenSeq {
    /// Wrap ids; errors unless the length is a multiple of 9.
    pub fn new(tokens: Vec<u32>) -> Result<TokenSeq> {
        if !tokens.len().is_multiple_of(TOKENS_PER_FACE) {
            return Err(MeshError::Invalid(format!(
                "a token sequence must be a whole number of faces (a multiple of 9 tokens), got {} tokens",
                tokens.len()
            )));
        }
        Ok(TokenSeq(tokens))
    }
    /// `n` faces of one repeated token (e.g. all `[MASK]`, the start of sampling).
    pub fn filled(n: FaceCount, id: u32) -> TokenSeq {
        TokenSeq(vec![id; n.tokens()])
    }
    /// The ids.
    pub fn as_slice(&self) -> &[u32] {
        &self.0
    }
    /// Mutable access to ids; the length cannot change.
    pub fn as_mut_slice(&mut self) -> &mut [u32] {
        &mut self.0
    }
    /// The ids, consuming the sequence.
    pub fn into_vec(self) -> Vec<u32> {
        self.0
    }
    /// The number of tokens, 9N.
    pub fn len(&self) -> usize {
        self.0.len()
    }
    /// Whether there are no tokens.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
    /// N, the number of faces.
    pub fn num_faces(&self) -> usize {
        self.0.len() / TOKENS_PER_FACE
    }
    /// The faces, 9 ids each.
    pub fn faces(&self) -> impl ExactSizeIterator<Item = &[u32; 9]> + '_ {
        self.0.chunks_exact(TOKENS_PER_FACE).map(|c| c.try_into().expect("chunks of 9"))
    }
    /// The position of every token.
    pub fn positions(&self) -> impl ExactSizeIterator<Item = TokenPos> {
        (0..self.0.len()).map(TokenPos::of)
    }
    /// Shared-vertex groups (method.md §1.8): corners with the same (z, y, x) are one vertex.
    pub fn shared_vertex_groups(&self) -> SharedVertexGroups {
        SharedVertexGroups::of(&self.0)
    }
}

/// For every vertex used by ≥ 2 face corners, the token offsets (multiples of 3) of its corners.
///
/// Stored flat: group `g` is `offsets[starts[g]..starts[g + 1]]`. Corners containing a non-coordinate
/// id are never grouped; the caller passes only GT sequences, where every corner is a coordinate.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SharedVertexGroups {
    offsets: Vec<u32>,
    starts: Vec<u32>,
}

impl SharedVertexGroups {
    fn of(tokens: &[u32]) -> SharedVertexGroups {
        let mut by_vertex: HashMap<[u32; 3], Vec<u32>> = HashMap::new();
        let mut order = Vec::new();
        for (c, corner) in tokens.chunks_exact(3).enumerate() {
            let key = [corner[0], corner[1], corner[2]];
            let e = by_vertex.entry(key).or_default();
            if e.is_empty() {
                order.push(key);
            }
            e.push((c * 3) as u32);
        }
        let mut g = SharedVertexGroups { offsets: Vec::new(), starts: vec![0] };
        for key in order {
            let members = &by_vertex[&key];
            if members.len() >= 2 {
                g.offsets.extend_from_slice(members);
                g.starts.push(g.offsets.len() as u32);
            }
        }
        g
    }
    /// The number of groups.
    pub fn len(&self) -> usize {
        self.starts.len() - 1
    }
    /// Whether there are no groups.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Token offsets of group `g`'s corners.
    pub fn group(&self, g: usize) -> &[u32] {
        &self.offsets[self.starts[g] as usize..self.starts[g + 1] as usize]
    }
    /// Every group's token offsets, in order.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = &[u32]> + '_ {
        (0..self.len()).map(|g| self.group(g))
    }
    /// The flat arrays: all member offsets, and the start of each group (`len() + 1` entries).
    pub fn as_flat(&self) -> (&[u32], &[u32]) {
        (&self.offsets, &self.starts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn whole_faces_only() {
        assert!(TokenSeq::new(vec![0; 8]).is_err());
        assert_eq!(TokenSeq::new(vec![0; 18]).unwrap().num_faces(), 2);
        assert!(FaceCount::new(0).is_err());
        assert_eq!(TokenSeq::filled(FaceCount::new(3).unwrap(), 7).len(), 27);
    }

    #[test]
    fn positions() {
        assert_eq!(TokenPos::of(0), TokenPos { face: 0, vertex: 0, coord: 0 });
        assert_eq!(TokenPos::of(5), TokenPos { face: 0, vertex: 1, coord: 2 });
        assert_eq!(TokenPos::of(22), TokenPos { face: 2, vertex: 1, coord: 1 });
    }

    #[test]
    fn groups() {
        // Two faces sharing the edge (A, B): A = (0,0,0), B = (0,0,1), C = (0,1,0), D = (1,1,1).
        let (a, b, c, d) = ([0, 0, 0], [0, 0, 1], [0, 1, 0], [1, 1, 1]);
        let toks: Vec<u32> = [a, b, c, a, d, b].concat();
        let g = TokenSeq::new(toks).unwrap().shared_vertex_groups();
        assert_eq!(g.len(), 2);
        assert_eq!(g.group(0), &[0, 9]); // A
        assert_eq!(g.group(1), &[3, 15]); // B
    }
}

//! The face grammar over a whole sequence, one token at a time: which bins the next token may take so
//! that every finished face obeys [`FaceGrammar`] and the rules between faces that the tokenizer's
//! own output also obeys (method.md §1):
//! - faces in sorted order, strictly: each face's 9 tokens come after the previous face's in
//!   lexicographic order (the (z, y, x) vertex order makes that the tokenizer's face sort), so no
//!   face repeats;
//! - no two faces on the same three vertices (a face and its reverse);
//! - at most two faces per edge.
//!
//! A left-to-right decoder (the AR baseline) masks the other bins of each step's logits. The rules
//! are checked as soon as the tokens they need are known: the order and the first-vertex rule on
//! every token, the second vertex's distance and edge on its last token, the rest on the face's last
//! token. A prefix can still reach a dead end (every bin of a later token ruled out, e.g. a first
//! vertex at the top of the grid): [`SequenceGrammar::allowed`] then allows nothing, and the
//! decoder restarts the face ([`SequenceGrammar::restart_face`]).

use std::collections::{HashMap, HashSet};

use super::grammar::{collinear, FaceGrammar};
use super::seq::TOKENS_PER_FACE;

/// A vertex as its (z, y, x) bins.
type Vertex = [u32; 3];

/// The state of a sequence being written left to right: its finished faces and the current face's
/// tokens.
#[derive(Clone, Debug)]
pub struct SequenceGrammar {
    face: FaceGrammar,
    bins: u32,
    /// The last finished face's tokens.
    previous: Option<[u32; TOKENS_PER_FACE]>,
    /// The current face's tokens so far (fewer than 9).
    current: Vec<u32>,
    /// Faces on each undirected edge (the smaller vertex first).
    edges: HashMap<(Vertex, Vertex), u8>,
    /// The vertex sets of the finished faces (sorted).
    sets: HashSet<[Vertex; 3]>,
    faces: usize,
}

/// An undirected edge key.
fn edge(a: Vertex, b: Vertex) -> (Vertex, Vertex) {
    if a < b {
        (a, b)
    } else {
        (b, a)
    }
}

impl SequenceGrammar {
    /// An empty sequence over `bins` coordinate bins, with `face`'s per-face rules.
    pub fn new(face: FaceGrammar, bins: u32) -> SequenceGrammar {
        SequenceGrammar {
            face,
            bins,
            previous: None,
            current: Vec::with_capacity(TOKENS_PER_FACE),
            edges: HashMap::new(),
            sets: HashSet::new(),
            faces: 0,
        }
    }

    /// Finished faces.
    pub fn faces(&self) -> usize {
        self.faces
    }

    /// Tokens of the current, unfinished face.
    pub fn face_tokens(&self) -> usize {
        self.current.len()
    }

    /// Faces on the edge between two vertices.
    fn edge_faces(&self, a: Vertex, b: Vertex) -> u8 {
        self.edges.get(&edge(a, b)).copied().unwrap_or(0)
    }

    /// Corner `k`'s vertex of the current face (complete for `k` < the current corner).
    fn vertex(&self, k: usize) -> Vertex {
        [self.current[3 * k], self.current[3 * k + 1], self.current[3 * k + 2]]
    }

    /// Whether the next token may be `bin`.
    pub fn allows(&self, bin: u32) -> bool {
        if bin >= self.bins {
            return false;
        }
        let i = self.current.len();
        let (k, c) = (i / 3, i % 3);
        // Sorted, strictly: while the face so far equals the previous face's start, the token may
        // not be smaller, and the last one must be larger.
        if let Some(prev) = &self.previous {
            if self.current[..] == prev[..i] && (bin < prev[i] || (i == TOKENS_PER_FACE - 1 && bin == prev[i])) {
                return false;
            }
        }
        // The first vertex is the smallest: corners 1 and 2 come after it.
        if k > 0 {
            let v0 = &self.current[..3];
            let start = 3 * k;
            if self.current[start..] == v0[..c] && (bin < v0[c] || (c == 2 && bin == v0[c])) {
                return false;
            }
        }
        if c < 2 {
            return true;
        }
        let mut v = [0; 3];
        v[..2].copy_from_slice(&self.current[3 * k..]);
        v[2] = bin;
        let apart = |p: Vertex, q: Vertex| (0..3).any(|j| p[j].abs_diff(q[j]) > self.face.weld);
        match k {
            0 => true,
            1 => apart(self.vertex(0), v) && self.edge_faces(self.vertex(0), v) < 2,
            _ => {
                let (a, b) = (self.vertex(0), self.vertex(1));
                let mut set = [a, b, v];
                set.sort_unstable();
                apart(a, v)
                    && apart(b, v)
                    && !collinear(a, b, v)
                    && self.edge_faces(b, v) < 2
                    && self.edge_faces(v, a) < 2
                    && !self.sets.contains(&set)
            }
        }
    }

    /// Fill `out[b]` (for b < bins) with whether the next token may be `b`; returns how many may.
    pub fn allowed(&self, out: &mut [bool]) -> usize {
        let mut n = 0;
        for (b, o) in out.iter_mut().enumerate().take(self.bins as usize) {
            *o = self.allows(b as u32);
            n += *o as usize;
        }
        n
    }

    /// Append a token the grammar allows; `false` (and no change) for one it does not.
    pub fn push(&mut self, bin: u32) -> bool {
        if !self.allows(bin) {
            return false;
        }
        self.current.push(bin);
        if self.current.len() == TOKENS_PER_FACE {
            let (a, b, c) = (self.vertex(0), self.vertex(1), self.vertex(2));
            for e in [edge(a, b), edge(b, c), edge(c, a)] {
                *self.edges.entry(e).or_insert(0) += 1;
            }
            let mut set = [a, b, c];
            set.sort_unstable();
            self.sets.insert(set);
            let mut face = [0; TOKENS_PER_FACE];
            face.copy_from_slice(&self.current);
            self.previous = Some(face);
            self.current.clear();
            self.faces += 1;
        }
        true
    }

    /// Drop the current face's tokens (the finished faces stay).
    pub fn restart_face(&mut self) {
        self.current.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tokenizer::{tokenize, TokenizerOptions, UpAxis, Vocab};
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};

    /// Every face rule, checked on a whole finished sequence.
    fn valid(tokens: &[u32], face: FaceGrammar) -> Result<(), String> {
        let faces: Vec<&[u32]> = tokens.chunks_exact(TOKENS_PER_FACE).collect();
        let mut edges: HashMap<(Vertex, Vertex), u32> = HashMap::new();
        let mut sets = HashSet::new();
        for (f, t) in faces.iter().enumerate() {
            if !face.accepts(t) {
                return Err(format!("face {f} {t:?} breaks the face grammar"));
            }
            if f > 0 && faces[f - 1] >= *t {
                return Err(format!("face {f} is not after face {}", f - 1));
            }
            let v = |k: usize| [t[3 * k], t[3 * k + 1], t[3 * k + 2]];
            let mut set = [v(0), v(1), v(2)];
            set.sort_unstable();
            if !sets.insert(set) {
                return Err(format!("face {f} repeats a vertex set"));
            }
            for (a, b) in [(v(0), v(1)), (v(1), v(2)), (v(2), v(0))] {
                let n = edges.entry(edge(a, b)).or_insert(0);
                *n += 1;
                if *n > 2 {
                    return Err(format!("face {f} gives an edge a third face"));
                }
            }
        }
        Ok(())
    }

    /// Write up to `faces` faces by drawing each token uniformly among the allowed bins (or, with
    /// `low`, among the three smallest), restarting a face at a dead end and stopping after 50
    /// restarts of one face (the sorted order can leave no room: a face at the grid's end).
    fn draw(bins: u32, weld: u32, faces: usize, seed: u64, low: bool) -> Vec<u32> {
        let mut g = SequenceGrammar::new(FaceGrammar::new(weld), bins);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut out = vec![false; bins as usize];
        let mut tokens = Vec::new();
        let mut restarts = 0;
        while g.faces() < faces && restarts < 50 {
            let n = g.allowed(&mut out);
            if n == 0 {
                tokens.truncate(g.faces() * TOKENS_PER_FACE);
                g.restart_face();
                restarts += 1;
                continue;
            }
            let pick = rng.random_range(0..if low { n.min(3) } else { n });
            let bin = out.iter().enumerate().filter(|(_, &o)| o).nth(pick).unwrap().0 as u32;
            let finished = g.faces();
            assert!(g.push(bin));
            tokens.push(bin);
            if g.faces() > finished {
                restarts = 0;
            }
        }
        tokens.truncate(g.faces() * TOKENS_PER_FACE);
        tokens
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
        /// Whatever the grammar allows ends as a valid sequence, also when the draws crowd the faces
        /// into the grid's start (where the edge and vertex-set rules bite).
        #[test]
        fn what_it_allows_is_valid(bins in 4u32..24, weld in 0u32..2, seed in 0u64..1_000, low: bool) {
            let tokens = draw(bins, weld, 40, seed, low);
            prop_assert!(tokens.len() >= TOKENS_PER_FACE, "not even one face");
            if let Err(e) = valid(&tokens, FaceGrammar::new(weld)) {
                prop_assert!(false, "{}", e);
            }
        }
    }

    /// On a 64-bin grid there is room: 200 faces drawn from the allowed bins, whatever the seed.
    #[test]
    fn two_hundred_faces_fit_on_the_grid() {
        for seed in 0..4 {
            let tokens = draw(64, 2, 200, seed, true);
            assert_eq!(tokens.len(), 200 * TOKENS_PER_FACE, "seed {seed}");
            valid(&tokens, FaceGrammar::new(2)).unwrap();
        }
    }

    /// The tokenizer's own sequences are allowed token by token wherever they obey the rules (all
    /// but the faces that quantisation made collinear, and meshes with an edge on three faces).
    #[test]
    fn the_tokenizers_own_sequences_are_allowed() {
        let mut checked = 0;
        for seed in 0..60 {
            let mesh = crate::shapes::procedural(seed, &Default::default()).mesh;
            let vocab = Vocab::new(64).unwrap();
            let t = tokenize(&mesh, &TokenizerOptions { vocab, up: UpAxis::Z, normalize: true }).unwrap();
            let tokens = t.tokens.as_slice();
            if valid(tokens, FaceGrammar::new(0)).is_err() {
                continue;
            }
            let mut g = SequenceGrammar::new(FaceGrammar::new(0), 64);
            for (i, &tok) in tokens.iter().enumerate() {
                assert!(g.push(tok), "shape {seed}: token {i} ({tok}) refused");
            }
            assert_eq!(g.faces(), tokens.len() / TOKENS_PER_FACE);
            checked += 1;
        }
        assert!(checked >= 40, "only {checked} of 60 procedural shapes obey every rule");
    }

    #[test]
    fn each_rule_refuses_its_case() {
        let face = FaceGrammar::new(0);
        let mut g = SequenceGrammar::new(face, 8);
        let push = |g: &mut SequenceGrammar, tokens: &[u32]| tokens.iter().for_each(|&t| assert!(g.push(t), "{t}"));
        // v0 = (1, 1, 1): corner 1 may not start below it, nor end equal to it.
        push(&mut g, &[1, 1, 1]);
        assert!(!g.allows(0) && g.allows(1) && g.allows(7));
        push(&mut g, &[1, 1]);
        assert!(!g.allows(0) && !g.allows(1) && g.allows(2), "v1 must come after v0");
        assert!(!g.allows(8), "out of the grid");
        assert!(!g.push(0) && g.face_tokens() == 5, "a refused token changes nothing");
        push(&mut g, &[2, 1, 1]);
        // v2 = (1, 1, x): x = 2 is v1, every other x is collinear with v0 and v1: a dead end.
        let mut out = [false; 8];
        assert_eq!(g.allowed(&mut out), 0);
        g.restart_face();
        assert_eq!((g.faces(), g.face_tokens()), (0, 0));
        push(&mut g, &[1, 1, 1, 1, 1, 2, 2, 2, 4]);
        assert_eq!((g.faces(), g.face_tokens()), (1, 0));
        // The next face may not come before the first, nor repeat it.
        assert!(!g.allows(0) && g.allows(1));
        push(&mut g, &[1, 1, 1, 1, 1, 2, 2, 2]);
        assert!(!g.allows(3) && !g.allows(4) && g.allows(5), "sorted, strictly");
        // The first face's reverse comes later in the order, but on the same vertex set: refused.
        let mut r = SequenceGrammar::new(face, 8);
        push(&mut r, &[1, 1, 1, 1, 1, 2, 2, 2, 4, 1, 1, 1, 2, 2, 4, 1, 1]);
        assert!(!r.allows(2) && r.allows(3), "the same vertices again");
    }

    #[test]
    fn an_edge_takes_two_faces_at_most() {
        let mut g = SequenceGrammar::new(FaceGrammar::new(0), 8);
        // Two faces on the edge (0,0,0)–(0,0,1); a third is refused on its second vertex.
        for t in [0, 0, 0, 0, 0, 1, 0, 1, 0, 0, 0, 0, 0, 0, 1, 1, 0, 0] {
            assert!(g.push(t));
        }
        assert_eq!(g.faces(), 2);
        for t in [0, 0, 0, 0, 0] {
            assert!(g.push(t));
        }
        assert!(!g.allows(1), "the edge has two faces");
        assert!(g.allows(2));
        // The weld radius keeps the second vertex more than `weld` bins from the first.
        let mut w = SequenceGrammar::new(FaceGrammar::new(1), 8);
        for t in [0, 0, 0, 0, 0] {
            assert!(w.push(t));
        }
        assert!(!w.allows(1) && w.allows(2));
    }
}

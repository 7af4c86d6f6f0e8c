//! The face grammar: the rules that every face of the tokenizer's own output obeys (method.md §1),
//! as a checker, and the most likely face that obeys them given per-token log-probabilities, so a
//! sampler can commit whole faces that survive decoding instead of tokens one by one.
//!
//! Within a face of 9 tokens (three vertices, each z, y, x bins):
//! - the first vertex is the smallest in (z, y, x) order: v0 < v1 and v0 < v2 (faces are rotated
//!   so; v1 and v2 keep the winding);
//! - the three vertices are pairwise more than `weld` bins apart in some coordinate (the welding
//!   detokenizer merges vertices within `weld` bins; with `weld` = 0: distinct);
//! - they are not collinear on the grid (the face has area).
//!
//! Rules between faces (sorted order, no repeated face, at most two faces per edge) are not
//! checked here.

use super::seq::TOKENS_PER_FACE;

/// A vertex as its (z, y, x) bins.
type Vertex = [u32; 3];

/// The per-face rules, for a given weld radius.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaceGrammar {
    /// Vertices within this many bins (in every coordinate) count as one.
    pub weld: u32,
}

/// Coordinate candidates kept per token when searching for a valid face.
const PER_TOKEN: usize = 4;
/// Vertex candidates kept per corner (of the PER_TOKEN³ combinations).
const PER_CORNER: usize = 12;

impl FaceGrammar {
    /// Rules for a detokenizer that welds within `weld` bins.
    pub fn new(weld: u32) -> FaceGrammar {
        FaceGrammar { weld }
    }

    /// Whether the 9 tokens of `face` form a face the grammar accepts.
    pub fn accepts(&self, face: &[u32]) -> bool {
        if face.len() != TOKENS_PER_FACE {
            return false;
        }
        let v = |k: usize| -> Vertex { [face[3 * k], face[3 * k + 1], face[3 * k + 2]] };
        self.accepts_vertices(v(0), v(1), v(2))
    }

    fn accepts_vertices(&self, a: Vertex, b: Vertex, c: Vertex) -> bool {
        let apart = |p: Vertex, q: Vertex| (0..3).any(|i| p[i].abs_diff(q[i]) > self.weld);
        a < b && a < c && apart(a, b) && apart(a, c) && apart(b, c) && !collinear(a, b, c)
    }

    /// The accepted face with the largest total log-probability, searched over the `PER_TOKEN`
    /// most likely bins of each token and the `PER_CORNER` most likely vertices they make per
    /// corner; `None` if no combination there is accepted. `logp` holds the 9 tokens' rows of
    /// log-probabilities (each over the V bins), in token order.
    pub fn best_face(&self, logp: &[&[f32]]) -> Option<([u32; TOKENS_PER_FACE], f32)> {
        self.best_face_where(logp, |_| true)
    }

    /// [`FaceGrammar::best_face`] among the faces that `also` accepts too (e.g. the edge rule's).
    pub fn best_face_where(
        &self,
        logp: &[&[f32]],
        also: impl Fn(&[u32; TOKENS_PER_FACE]) -> bool,
    ) -> Option<([u32; TOKENS_PER_FACE], f32)> {
        if logp.len() != TOKENS_PER_FACE {
            return None;
        }
        let corners: Vec<Vec<(f32, Vertex)>> = (0..3).map(|k| corner_candidates(&logp[3 * k..3 * k + 3])).collect();
        let mut best: Option<([u32; TOKENS_PER_FACE], f32)> = None;
        for &(sa, a) in &corners[0] {
            for &(sb, b) in &corners[1] {
                if best.is_some_and(|(_, s)| sa + sb + corners[2][0].0 <= s) {
                    break; // candidates are sorted: nothing later beats it
                }
                for &(sc, c) in &corners[2] {
                    let score = sa + sb + sc;
                    if best.is_some_and(|(_, s)| score <= s) {
                        break;
                    }
                    let face = [a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2]];
                    if self.accepts_vertices(a, b, c) && also(&face) {
                        best = Some((face, score));
                    }
                }
            }
        }
        best
    }
}

/// Whether three grid points lie on one line (zero cross product, exact in integers).
pub fn collinear(a: Vertex, b: Vertex, c: Vertex) -> bool {
    let d = |p: Vertex, q: Vertex| [0, 1, 2].map(|i| q[i] as i64 - p[i] as i64);
    let (u, w) = (d(a, b), d(a, c));
    u[1] * w[2] - u[2] * w[1] == 0 && u[2] * w[0] - u[0] * w[2] == 0 && u[0] * w[1] - u[1] * w[0] == 0
}

/// The `PER_CORNER` most likely vertices of one corner from its three tokens' rows, best first.
fn corner_candidates(rows: &[&[f32]]) -> Vec<(f32, Vertex)> {
    let top: Vec<Vec<(f32, u32)>> = rows.iter().map(|r| top_k(r, PER_TOKEN)).collect();
    let mut out = Vec::with_capacity(PER_TOKEN.pow(3));
    for &(s0, z) in &top[0] {
        for &(s1, y) in &top[1] {
            for &(s2, x) in &top[2] {
                out.push((s0 + s1 + s2, [z, y, x]));
            }
        }
    }
    out.sort_by(|p, q| q.0.total_cmp(&p.0).then(p.1.cmp(&q.1)));
    out.truncate(PER_CORNER);
    out
}

/// The `k` largest entries of `row` with their indices, largest first (ties: lower index first).
fn top_k(row: &[f32], k: usize) -> Vec<(f32, u32)> {
    let mut v: Vec<(f32, u32)> = row.iter().enumerate().map(|(i, &s)| (s, i as u32)).collect();
    v.sort_by(|p, q| q.0.total_cmp(&p.0).then(p.1.cmp(&q.1)));
    v.truncate(k);
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tokenizer::{tokenize, TokenizerOptions, UpAxis, Vocab};

    /// The tokenizer's own faces are accepted, except the ones that quantisation made collinear
    /// (kept by the tokenizer, but with no area at this V), which are few.
    #[test]
    fn the_tokenizers_own_faces_are_accepted_unless_collinear() {
        let (mut faces, mut collinear_faces) = (0, 0);
        for seed in 0..40 {
            let mesh = crate::shapes::procedural(seed, &Default::default()).mesh;
            let vocab = Vocab::new(64).unwrap();
            let t = tokenize(&mesh, &TokenizerOptions { vocab, up: UpAxis::Z, normalize: true }).unwrap();
            for face in t.tokens.as_slice().chunks_exact(TOKENS_PER_FACE) {
                faces += 1;
                if !FaceGrammar::new(0).accepts(face) {
                    let v = |k: usize| [face[3 * k], face[3 * k + 1], face[3 * k + 2]];
                    assert!(collinear(v(0), v(1), v(2)), "seed {seed}: {face:?}");
                    collinear_faces += 1;
                }
            }
        }
        assert!(collinear_faces * 20 < faces, "{collinear_faces} of {faces} collinear");
    }

    #[test]
    fn broken_faces_are_refused() {
        let g = FaceGrammar::new(0);
        assert!(g.accepts(&[0, 0, 0, 1, 0, 0, 0, 1, 0]));
        assert!(!g.accepts(&[1, 0, 0, 0, 0, 0, 0, 1, 0]), "v0 not the smallest");
        assert!(!g.accepts(&[0, 0, 0, 1, 0, 0, 1, 0, 0]), "repeated vertex");
        assert!(!g.accepts(&[0, 0, 0, 1, 1, 1, 2, 2, 2]), "collinear");
        assert!(!g.accepts(&[0, 0, 0, 1, 0, 0]), "not 9 tokens");
        assert!(!FaceGrammar::new(1).accepts(&[0, 0, 0, 1, 0, 0, 0, 1, 0]), "welded together");
        assert!(FaceGrammar::new(1).accepts(&[0, 0, 0, 2, 0, 0, 0, 2, 0]));
    }

    #[test]
    fn best_face_keeps_a_valid_argmax_and_repairs_an_invalid_one() {
        let v = 8;
        let rows_for = |face: [u32; 9], runner_up: [u32; 9]| -> Vec<Vec<f32>> {
            (0..9)
                .map(|i| {
                    let mut r = vec![-10.0f32; v];
                    r[runner_up[i] as usize] = -1.0;
                    r[face[i] as usize] = -0.1;
                    r
                })
                .collect()
        };
        let g = FaceGrammar::new(0);
        let good = [0, 0, 0, 1, 0, 0, 0, 1, 0];
        let rows = rows_for(good, [3; 9]);
        let refs: Vec<&[f32]> = rows.iter().map(|r| r.as_slice()).collect();
        assert_eq!(g.best_face(&refs).unwrap().0, good);
        // The argmax repeats a vertex: the answer is the best accepted face, checked against every
        // combination of each token's two likeliest bins.
        let bad = [0, 0, 0, 1, 0, 0, 1, 0, 0];
        let second = [2, 2, 2, 2, 2, 2, 0, 1, 0];
        let rows = rows_for(bad, second);
        let refs: Vec<&[f32]> = rows.iter().map(|r| r.as_slice()).collect();
        let (face, score) = g.best_face(&refs).unwrap();
        assert!(g.accepts(&face), "{face:?}");
        let mut brute = f32::NEG_INFINITY;
        for bits in 0..(1u32 << 9) {
            let f: [u32; 9] = std::array::from_fn(|i| if bits >> i & 1 == 1 { second[i] } else { bad[i] });
            if g.accepts(&f) {
                brute = brute.max((0..9).map(|i| rows[i][f[i] as usize]).sum());
            }
        }
        assert!((score - brute).abs() < 1e-6, "{score} vs the best of all: {brute}");
    }
}

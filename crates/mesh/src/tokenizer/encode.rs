//! Mesh → tokens (method.md §1): normalise → quantise → clean on the grid → sort → emit.

use std::collections::{HashMap, HashSet};

use crate::error::{MeshError, Result};
use crate::geom::{self, Aabb, V3};
use crate::mesh::Mesh;

use super::frame::{Frame, Normalization, UpAxis};
use super::seq::TokenSeq;
use super::vocab::{Rounding, Vocab};

/// How to tokenize.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TokenizerOptions {
    /// The vocabulary (bins per axis).
    pub vocab: Vocab,
    /// Which input axis points up.
    pub up: UpAxis,
    /// `false`: the mesh is already in the unit frame [−0.5, 0.5]³ (as detokenize writes it).
    pub normalize: bool,
}

impl TokenizerOptions {
    /// Options for `vocab`: y up, normalised.
    pub fn new(vocab: Vocab) -> TokenizerOptions {
        TokenizerOptions { vocab, up: UpAxis::Y, normalize: true }
    }
}

/// What cleaning on the grid removed (method.md §1.4).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct CleanReport {
    /// Vertices that fell into an occupied grid cell and were merged into it.
    pub merged_vertices: usize,
    /// Faces with a repeated vertex after merging (with [`Convention::Released`], every face of zero
    /// area on the grid: also collinear ones).
    pub degenerate_faces: usize,
    /// Faces with the same vertex set as an earlier face (in sorted order for [`Convention::Tssr`], in
    /// input order for [`Convention::Released`]).
    pub duplicate_faces: usize,
    /// Input vertices that no face used.
    pub unreferenced_vertices: usize,
}

/// The result of tokenizing a mesh.
#[derive(Clone, Debug)]
pub struct Tokenized {
    /// The tokens, 9 per face.
    pub tokens: TokenSeq,
    /// Input ↔ unit frame (to map outputs back).
    pub frame: Frame,
    /// Sorted quantised vertices `[x, y, z]`.
    pub vertices: Vec<[u32; 3]>,
    /// Sorted, rotated faces into `vertices`.
    pub faces: Vec<[u32; 3]>,
    /// What cleaning removed.
    pub report: CleanReport,
}

impl Tokenized {
    /// The clean quantised mesh in the unit frame (bin centres), z up.
    pub fn unit_mesh(&self, vocab: Vocab) -> Mesh {
        let vertices = self.vertices.iter().map(|q| q.map(|c| vocab.dequantize(c) as f32)).collect();
        Mesh::new(vertices, self.faces.clone()).expect("dequantised bins are finite and faces index sorted vertices")
    }
}

/// Which tokenizer's rules to follow at the steps where ours and the authors' released one differ.
///
/// The pipeline is shared (normalise → quantise → merge → clean → sort → emit); the convention picks
/// the rule at five points:
///
/// | step | [`Convention::Tssr`] (method.md §1) | [`Convention::Released`] (official-format.md §5) |
/// |---|---|---|
/// | bounding box (step 2) | vertices used by a face | every vertex |
/// | normalise (step 2) | (v − c)·(1/s) | ((v − c)/s·2)·0.5, in that order |
/// | rounding (step 3) | half away from zero | half to even (numpy) |
/// | degenerate face (step 4b) | a repeated vertex | zero cross product on the grid (also collinear) |
/// | duplicate faces (step 4c) | the first in sorted order is kept | the first in input order is kept |
///
/// Merging (only referenced vertices, first occurrence first), the (z, y, x) vertex sort, the
/// min-first rotation and the face sort are the same in both.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Convention {
    /// Ours: the tokenizer the tssr models are trained with.
    #[default]
    Tssr,
    /// The authors' released `MeshTokenizer` (`mesh_features.py` path), bit for bit.
    Released,
}

impl Convention {
    /// The tie rule of quantisation.
    pub fn rounding(self) -> Rounding {
        match self {
            Convention::Tssr => Rounding::HalfAwayFromZero,
            Convention::Released => Rounding::HalfToEven,
        }
    }

    /// The frame that normalises `vertices` / `faces` read with up axis `up` (step 2's box: see the
    /// table on [`Convention`]; the released one rotates with [`UpAxis::to_internal_matmul`]).
    pub fn fit_frame(self, vertices: &[V3], faces: &[[u32; 3]], up: UpAxis) -> Result<Frame> {
        match self {
            Convention::Tssr => {
                let b = Aabb::from_points(faces.iter().flatten().map(|&i| up.to_internal(vertices[i as usize])));
                Ok(Frame { up, normalization: Some(Normalization::of_box(&b)?) })
            }
            Convention::Released => {
                let b = Aabb::from_points(vertices.iter().map(|&v| up.to_internal_matmul(v)));
                Ok(Frame { up, normalization: Some(Normalization::of_box(&b)?) })
            }
        }
    }

    /// The grid cell `[x, y, z]` of the input point `v` (official-format.md §5 steps 1–3 for
    /// [`Convention::Released`], method.md §1.1–1.3 for [`Convention::Tssr`]).
    #[inline]
    pub fn quantize(self, frame: &Frame, vocab: Vocab, v: V3) -> [u32; 3] {
        let u = match (self, &frame.normalization) {
            (Convention::Released, Some(n)) => n.apply_signed(frame.up.to_internal_matmul(v)).map(|c| c * 0.5),
            (Convention::Released, None) => frame.up.to_internal_matmul(v),
            _ => frame.to_unit(v),
        };
        let rounding = self.rounding();
        u.map(|c| vocab.quantize_with(c, rounding))
    }

    /// Whether the face of grid vertices `[a, b, c]` is dropped as degenerate (step 4b).
    #[inline]
    fn is_degenerate(self, vertices: &[[u32; 3]], [a, b, c]: [u32; 3]) -> bool {
        if a == b || b == c || a == c {
            return true;
        }
        match self {
            Convention::Tssr => false,
            Convention::Released => {
                // Integer coordinates below 2^16: the cross product is exact in i64.
                let p = |i: u32| vertices[i as usize].map(i64::from);
                let (pa, pb, pc) = (p(a), p(b), p(c));
                let e1 = [pb[0] - pa[0], pb[1] - pa[1], pb[2] - pa[2]];
                let e2 = [pc[0] - pa[0], pc[1] - pa[1], pc[2] - pa[2]];
                e1[1] * e2[2] == e1[2] * e2[1] && e1[2] * e2[0] == e1[0] * e2[2] && e1[0] * e2[1] == e1[1] * e2[0]
            }
        }
    }
}

/// Tokenize `mesh` the tssr way ([`Convention::Tssr`]). Errors only when normalisation is impossible
/// (a mesh with no extent).
pub fn tokenize(mesh: &Mesh, opts: &TokenizerOptions) -> Result<Tokenized> {
    // §1.1–1.2: up axis and normalisation.
    let frame = if opts.normalize { Frame::fit(mesh, opts.up)? } else { Frame::unnormalized(opts.up) };
    Ok(tokenize_in(mesh, frame, opts.vocab))
}

/// Tokenize `mesh` the tssr way in a given `frame` (for a part of a mesh in the whole mesh's frame, as
/// an edit's kept faces are): quantise, merge, clean, sort, emit. Never fails: out-of-box vertices
/// clamp to the grid's edge.
pub fn tokenize_in(mesh: &Mesh, frame: Frame, vocab: Vocab) -> Tokenized {
    let vertices = mesh.vertices();
    tokenize_in_frame(vertices.len(), |i| geom::to64(vertices[i]), mesh.faces(), frame, vocab, Convention::Tssr)
}

/// Tokenize a mesh given as float64 vertices and faces under `convention`.
///
/// With [`Convention::Tssr`] this is [`tokenize`] (on f64 input); with [`Convention::Released`] it is
/// official-format.md §5 steps 1–5, and `tokens` are the 9F face tokens of step 6 (without BOS/EOS:
/// see [`super::released::ReleasedTokenizer::encode`]). Errors on a non-finite coordinate, a face
/// index out of range, or a mesh with no extent.
pub fn tokenize_with(
    vertices: &[V3],
    faces: &[[u32; 3]],
    opts: &TokenizerOptions,
    convention: Convention,
) -> Result<Tokenized> {
    if let Some((index, v)) = vertices.iter().enumerate().find(|(_, v)| !v.iter().all(|c| c.is_finite())) {
        return Err(MeshError::NonFinite { index, value: geom::to32(*v) });
    }
    for (face, f) in faces.iter().enumerate() {
        if let Some(&i) = f.iter().find(|&&i| i as usize >= vertices.len()) {
            return Err(MeshError::IndexOutOfRange { face, index: i as u64, vertices: vertices.len() });
        }
    }
    let frame =
        if opts.normalize { convention.fit_frame(vertices, faces, opts.up)? } else { Frame::unnormalized(opts.up) };
    Ok(tokenize_in_frame(vertices.len(), |i| vertices[i], faces, frame, opts.vocab, convention))
}

/// The shared pipeline: quantise in `frame`, merge, clean, sort, emit. Face indices are in range.
fn tokenize_in_frame(
    num_vertices: usize,
    vertex: impl Fn(usize) -> V3,
    input_faces: &[[u32; 3]],
    frame: Frame,
    vocab: Vocab,
    convention: Convention,
) -> Tokenized {
    // §1.3: quantise, and §1.4: merge vertices with equal q (only referenced ones, first occurrence first).
    let mut cell_of: HashMap<[u32; 3], u32> = HashMap::with_capacity(num_vertices);
    let mut cells: Vec<[u32; 3]> = Vec::with_capacity(num_vertices);
    let mut referenced = vec![false; num_vertices];
    let mut remap = vec![u32::MAX; num_vertices];
    let mut report = CleanReport::default();
    for f in input_faces {
        for &i in f {
            referenced[i as usize] = true;
        }
    }
    for (i, &is_referenced) in referenced.iter().enumerate() {
        if !is_referenced {
            report.unreferenced_vertices += 1;
            continue;
        }
        let q = convention.quantize(&frame, vocab, vertex(i));
        let next = cells.len() as u32;
        let id = *cell_of.entry(q).or_insert(next);
        if id == next {
            cells.push(q);
        } else {
            report.merged_vertices += 1;
        }
        remap[i] = id;
    }

    // §1.5: sort vertices by (z, y, x).
    let mut order: Vec<u32> = (0..cells.len() as u32).collect();
    order.sort_unstable_by_key(|&c| {
        let [x, y, z] = cells[c as usize];
        (z, y, x)
    });
    let mut rank = vec![0u32; cells.len()];
    for (r, &c) in order.iter().enumerate() {
        rank[c as usize] = r as u32;
    }
    let mut vertices: Vec<[u32; 3]> = order.iter().map(|&c| cells[c as usize]).collect();

    // Re-index; drop degenerate faces (§1.4); rotate so the smallest index is first (orientation kept).
    let mut faces: Vec<[u32; 3]> = Vec::with_capacity(input_faces.len());
    for f in input_faces {
        let f = f.map(|i| rank[remap[i as usize] as usize]);
        if convention.is_degenerate(&vertices, f) {
            report.degenerate_faces += 1;
            continue;
        }
        faces.push(rotate_min_first(f));
    }
    // Sort faces by (v0, v1, v2) and drop duplicates (same vertex set). Ours keeps the first in sorted
    // order, so the result does not depend on the input's face order; the released tokenizer keeps the
    // first in input order (its winding), then sorts.
    let mut seen = HashSet::with_capacity(faces.len());
    let first_of_its_set = |f: &[u32; 3]| {
        let mut key = *f;
        key.sort_unstable();
        let fresh = seen.insert(key);
        if !fresh {
            report.duplicate_faces += 1;
        }
        fresh
    };
    match convention {
        Convention::Tssr => {
            faces.sort_unstable();
            faces.retain(first_of_its_set);
        }
        Convention::Released => {
            faces.retain(first_of_its_set);
            faces.sort_unstable();
        }
    }

    // Vertices used only by dropped faces are unreferenced now: drop them and re-index (order kept).
    let mut used = vec![false; vertices.len()];
    for f in &faces {
        for &i in f {
            used[i as usize] = true;
        }
    }
    if used.iter().any(|u| !u) {
        let mut new_index = vec![u32::MAX; vertices.len()];
        let mut kept = Vec::with_capacity(vertices.len());
        for (i, v) in vertices.iter().enumerate() {
            if used[i] {
                new_index[i] = kept.len() as u32;
                kept.push(*v);
            }
        }
        vertices = kept;
        for f in &mut faces {
            *f = f.map(|i| new_index[i as usize]); // monotone: rotation and sort order are unchanged
        }
    }

    // §1.6: emit z, y, x per vertex, 3 vertices per face.
    let mut tokens = Vec::with_capacity(faces.len() * 9);
    for f in &faces {
        for &i in f {
            let [x, y, z] = vertices[i as usize];
            tokens.extend_from_slice(&[z, y, x]);
        }
    }
    let tokens = TokenSeq::new(tokens).expect("9 tokens per face");
    Tokenized { tokens, frame, vertices, faces, report }
}

/// Rotate a face cyclically so that its smallest index comes first.
#[inline]
pub(crate) fn rotate_min_first([a, b, c]: [u32; 3]) -> [u32; 3] {
    if a <= b && a <= c {
        [a, b, c]
    } else if b <= a && b <= c {
        [b, c, a]
    } else {
        [c, a, b]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tokenizer::{detokenize, DecodeOptions};
    use proptest::prelude::*;

    fn opts(bins: u32) -> TokenizerOptions {
        TokenizerOptions { vocab: Vocab::new(bins).unwrap(), up: UpAxis::Z, normalize: true }
    }

    use crate::mesh::tetrahedron as tetra;

    #[test]
    fn golden_tetrahedron() {
        let t = tokenize(&tetra(), &opts(4)).unwrap();
        // Unit frame: coordinates 0 → bin 0, 1 → bin 3. Sorted by (z, y, x):
        // v0 = (0,0,0), v1 = (3,0,0), v2 = (0,3,0), v3 = (0,0,3).
        assert_eq!(t.vertices, vec![[0, 0, 0], [3, 0, 0], [0, 3, 0], [0, 0, 3]]);
        assert_eq!(t.faces, vec![[0, 1, 3], [0, 2, 1], [0, 3, 2], [1, 2, 3]]);
        assert_eq!(&t.tokens.as_slice()[..9], &[0, 0, 0, 0, 0, 3, 3, 0, 0]);
        assert_eq!(t.report, CleanReport::default());
    }

    #[test]
    fn cleaning_is_reported() {
        // Vertex 4 lands in the cell of vertex 0; face 4 becomes degenerate; face 5 duplicates face 0
        // with the opposite orientation; vertex 5 is unreferenced.
        let m = Mesh::new(
            vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., 0., 1.], [0.01, 0., 0.], [5., 5., 5.]],
            vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2], [0, 4, 1], [4, 1, 2]],
        )
        .unwrap();
        let t = tokenize(&m, &opts(4)).unwrap();
        assert_eq!(t.tokens.num_faces(), 4);
        assert_eq!(
            t.report,
            CleanReport { merged_vertices: 1, degenerate_faces: 1, duplicate_faces: 1, unreferenced_vertices: 1 }
        );
    }

    #[test]
    fn released_cleaning_rules() {
        // On a 4-bin grid vertex 4 is bin (2, 0, 0): face 1 is collinear (kept by ours, dropped by the
        // released rule). Face 2 repeats face 0's vertex set with the other winding: ours keeps the
        // first in sorted order, the released tokenizer the first in input order.
        let m = Mesh::new(
            vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., 0., 1.], [0.5, 0., 0.]],
            vec![[0, 2, 1], [0, 4, 1], [0, 1, 2], [1, 2, 3]],
        )
        .unwrap();
        let vs: Vec<V3> = m.vertices().iter().map(|&v| geom::to64(v)).collect();
        let ours = tokenize(&m, &opts(4)).unwrap();
        let rel = tokenize_with(&vs, m.faces(), &opts(4), Convention::Released).unwrap();
        assert_eq!((ours.report.degenerate_faces, rel.report.degenerate_faces), (0, 1));
        assert_eq!((ours.report.duplicate_faces, rel.report.duplicate_faces), (1, 1));
        // Ours: (0,0,0), (2,0,0), (3,0,0), (0,3,0), (0,0,3); the first of {0, 2, 3} in sorted order is
        // input face 2's winding.
        assert_eq!(ours.vertices, vec![[0, 0, 0], [2, 0, 0], [3, 0, 0], [0, 3, 0], [0, 0, 3]]);
        assert_eq!(ours.faces, vec![[0, 1, 2], [0, 2, 3], [2, 3, 4]]);
        // Released: (2,0,0) is unreferenced once the collinear face is gone; {0, 1, 2} keeps input
        // face 0's winding.
        assert_eq!(rel.vertices, vec![[0, 0, 0], [3, 0, 0], [0, 3, 0], [0, 0, 3]]);
        assert_eq!(rel.faces, vec![[0, 2, 1], [1, 2, 3]]);
    }

    #[test]
    fn vertices_only_used_by_dropped_faces_disappear() {
        let m = Mesh::new(
            vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0.5, 0.5, 1.0], [0.5, 0.5, 1.001]],
            vec![[0, 1, 2], [3, 4, 0]],
        )
        .unwrap();
        let t = tokenize(&m, &opts(8)).unwrap();
        assert_eq!(t.vertices.len(), 3);
        assert!(t.faces.iter().flatten().all(|&i| i < 3));
    }

    #[test]
    fn y_up_is_rotated_to_z_up() {
        // A y-up mesh whose top vertex is along +y: internally it must be along +z (largest z bin).
        let m = Mesh::new(vec![[0., 0., 0.], [1., 0., 0.], [0., 2., 0.]], vec![[0, 1, 2]]).unwrap();
        let t = tokenize(&m, &TokenizerOptions { up: UpAxis::Y, ..opts(8) }).unwrap();
        assert_eq!(t.vertices.last().unwrap()[2], 7);
    }

    /// A random mesh: vertices on a coarse lattice (so merges happen), random faces.
    fn arb_mesh() -> impl Strategy<Value = Mesh> {
        (3usize..30).prop_flat_map(|nv| {
            (
                prop::collection::vec(prop::array::uniform3(-20i32..20), nv),
                prop::collection::vec(prop::array::uniform3(0..nv as u32), 1..40),
            )
                .prop_map(|(vs, fs)| {
                    let vs = vs.into_iter().map(|v| v.map(|c| c as f32 * 0.37)).collect();
                    Mesh::new(vs, fs).unwrap()
                })
        })
    }

    fn permuted(m: &Mesh, vperm_seed: u64, fperm_seed: u64, rot: u64) -> Mesh {
        use rand::seq::SliceRandom;
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(vperm_seed);
        let n = m.num_vertices();
        let mut p: Vec<u32> = (0..n as u32).collect();
        p.shuffle(&mut rng);
        let mut verts = vec![[0.0; 3]; n];
        for (old, &new) in p.iter().enumerate() {
            verts[new as usize] = m.vertices()[old];
        }
        let mut faces: Vec<[u32; 3]> = m.faces().iter().map(|f| f.map(|i| p[i as usize])).collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(fperm_seed);
        faces.shuffle(&mut rng);
        for (k, f) in faces.iter_mut().enumerate() {
            f.rotate_left(((rot >> (k % 32)) % 3) as usize);
        }
        Mesh::new(verts, faces).unwrap()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        /// tokenize(m) = tokenize_no_normalize(detokenize(tokenize(m))), exactly.
        #[test]
        fn detokenize_round_trip(m in arb_mesh(), bins in prop::sample::select(vec![8u32, 64, 128, 1024])) {
            prop_assume!(m.bbox().longest_side() > 0.0);
            let t = tokenize(&m, &opts(bins)).unwrap();
            let d = detokenize(t.tokens.as_slice(), Vocab::new(bins).unwrap(), &DecodeOptions::exact());
            let again = tokenize(&d, &TokenizerOptions { normalize: false, ..opts(bins) }).unwrap();
            prop_assert_eq!(&t.tokens, &again.tokens);
            prop_assert_eq!(again.report, CleanReport::default());
        }

        /// Tokens do not depend on vertex order, face order or the cyclic rotation of a face.
        #[test]
        fn permutation_invariant(m in arb_mesh(), a in any::<u64>(), b in any::<u64>(), r in any::<u64>()) {
            prop_assume!(m.bbox().longest_side() > 0.0);
            let t1 = tokenize(&m, &opts(64)).unwrap();
            let t2 = tokenize(&permuted(&m, a, b, r), &opts(64)).unwrap();
            prop_assert_eq!(t1.tokens, t2.tokens);
        }

        /// [`tokenize_with`] under [`Convention::Tssr`] is [`tokenize`].
        #[test]
        fn tokenize_with_tssr_is_tokenize(m in arb_mesh(), up in prop::sample::select(vec![UpAxis::Y, UpAxis::Z])) {
            prop_assume!(m.bbox().longest_side() > 0.0);
            let o = TokenizerOptions { up, ..opts(64) };
            let vs: Vec<V3> = m.vertices().iter().map(|&v| geom::to64(v)).collect();
            let a = tokenize(&m, &o).unwrap();
            let b = tokenize_with(&vs, m.faces(), &o, Convention::Tssr).unwrap();
            prop_assert_eq!(&a.tokens, &b.tokens);
            prop_assert_eq!(a.frame, b.frame);
            prop_assert_eq!(a.report, b.report);
        }

        /// Sorted output: vertices strictly increasing in (z, y, x); faces min-first and sorted.
        #[test]
        fn sorted_invariants(m in arb_mesh()) {
            prop_assume!(m.bbox().longest_side() > 0.0);
            let t = tokenize(&m, &opts(64)).unwrap();
            let keys: Vec<_> = t.vertices.iter().map(|&[x, y, z]| (z, y, x)).collect();
            prop_assert!(keys.windows(2).all(|w| w[0] < w[1]));
            prop_assert!(t.faces.windows(2).all(|w| w[0] < w[1]));
            prop_assert!(t.faces.iter().all(|f| f[0] < f[1] && f[0] < f[2]));
        }
    }
}

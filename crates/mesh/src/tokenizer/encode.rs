//! Mesh → tokens (method.md §1): normalise → quantise → clean on the grid → sort → emit.

use std::collections::{HashMap, HashSet};

use crate::error::Result;
use crate::geom;
use crate::mesh::Mesh;

use super::frame::{Frame, UpAxis};
use super::seq::TokenSeq;
use super::vocab::Vocab;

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
    /// Faces with a repeated vertex after merging.
    pub degenerate_faces: usize,
    /// Faces with the same vertex set as an earlier face.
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

/// Tokenize `mesh`. Errors only when normalisation is impossible (a mesh with no extent).
pub fn tokenize(mesh: &Mesh, opts: &TokenizerOptions) -> Result<Tokenized> {
    // §1.1–1.2: up axis and normalisation.
    let frame = if opts.normalize { Frame::fit(mesh, opts.up)? } else { Frame::unnormalized(opts.up) };
    let vocab = opts.vocab;

    // §1.3: quantise, and §1.4: merge vertices with equal q.
    let mut cell_of: HashMap<[u32; 3], u32> = HashMap::with_capacity(mesh.num_vertices());
    let mut cells: Vec<[u32; 3]> = Vec::with_capacity(mesh.num_vertices());
    let mut referenced = vec![false; mesh.num_vertices()];
    let mut remap = vec![u32::MAX; mesh.num_vertices()];
    let mut report = CleanReport::default();
    for f in mesh.faces() {
        for &i in f {
            referenced[i as usize] = true;
        }
    }
    for (i, &v) in mesh.vertices().iter().enumerate() {
        if !referenced[i] {
            report.unreferenced_vertices += 1;
            continue;
        }
        let u = frame.to_unit(geom::to64(v));
        let q = [vocab.quantize(u[0]), vocab.quantize(u[1]), vocab.quantize(u[2])];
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
    let mut faces: Vec<[u32; 3]> = Vec::with_capacity(mesh.num_faces());
    for f in mesh.faces() {
        let [a, b, c] = f.map(|i| rank[remap[i as usize] as usize]);
        if a == b || b == c || a == c {
            report.degenerate_faces += 1;
            continue;
        }
        faces.push(rotate_min_first([a, b, c]));
    }
    // Sort faces by (v0, v1, v2); drop duplicates (same vertex set), keeping the first in sorted order,
    // so the result does not depend on the input's face order.
    faces.sort_unstable();
    let mut seen = HashSet::with_capacity(faces.len());
    faces.retain(|f| {
        let mut key = *f;
        key.sort_unstable();
        let fresh = seen.insert(key);
        if !fresh {
            report.duplicate_faces += 1;
        }
        fresh
    });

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
    Ok(Tokenized { tokens, frame, vertices, faces, report })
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

//! Tokens → mesh (method.md §1.7): group by 9, dequantise, merge (and optionally weld) vertices,
//! drop degenerate and duplicate faces. Never panics, whatever the ids.

use std::collections::{HashMap, HashSet};

use crate::mesh::Mesh;

use super::encode::rotate_min_first;
use super::grammar::collinear;
use super::vocab::Vocab;

/// Options of the detokenizer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DecodeOptions {
    /// Merge vertices within this many bins (Chebyshev distance on the grid) before dropping
    /// degenerate faces (with welding, also those it leaves collinear on the grid). 0 is the exact
    /// detokenizer.
    pub weld: u32,
    /// Welding skips a merge that would give an edge a third face (counting each distinct face
    /// once), so that it closes cracks without making the mesh non-manifold.
    pub manifold_weld: bool,
}

impl DecodeOptions {
    /// The exact detokenizer (no welding).
    pub fn exact() -> DecodeOptions {
        DecodeOptions { weld: 0, manifold_weld: false }
    }

    /// Welding within `weld` bins, with or without the manifold guard.
    pub fn welding(weld: u32, manifold_weld: bool) -> DecodeOptions {
        DecodeOptions { weld, manifold_weld }
    }
}

/// Detokenize any sequence of ids into a mesh in the unit frame (z up).
///
/// A trailing partial face is ignored; a face with a non-coordinate id is dropped.
pub fn detokenize(tokens: &[u32], vocab: Vocab, opts: &DecodeOptions) -> Mesh {
    // Corners as grid cells [x, y, z]; merge equal cells.
    let mut cell_of: HashMap<[u32; 3], u32> = HashMap::new();
    let mut cells: Vec<[u32; 3]> = Vec::new();
    let mut uses: Vec<u32> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::with_capacity(tokens.len() / 9);
    for face in tokens.chunks_exact(9) {
        if !face.iter().all(|&t| vocab.is_coord(t)) {
            continue;
        }
        let mut f = [0u32; 3];
        for (k, c) in face.chunks_exact(3).enumerate() {
            let q = [c[2], c[1], c[0]];
            let next = cells.len() as u32;
            let id = *cell_of.entry(q).or_insert(next);
            if id == next {
                cells.push(q);
                uses.push(0);
            }
            uses[id as usize] += 1;
            f[k] = id;
        }
        faces.push(f);
    }

    // Optional weld: greedy clusters around the most used vertices, so chains do not collapse.
    let target: Vec<u32> = if opts.weld > 0 {
        let mut guard = opts.manifold_weld.then(|| ManifoldGuard::new(&cells, &faces));
        weld(&cells, &uses, &cell_of, opts.weld, guard.as_mut())
    } else {
        (0..cells.len() as u32).collect()
    };

    // Keep the used representatives, sorted by (z, y, x) for a canonical output.
    let mut reps: Vec<u32> = {
        let mut seen = vec![false; cells.len()];
        let mut r = Vec::new();
        for &t in &target {
            if !seen[t as usize] {
                seen[t as usize] = true;
                r.push(t);
            }
        }
        r
    };
    reps.sort_unstable_by_key(|&c| {
        let [x, y, z] = cells[c as usize];
        (z, y, x)
    });
    let mut index = vec![u32::MAX; cells.len()];
    for (i, &c) in reps.iter().enumerate() {
        index[c as usize] = i as u32;
    }

    let mut seen = HashSet::with_capacity(faces.len());
    let mut out_faces = Vec::with_capacity(faces.len());
    for f in faces {
        let [a, b, c] = f.map(|i| index[target[i as usize] as usize]);
        if a == b || b == c || a == c {
            continue;
        }
        // Welding can also move a face's corners onto one line of the grid: then it has no area and
        // is dropped like a collapsed one. (The exact detokenizer keeps such faces, as the tokenizer
        // does, so that tokens → mesh → tokens is the identity.)
        if opts.weld > 0
            && collinear(
                cells[reps[a as usize] as usize],
                cells[reps[b as usize] as usize],
                cells[reps[c as usize] as usize],
            )
        {
            continue;
        }
        let mut key = [a, b, c];
        key.sort_unstable();
        if seen.insert(key) {
            out_faces.push(rotate_min_first([a, b, c]));
        }
    }

    let mut used = vec![false; reps.len()];
    for f in &out_faces {
        for &i in f {
            used[i as usize] = true;
        }
    }
    let mut compact = vec![u32::MAX; reps.len()];
    let mut vertices = Vec::with_capacity(reps.len());
    for (i, &c) in reps.iter().enumerate() {
        if used[i] {
            compact[i] = vertices.len() as u32;
            vertices.push(cells[c as usize].map(|q| vocab.dequantize(q) as f32));
        }
    }
    let faces = out_faces.into_iter().map(|f| f.map(|i| compact[i as usize])).collect();
    Mesh::new(vertices, faces).expect("bin centres are finite and indices compacted")
}

/// [`weld`]'s mark of a cell not yet assigned to a cluster (it stands for itself).
const UNSET: u32 = u32::MAX;

/// For each cell, the cell it is welded to (a merge the `guard` refuses is skipped).
fn weld(
    cells: &[[u32; 3]],
    uses: &[u32],
    cell_of: &HashMap<[u32; 3], u32>,
    w: u32,
    mut guard: Option<&mut ManifoldGuard>,
) -> Vec<u32> {
    let mut order: Vec<u32> = (0..cells.len() as u32).collect();
    // Most used first; ties by (z, y, x) so the result does not depend on corner order.
    order.sort_unstable_by_key(|&c| {
        let [x, y, z] = cells[c as usize];
        (std::cmp::Reverse(uses[c as usize]), z, y, x)
    });
    let mut target = vec![UNSET; cells.len()];
    let w = w as i64;
    let span = (2 * w + 1).pow(3) as usize;
    for &c in &order {
        if target[c as usize] != UNSET {
            continue;
        }
        target[c as usize] = c;
        let [x, y, z] = cells[c as usize].map(|v| v as i64);
        let mut visit = |q: [i64; 3]| {
            if q.iter().any(|&v| v < 0 || v > u32::MAX as i64) {
                return;
            }
            if let Some(&n) = cell_of.get(&q.map(|v| v as u32)) {
                if target[n as usize] == UNSET && guard.as_deref_mut().is_none_or(|g| g.try_merge(n, c, &target)) {
                    target[n as usize] = c;
                }
            }
        };
        if span <= 4 * cells.len() {
            for dz in -w..=w {
                for dy in -w..=w {
                    for dx in -w..=w {
                        visit([x + dx, y + dy, z + dz]);
                    }
                }
            }
        } else {
            // A wide weld on few vertices: scan the vertices instead of the neighbourhood.
            for q in cells {
                let q = q.map(|v| v as i64);
                if (q[0] - x).abs() <= w && (q[1] - y).abs() <= w && (q[2] - z).abs() <= w {
                    visit(q);
                }
            }
        }
    }
    target
}

/// The faces as welding changes them, for [`DecodeOptions::manifold_weld`]: how many faces have each
/// distinct vertex set under [`weld`]'s current clusters, and on how many distinct faces each edge
/// lies. A face whose corners merge or fall on one line is gone (as the output drops it).
struct ManifoldGuard<'a> {
    cells: &'a [[u32; 3]],
    faces: &'a [[u32; 3]],
    /// Faces per corner cell.
    incident: Vec<Vec<usize>>,
    /// Alive faces per sorted vertex set.
    keys: HashMap<[u32; 3], u32>,
    /// Distinct alive faces per edge (sorted pair).
    edges: HashMap<(u32, u32), u32>,
}

impl<'a> ManifoldGuard<'a> {
    fn new(cells: &'a [[u32; 3]], faces: &'a [[u32; 3]]) -> Self {
        let mut incident = vec![Vec::new(); cells.len()];
        for (i, f) in faces.iter().enumerate() {
            for &c in f {
                if incident[c as usize].last() != Some(&i) {
                    incident[c as usize].push(i);
                }
            }
        }
        let mut g = ManifoldGuard { cells, faces, incident, keys: HashMap::new(), edges: HashMap::new() };
        for i in 0..faces.len() {
            if let Some(k) = g.key(i, |v| v) {
                g.add(k);
            }
        }
        g
    }

    /// Face `i`'s sorted vertex set with each corner cell replaced by `rep` of it, `None` when the
    /// face is gone.
    fn key(&self, i: usize, rep: impl Fn(u32) -> u32) -> Option<[u32; 3]> {
        let [a, b, c] = self.faces[i].map(rep);
        if a == b
            || b == c
            || a == c
            || collinear(self.cells[a as usize], self.cells[b as usize], self.cells[c as usize])
        {
            return None;
        }
        let mut k = [a, b, c];
        k.sort_unstable();
        Some(k)
    }

    fn edges_of(k: [u32; 3]) -> [(u32, u32); 3] {
        [(k[0], k[1]), (k[1], k[2]), (k[0], k[2])]
    }

    /// One more face with vertex set `k`.
    fn add(&mut self, k: [u32; 3]) {
        let n = self.keys.entry(k).or_insert(0);
        *n += 1;
        if *n == 1 {
            for e in Self::edges_of(k) {
                *self.edges.entry(e).or_insert(0) += 1;
            }
        }
    }

    /// One face fewer with vertex set `k` (which is counted).
    fn remove(&mut self, k: [u32; 3]) {
        let n = self.keys.get_mut(&k).expect("an alive face is counted");
        *n -= 1;
        if *n == 0 {
            self.keys.remove(&k);
            for e in Self::edges_of(k) {
                let c = self.edges.get_mut(&e).expect("an alive face's edge is counted");
                *c -= 1;
                if *c == 0 {
                    self.edges.remove(&e);
                }
            }
        }
    }

    fn edge_count(&self, e: &(u32, u32)) -> u32 {
        self.edges.get(e).copied().unwrap_or(0)
    }

    /// Counts cell `n` (still unassigned in `target`, [`weld`]'s clusters so far) as welded into `c`
    /// unless that gives an edge more than two distinct faces (and more than it had); `false`, with
    /// nothing changed, then.
    fn try_merge(&mut self, n: u32, c: u32, target: &[u32]) -> bool {
        let rep = |v: u32| match target[v as usize] {
            UNSET => v,
            t => t,
        };
        let faces = &self.incident[n as usize];
        let before: Vec<[u32; 3]> = faces.iter().filter_map(|&i| self.key(i, rep)).collect();
        let after: Vec<[u32; 3]> =
            faces.iter().filter_map(|&i| self.key(i, |v| if v == n { c } else { rep(v) })).collect();
        let mut touched: Vec<(u32, u32)> = before.iter().chain(&after).flat_map(|&k| Self::edges_of(k)).collect();
        touched.sort_unstable();
        touched.dedup();
        let counts: Vec<u32> = touched.iter().map(|e| self.edge_count(e)).collect();
        before.iter().for_each(|&k| self.remove(k));
        after.iter().for_each(|&k| self.add(k));
        let ok = touched.iter().zip(&counts).all(|(e, &was)| self.edge_count(e) <= was.max(2));
        if !ok {
            after.iter().for_each(|&k| self.remove(k));
            before.iter().for_each(|&k| self.add(k));
        }
        ok
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn v(bins: u32) -> Vocab {
        Vocab::new(bins).unwrap()
    }

    #[test]
    fn drops_bad_faces_and_partial_tail() {
        let vb = v(16);
        let good = [0, 0, 0, 0, 0, 5, 0, 5, 0];
        let masked = [0, 0, 0, 16, 0, 5, 0, 5, 0];
        let degenerate = [1, 1, 1, 1, 1, 1, 2, 2, 2];
        let toks: Vec<u32> = [&good[..], &masked, &degenerate, &good, &[3, 3]].concat();
        let m = detokenize(&toks, vb, &DecodeOptions::exact());
        assert_eq!(m.num_faces(), 1, "masked, degenerate, duplicate and partial faces are dropped");
        assert_eq!(m.num_vertices(), 3);
    }

    #[test]
    fn weld_merges_near_misses_and_drops_collapsed_faces() {
        let vb = v(64);
        // Two triangles that should share the edge (0,0,0)-(10,0,0) but are one bin off.
        let t1 = [0, 0, 0, 0, 0, 10, 0, 10, 0];
        // Corners (x, y, z): (0, 1, 0) ≈ (0, 0, 0), a new (5, 0, 10), (11, 0, 1) ≈ (10, 0, 0).
        let t2 = [0, 1, 0, 10, 0, 5, 1, 0, 11];
        let toks: Vec<u32> = [t1, t2].concat();
        let exact = detokenize(&toks, vb, &DecodeOptions::exact());
        assert_eq!(exact.num_vertices(), 6);
        let welded = detokenize(&toks, vb, &DecodeOptions::welding(1, false));
        assert_eq!(welded.num_faces(), 2);
        assert_eq!(welded.num_vertices(), 4);
        // A sliver whose corners are all within one bin collapses.
        let sliver = [5, 5, 5, 5, 5, 6, 5, 6, 5];
        assert_eq!(detokenize(&sliver, vb, &DecodeOptions::welding(1, false)).num_faces(), 0);
        assert_eq!(detokenize(&sliver, vb, &DecodeOptions::exact()).num_faces(), 1);
    }

    /// A face whose corners welding moves onto one line has no area: dropped when welding, kept by
    /// the exact detokenizer (as the tokenizer keeps it).
    #[test]
    fn weld_drops_faces_it_makes_collinear() {
        let vb = v(64);
        // Tokens z, y, x. Face A: (0,0,0), (0,0,4) and (0,1,2), one bin off (0,0,2), which faces B and
        // C use, so the weld centres there and A's corners fall on the line y = z = 0.
        let a = [0, 0, 0, 0, 0, 4, 0, 1, 2];
        let b = [0, 0, 2, 5, 5, 5, 5, 0, 9];
        let c = [0, 0, 2, 7, 7, 7, 7, 0, 9];
        let toks: Vec<u32> = [a, b, c].concat();
        assert_eq!(detokenize(&toks, vb, &DecodeOptions::exact()).num_faces(), 3);
        let welded = detokenize(&toks, vb, &DecodeOptions::welding(1, false));
        assert_eq!(welded.num_faces(), 2);
        assert_eq!(crate::topology::topology(&welded).degenerate_faces, 0);
        // On its own nothing pulls (0,1,2) onto the line: the face stays.
        assert_eq!(detokenize(&a, vb, &DecodeOptions::welding(1, false)).num_faces(), 1);
    }

    #[test]
    fn weld_does_not_chain() {
        // A row of vertices one bin apart: a greedy weld merges neighbours of a centre, not the row.
        let vb = v(64);
        let mut toks = Vec::new();
        for x in 0..10u32 {
            toks.extend_from_slice(&[0, 0, x, 0, 20, x, 20, 0, x]);
        }
        let m = detokenize(&toks, vb, &DecodeOptions::welding(1, false));
        let xs: HashSet<u32> = m.vertices().iter().map(|p| vb.quantize(p[0] as f64)).collect();
        assert!(xs.len() >= 3, "a weld of 1 bin must not collapse a 10-bin row: {xs:?}");
    }

    /// Three faces near one edge: two share it exactly, a third is one bin off at both ends. The plain
    /// weld closes the gap and gives the edge three faces; the manifold weld merges one end only.
    #[test]
    fn manifold_weld_never_gives_an_edge_a_third_face() {
        let vb = v(64);
        // Tokens z, y, x; A = (0,0,0), B = (10,0,0) as (x, y, z).
        let f1 = [0, 0, 0, 0, 0, 10, 0, 10, 5];
        let f2 = [0, 0, 0, 0, 0, 10, 10, 0, 5];
        // A' = (0,0,1) ≈ A, B' = (10,1,0) ≈ B, and E away from both.
        let f3 = [1, 0, 0, 0, 1, 10, 0, 20, 20];
        let toks: Vec<u32> = [f1, f2, f3].concat();
        let report = |o| crate::topology::topology(&detokenize(&toks, vb, &o));
        let plain = report(DecodeOptions::welding(1, false));
        assert_eq!((plain.faces, plain.non_manifold_edges), (3, 1));
        let guarded = report(DecodeOptions::welding(1, true));
        assert_eq!((guarded.faces, guarded.non_manifold_edges, guarded.vertices), (3, 0, 6), "A' merged, B' kept");
        // Where no merge crowds an edge, both welds agree.
        let near = [f1, [1, 0, 0, 0, 1, 10, 0, 20, 20]].concat();
        assert_eq!(
            detokenize(&near, vb, &DecodeOptions::welding(1, false)),
            detokenize(&near, vb, &DecodeOptions::welding(1, true))
        );
    }

    proptest! {
        #[test]
        fn never_panics(toks in prop::collection::vec(0u32..40, 0..300), bins in 2u32..40, weld in 0u32..4) {
            let m = detokenize(&toks, v(bins), &DecodeOptions::welding(weld, false));
            prop_assert!(m.num_faces() <= toks.len() / 9);
            for p in m.vertices() {
                prop_assert!(p.iter().all(|c| (-0.5..=0.5).contains(c)));
            }
        }
    }
}

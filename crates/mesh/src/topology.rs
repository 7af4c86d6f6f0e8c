//! The topology report of a mesh: faces, vertices, components, boundary and non-manifold edges,
//! degenerate faces, watertightness.

use std::collections::HashMap;

use crate::mesh::Mesh;

/// Topology statistics (the keys of `tssr inspect --json`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct TopologyReport {
    /// Number of faces.
    pub faces: usize,
    /// Vertices used by at least one face.
    pub vertices: usize,
    /// Connected components (faces connected through shared vertices).
    pub components: usize,
    /// Undirected edges used by exactly one face.
    pub boundary_edges: usize,
    /// Undirected edges used by more than two faces.
    pub non_manifold_edges: usize,
    /// Faces with a repeated vertex or (near) zero area.
    pub degenerate_faces: usize,
    /// Manifold edges (two faces) that both faces run the same way: the windings disagree there,
    /// and one of the two shows its back ([`crate::orient`]). Reports stored before it existed
    /// read as 0.
    #[serde(default)]
    pub misoriented_edges: usize,
    /// Non-empty, no boundary and no non-manifold edge.
    pub watertight: bool,
}

impl TopologyReport {
    /// No degenerate face and no non-manifold edge.
    pub fn is_clean(&self) -> bool {
        self.degenerate_faces == 0 && self.non_manifold_edges == 0
    }
}

/// `mesh` with at most two faces on every edge: faces are kept in order, and a face is dropped when
/// one of its edges already has two faces or it repeats an earlier face's vertex set (unused
/// vertices dropped too). Returns the mesh and how many faces were dropped.
pub fn keep_manifold_edges(mesh: &Mesh) -> (Mesh, usize) {
    keep_manifold_edges_after(mesh, 0)
}

/// [`keep_manifold_edges`] for the faces after the first `fixed`, which are all kept (an edit's kept
/// faces, whatever their own topology) and count on their edges first.
pub fn keep_manifold_edges_after(mesh: &Mesh, fixed: usize) -> (Mesh, usize) {
    let mut edges: HashMap<(u32, u32), u8> = HashMap::with_capacity(mesh.num_faces() * 3 / 2 + 1);
    let mut seen = std::collections::HashSet::with_capacity(mesh.num_faces());
    let mut kept = Vec::with_capacity(mesh.num_faces());
    for (i, f) in mesh.faces().iter().enumerate() {
        let key = |k: usize| (f[k].min(f[(k + 1) % 3]), f[k].max(f[(k + 1) % 3]));
        let mut sorted = *f;
        sorted.sort_unstable();
        let fresh = seen.insert(sorted);
        if i >= fixed && ((0..3).any(|k| edges.get(&key(k)).is_some_and(|&c| c >= 2)) || !fresh) {
            continue;
        }
        for k in 0..3 {
            *edges.entry(key(k)).or_insert(0) += 1;
        }
        kept.push(*f);
    }
    let dropped = mesh.num_faces() - kept.len();
    let out = Mesh::new(mesh.vertices().to_vec(), kept).expect("a subset of valid faces").without_unreferenced();
    (out, dropped)
}

/// Compute the topology report of `mesh`.
pub fn topology(mesh: &Mesh) -> TopologyReport {
    let n = mesh.num_vertices();
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    let mut used = vec![false; n];
    // Undirected edge → (faces, runs from its lower to its higher vertex minus the reverse).
    let mut edges: HashMap<(u32, u32), (u32, i32)> = HashMap::with_capacity(mesh.num_faces() * 3 / 2 + 1);
    let scale = mesh.bbox().longest_side();
    let area_eps = 1e-12 * scale * scale;
    let mut degenerate_faces = 0;
    for (fi, f) in mesh.faces().iter().enumerate() {
        let repeated = f[0] == f[1] || f[1] == f[2] || f[0] == f[2];
        if repeated || mesh.face_area(fi) <= area_eps {
            degenerate_faces += 1;
        }
        for k in 0..3 {
            used[f[k] as usize] = true;
            let (a, b) = (f[k], f[(k + 1) % 3]);
            if a != b {
                let e = edges.entry((a.min(b), a.max(b))).or_insert((0, 0));
                *e = (e.0 + 1, e.1 + if a < b { 1 } else { -1 });
            }
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            if ra != rb {
                parent[ra as usize] = rb;
            }
        }
    }
    let vertices = used.iter().filter(|&&u| u).count();
    let components = (0..n as u32).filter(|&v| used[v as usize] && find(&mut parent, v) == v).count();
    let boundary_edges = edges.values().filter(|&&(c, _)| c == 1).count();
    let non_manifold_edges = edges.values().filter(|&&(c, _)| c > 2).count();
    let misoriented_edges = edges.values().filter(|&&(c, net)| c == 2 && net != 0).count();
    TopologyReport {
        faces: mesh.num_faces(),
        vertices,
        components,
        boundary_edges,
        non_manifold_edges,
        degenerate_faces,
        misoriented_edges,
        watertight: mesh.num_faces() > 0 && boundary_edges == 0 && non_manifold_edges == 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::mesh::tetrahedron as tetra;

    #[test]
    fn closed_tetrahedron() {
        let r = topology(&tetra());
        assert_eq!(
            r,
            TopologyReport {
                faces: 4,
                vertices: 4,
                components: 1,
                boundary_edges: 0,
                non_manifold_edges: 0,
                degenerate_faces: 0,
                misoriented_edges: 0,
                watertight: true
            }
        );
    }

    #[test]
    fn open_two_part_non_manifold() {
        let mut m = tetra();
        let (v, mut f) = m.clone().into_parts();
        f.pop(); // open: 3 boundary edges
        m = Mesh::new(v, f).unwrap();
        let mut two = m.clone();
        two.append(&tetra());
        let r = topology(&two);
        assert_eq!((r.components, r.boundary_edges, r.watertight), (2, 3, false));
        // Three faces on one edge, and a degenerate face.
        let fan = Mesh::new(
            vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., -1., 0.], [0., 0., 1.], [2., 0., 0.]],
            vec![[0, 1, 2], [1, 0, 3], [0, 1, 4], [0, 1, 5]],
        )
        .unwrap();
        let r = topology(&fan);
        assert_eq!((r.non_manifold_edges, r.degenerate_faces), (1, 1));
        // One face turned over: its three edges each see two faces running them the same way.
        let t = tetra();
        let mut faces = t.faces().to_vec();
        faces[0] = [faces[0][0], faces[0][2], faces[0][1]];
        let turned = Mesh::new(t.vertices().to_vec(), faces).unwrap();
        assert_eq!((topology(&turned).misoriented_edges, topology(&t.flipped()).misoriented_edges), (3, 0));
    }

    #[test]
    fn keeping_manifold_edges_drops_third_faces_and_repeats() {
        // Three triangles on the edge (0, 1), and a repeat of the first.
        let v = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]];
        let m = Mesh::new(v, vec![[0, 1, 2], [1, 0, 3], [0, 1, 4], [2, 1, 0]]).unwrap();
        assert_eq!(topology(&m).non_manifold_edges, 1);
        let (k, dropped) = keep_manifold_edges(&m);
        assert_eq!((k.num_faces(), dropped), (2, 2));
        assert_eq!(topology(&k).non_manifold_edges, 0);
        assert_eq!(k.num_vertices(), 4, "the unused vertex is dropped");
        let (same, none) = keep_manifold_edges(&k);
        assert_eq!((same, none), (k, 0));
        // A fixed prefix is kept whatever its topology and counts first: here the third face on
        // (0, 1) and the repeat are fixed, so the later second face on (0, 1) is the one dropped.
        let m = Mesh::new(m.vertices().to_vec(), vec![[0, 1, 2], [0, 1, 4], [2, 1, 0], [1, 0, 3]]).unwrap();
        let (k, dropped) = keep_manifold_edges_after(&m, 3);
        assert_eq!(dropped, 1);
        assert_eq!(k.faces(), &[[0, 1, 2], [0, 1, 3], [2, 1, 0]], "renumbered after the unused vertex 3");
    }
}

//! Faces wound to face the input points' normals, consistently where the surface allows (an
//! addition to the method; the sampler's `orient` off leaves each face as decoded).
//!
//! The tokenizer keeps each face's winding (method.md §1.4 only rotates it), and the model mostly
//! learns it, but it writes a face's vertices as separate tokens: a decoded mesh has faces that
//! show their back to the viewer (red in tssr's renders and Blender's face-orientation overlay;
//! holes where an engine culls back faces), and edges whose two faces disagree. [`orient_faces`]
//! picks each face's winding and never moves a vertex:
//!
//! 1. **Vote.** Each face scores its winding by the input points: `v_f`, the mean `n_p · n_f` over
//!    the points closest to it, in [−1, 1], shrunk towards 0 where they are few ([`PRIOR`]). A
//!    point that two faces tie for does not vote (where two parts touch, their faces coincide with
//!    opposite windings); a face no point is closest to has no say. A cloud without normals votes
//!    outward from the mesh's centroid instead.
//! 2. **Agree.** The windings maximise `Σ_f ±v_f + λ Σ_e ±1` (+1 for a manifold edge whose two
//!    faces run it opposite ways, −1 otherwise; λ = [`LAMBDA`]) by iterated conditional modes from
//!    the windings as decoded: one face at a time takes its better winding given its neighbours,
//!    until no face changes. A face whose points say little follows its neighbours; a face the
//!    points clearly turn (`|v_f|` above 3λ: a fold of the decoded surface) faces them even where
//!    that leaves an edge misoriented.
//!
//! Measured on the stage-9 model's outputs for the 64 validation shapes (sampler seed 0; `facing`
//! is NC with the sign kept, [`crate::metrics`]): as decoded, facing 0.456 and 1,338 misoriented
//! edges in all. Consistency alone (each patch of manifold edges walked from one face, then turned
//! as a whole by its points) left 30 misoriented edges but facing 0.467: the folds turned whole
//! patches the wrong way. Votes alone (λ = 0) give 0.654 with 1,396 misoriented edges; λ = 0.05 /
//! 0.1 / 0.2 / 0.4 give 0.641 / **0.637** / 0.621 / 0.589 with 888 / **758** / 589 / 395. λ = 0.1
//! keeps nearly all of the facing gain and removes 43 % of the misoriented edges
//! (docs/results.md, levers).

use std::collections::HashMap;

use crate::bvh::Bvh;
use crate::geom;
use crate::mesh::Mesh;
use crate::pointcloud::PointCloud;
use crate::topology::topology;

/// λ: what one manifold edge's agreement weighs against one face's vote (votes are in [−1, 1]).
pub const LAMBDA: f64 = 0.1;
/// A face's vote is shrunk towards 0 as if it had this many more points, undecided ones: a few
/// points (a small face, or one where two parts touch and both sides' points tie) say little.
pub const PRIOR: f64 = 4.0;
/// Faces this close to a point (relative to the mesh's size) beyond its closest count as tied.
const TIE: f64 = 1e-5;
/// At most this many passes over the faces (each pass that changes a face raises the objective;
/// a handful suffice).
const SWEEPS: usize = 32;

/// What [`orient_faces`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct OrientReport {
    /// Faces whose winding was reversed.
    pub faces_turned: usize,
    /// Manifold edges whose two faces ran them the same way, before.
    pub misoriented_before: usize,
    /// The same, after.
    pub misoriented_after: usize,
}

/// `mesh` with each face wound to face `cloud`'s normals (the same frame), consistently with its
/// neighbours where the points leave it free, and what changed (module docs). Vertices, the face
/// order and each face's first corner stay.
pub fn orient_faces(mesh: &Mesh, cloud: &PointCloud) -> (Mesh, OrientReport) {
    orient_faces_after(mesh, cloud, 0)
}

/// [`orient_faces`] for the faces after the first `fixed`, which keep their winding (an edit's
/// kept faces; their edges still count for the new faces beside them).
pub fn orient_faces_after(mesh: &Mesh, cloud: &PointCloud, fixed: usize) -> (Mesh, OrientReport) {
    let faces = mesh.faces();
    let fixed = fixed.min(faces.len());
    let edges = edge_faces(faces);
    let vote = votes(mesh, cloud);

    // Step 2: iterated conditional modes on Σ ±v_f + λ Σ_e ±1, from the windings as decoded.
    let mut turn = vec![false; faces.len()];
    let score = |f: usize, t: bool, turn: &[bool]| -> f64 {
        let own = if t { -vote[f] } else { vote[f] };
        let agreement: f64 = (0..3)
            .filter_map(|k| {
                let (a, b) = (faces[f][k], faces[f][(k + 1) % 3]);
                let &[g, h] = edges.get(&key(a, b))?.as_slice() else { return None };
                let other = if g as usize == f { h } else { g } as usize;
                let opposite = runs(oriented(faces[f], t), a, b) != runs(oriented(faces[other], turn[other]), a, b);
                Some(if opposite { 1.0 } else { -1.0 })
            })
            .sum();
        own + LAMBDA * agreement
    };
    for _ in 0..SWEEPS {
        let mut changed = false;
        for f in fixed..faces.len() {
            if score(f, !turn[f], &turn) > score(f, turn[f], &turn) {
                turn[f] = !turn[f];
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }

    let out: Vec<[u32; 3]> = faces.iter().zip(&turn).map(|(&f, &t)| oriented(f, t)).collect();
    let result = Mesh::new(mesh.vertices().to_vec(), out).expect("the same faces, their corners reordered");
    let report = OrientReport {
        faces_turned: turn.iter().filter(|&&t| t).count(),
        misoriented_before: topology(mesh).misoriented_edges,
        misoriented_after: topology(&result).misoriented_edges,
    };
    (result, report)
}

/// `v_f` of every face as decoded: the mean `n_p · n_f` over the points of `cloud` closest to it
/// alone and [`PRIOR`] undecided ones, or without normals `n_f` · the unit direction from the
/// mesh's centroid.
fn votes(mesh: &Mesh, cloud: &PointCloud) -> Vec<f64> {
    let faces = mesh.num_faces();
    if !cloud.has_normals() {
        let centroid = |f: usize| {
            let [a, b, c] = mesh.triangle(f);
            geom::scale(geom::add(geom::add(a, b), c), 1.0 / 3.0)
        };
        let centroids: Vec<_> = (0..faces).map(centroid).collect();
        let n = faces.max(1) as f64;
        let middle = centroids.iter().fold([0.0; 3], |s, &c| geom::add(s, geom::scale(c, 1.0 / n)));
        return (0..faces)
            .map(|f| geom::dot(mesh.face_normal(f), geom::normalize(geom::sub(centroids[f], middle))))
            .collect();
    }
    let bvh = Bvh::new(mesh);
    // A point that two faces tie for says nothing about either: where two parts touch, their
    // faces coincide with opposite windings, and the points of both lie on both.
    let tolerance = TIE * mesh.bbox().longest_side();
    let (mut sum, mut count) = (vec![0.0; faces], vec![0usize; faces]);
    let mut closest = Vec::new();
    for (p, n) in cloud.points().iter().zip(cloud.normals()) {
        bvh.closest_faces(geom::to64(*p), tolerance, &mut closest);
        if let &[f] = closest.as_slice() {
            sum[f] += geom::dot(mesh.face_normal(f), geom::to64(*n));
            count[f] += 1;
        }
    }
    sum.iter().zip(&count).map(|(&s, &c)| s / (c as f64 + PRIOR)).collect()
}

/// The undirected edge of `a` and `b`.
fn key(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

/// Every undirected edge (of distinct vertices) and the faces that use it, in face order.
fn edge_faces(faces: &[[u32; 3]]) -> HashMap<(u32, u32), Vec<u32>> {
    let mut edges: HashMap<(u32, u32), Vec<u32>> = HashMap::with_capacity(faces.len() * 3 / 2 + 1);
    for (f, face) in faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (face[k], face[(k + 1) % 3]);
            if a != b {
                edges.entry(key(a, b)).or_default().push(f as u32);
            }
        }
    }
    edges
}

/// `face` with its winding reversed when `turn` (its first corner stays first).
fn oriented([a, b, c]: [u32; 3], turn: bool) -> [u32; 3] {
    if turn {
        [a, c, b]
    } else {
        [a, b, c]
    }
}

/// Whether `face` runs the directed edge a → b.
fn runs(face: [u32; 3], a: u32, b: u32) -> bool {
    (0..3).any(|k| face[k] == a && face[(k + 1) % 3] == b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::tetrahedron;
    use crate::pointcloud::sample_points;
    use proptest::prelude::*;

    fn scrambled(mesh: &Mesh, flips: &[bool]) -> Mesh {
        let faces = mesh.faces().iter().zip(flips.iter().cycle()).map(|(&f, &t)| oriented(f, t)).collect();
        Mesh::new(mesh.vertices().to_vec(), faces).unwrap()
    }

    /// A 2 × 2 square of 8 triangles in z = 0, all facing +z, and points on a fine grid over it
    /// with normals +z, except those on triangle 0 (0 ≤ y ≤ x ≤ 1), which have `normal`.
    fn square(normal: [f32; 3]) -> (Mesh, PointCloud) {
        let vertices = (0..9).map(|i| [(i % 3) as f32, (i / 3) as f32, 0.0]).collect();
        let faces = (0..4)
            .flat_map(|q| {
                let v = (q % 2 + 3 * (q / 2)) as u32;
                [[v, v + 1, v + 4], [v, v + 4, v + 3]]
            })
            .collect();
        // Grid points off the triangles' edges (at odd twentieths), so that each has one closest face.
        let points: Vec<[f32; 3]> =
            (0..40 * 40).map(|i| [(2 * (i % 40) + 1) as f32 * 0.025, (2 * (i / 40) + 1) as f32 * 0.025, 0.0]).collect();
        let normals =
            points.iter().map(|&[x, y, _]| if y <= x && x <= 1.0 { normal } else { [0.0, 0.0, 1.0] }).collect();
        (Mesh::new(vertices, faces).unwrap(), PointCloud::new(points, Some(normals)).unwrap())
    }

    #[test]
    fn a_tetrahedron_turned_inside_out_face_by_face_comes_back() {
        let t = tetrahedron();
        let cloud = sample_points(&t, 400, 1).unwrap();
        for flips in [[true, false, false, false], [false, true, true, false], [true, true, true, true]] {
            let (o, r) = orient_faces(&scrambled(&t, &flips), &cloud);
            assert_eq!(o, t, "{flips:?}");
            let turned = flips.iter().filter(|&&f| f).count();
            assert_eq!((r.faces_turned, r.misoriented_after), (turned, 0));
            assert_eq!(r.misoriented_before, topology(&scrambled(&t, &flips)).misoriented_edges);
        }
    }

    #[test]
    fn without_normals_faces_point_away_from_the_centroid() {
        let t = tetrahedron();
        let bare = PointCloud::new(vec![[0.0; 3]], None).unwrap();
        assert_eq!(orient_faces(&t.flipped(), &bare).0, t);
    }

    #[test]
    fn fixed_faces_keep_their_winding_and_the_others_face_the_points() {
        let t = tetrahedron();
        let cloud = sample_points(&t, 400, 1).unwrap();
        let (o, r) = orient_faces_after(&t.flipped(), &cloud, 1);
        assert_eq!(o.faces()[0], t.flipped().faces()[0], "the fixed face as given");
        assert_eq!(o.faces()[1..], t.faces()[1..], "the others outward");
        assert_eq!((r.faces_turned, r.misoriented_after), (3, 3));
    }

    #[test]
    fn a_face_its_points_leave_free_follows_its_neighbours_and_a_clear_vote_wins() {
        // Triangle 0's nearest points have normals along +x, across its plane: its vote is 0, and
        // its two manifold edges turn it back to +z.
        let (mesh, cloud) = square([1.0, 0.0, 0.0]);
        let flipped = scrambled(&mesh, &[true, false, false, false, false, false, false, false]);
        let (o, r) = orient_faces(&flipped, &cloud);
        assert_eq!((o, r.misoriented_after), (mesh.clone(), 0));
        // Its points facing −z outweigh its two edges (a fold): it faces them.
        let (mesh, cloud) = square([0.0, 0.0, -1.0]);
        let (o, r) = orient_faces(&mesh, &cloud);
        assert_eq!(o, flipped);
        assert_eq!((r.faces_turned, r.misoriented_after), (1, 2));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        /// A procedural shape is outward, and so are its points' normals: orienting leaves it as it
        /// is (where two parts touch, their faces coincide and the points there tie), and undoes
        /// any scrambling of the faces its points clearly face. No vertex or face moves.
        #[test]
        fn outward_shapes_stay_and_scrambled_windings_come_back(
            seed in 0u64..500,
            flips in prop::collection::vec(any::<bool>(), 1..40),
        ) {
            let m = crate::shapes::procedural(seed, &Default::default()).mesh;
            let cloud = sample_points(&m, 4000, seed).unwrap();
            prop_assert_eq!(&orient_faces(&m, &cloud).0, &m);
            let vote = votes(&m, &cloud);
            let clear: Vec<bool> = (0..m.num_faces()).map(|f| flips[f % flips.len()] && vote[f] > 0.5).collect();
            let (o, r) = orient_faces(&scrambled(&m, &clear), &cloud);
            prop_assert_eq!(r.faces_turned, clear.iter().filter(|&&c| c).count());
            prop_assert_eq!(&o, &m);
        }
    }
}

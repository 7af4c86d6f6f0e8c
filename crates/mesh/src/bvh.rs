//! A bounding-volume hierarchy over a mesh's triangles for exact closest-point queries (method.md §6).

use crate::geom::{self, Aabb, V3};
use crate::mesh::Mesh;

const LEAF_SIZE: usize = 4;

#[derive(Clone, Copy, Debug)]
struct Node {
    bounds: Aabb,
    /// Leaf: first triangle in `order`; inner: index of the left child (the right is `left + 1`).
    first: u32,
    /// Leaf: number of triangles; inner: 0.
    count: u32,
}

/// The closest point of a surface to a query.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Closest {
    /// The closest point on the surface.
    pub point: V3,
    /// Its distance to the query.
    pub distance: f64,
    /// The triangle that holds the closest point.
    pub face: usize,
}

/// A BVH over the triangles of a mesh (built once, queried from many threads).
pub struct Bvh {
    nodes: Vec<Node>,
    /// Triangle corners in BVH leaf order.
    tris: Vec<[V3; 3]>,
    /// Original face index of each entry of `tris`.
    faces: Vec<u32>,
}

impl Bvh {
    /// Build over all faces of `mesh` (median split on the longest axis of the centroids).
    pub fn new(mesh: &Mesh) -> Bvh {
        let tris: Vec<[V3; 3]> = (0..mesh.num_faces()).map(|f| mesh.triangle(f)).collect();
        let centroids: Vec<V3> =
            tris.iter().map(|t| geom::scale(geom::add(geom::add(t[0], t[1]), t[2]), 1.0 / 3.0)).collect();
        let mut order: Vec<u32> = (0..tris.len() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * tris.len() / LEAF_SIZE + 1);
        if !tris.is_empty() {
            nodes.push(Node { bounds: Aabb::EMPTY, first: 0, count: 0 });
            build(&mut nodes, 0, &mut order, 0, &tris, &centroids);
        }
        let faces = order.clone();
        let tris = order.iter().map(|&i| tris[i as usize]).collect();
        Bvh { nodes, tris, faces }
    }

    /// The closest point on the surface to `p`; `None` for an empty mesh.
    pub fn closest(&self, p: V3) -> Option<Closest> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best = Closest { point: p, distance: f64::INFINITY, face: usize::MAX };
        let mut best_d2 = f64::INFINITY;
        let mut stack: Vec<(u32, f64)> = Vec::with_capacity(64);
        stack.push((0, self.nodes[0].bounds.dist2(p)));
        while let Some((n, d2)) = stack.pop() {
            if d2 >= best_d2 {
                continue;
            }
            let node = self.nodes[n as usize];
            if node.count > 0 {
                for i in node.first..node.first + node.count {
                    let [a, b, c] = self.tris[i as usize];
                    let q = closest_point_on_triangle(p, a, b, c);
                    let d = geom::sub(q, p);
                    let qd2 = geom::dot(d, d);
                    if qd2 < best_d2 {
                        best_d2 = qd2;
                        best = Closest { point: q, distance: 0.0, face: self.faces[i as usize] as usize };
                    }
                }
            } else {
                let (l, r) = (node.first, node.first + 1);
                let dl = self.nodes[l as usize].bounds.dist2(p);
                let dr = self.nodes[r as usize].bounds.dist2(p);
                // Visit the nearer child first (pushed last).
                if dl < dr {
                    stack.push((r, dr));
                    stack.push((l, dl));
                } else {
                    stack.push((l, dl));
                    stack.push((r, dr));
                }
            }
        }
        best.distance = best_d2.sqrt();
        Some(best)
    }

    /// Every face within `tolerance` of the closest distance to `p` (the closest face and those
    /// tied with it, e.g. coincident faces), into `faces` in face order; the closest distance,
    /// `None` for an empty mesh. One traversal: the faces within `tolerance` of the closest so far
    /// are kept as candidates and checked against the final closest distance at the end.
    pub fn closest_faces(&self, p: V3, tolerance: f64, faces: &mut Vec<usize>) -> Option<f64> {
        faces.clear();
        if self.nodes.is_empty() {
            return None;
        }
        let mut best = f64::INFINITY;
        let mut candidates: Vec<(usize, f64)> = Vec::new();
        // Nodes with their box's squared distance to `p`, as in `closest`: each computed once.
        let mut stack: Vec<(u32, f64)> = Vec::with_capacity(64);
        stack.push((0, self.nodes[0].bounds.dist2(p)));
        while let Some((n, d2)) = stack.pop() {
            let reach = best + tolerance;
            if d2 > reach * reach {
                continue;
            }
            let node = self.nodes[n as usize];
            if node.count == 0 {
                // The nearer child is visited first (pushed last), so the closest is found early.
                let (l, r) = (node.first, node.first + 1);
                let (dl, dr) = (self.nodes[l as usize].bounds.dist2(p), self.nodes[r as usize].bounds.dist2(p));
                stack.extend(if dl < dr { [(r, dr), (l, dl)] } else { [(l, dl), (r, dr)] });
                continue;
            }
            for i in node.first..node.first + node.count {
                let [a, b, c] = self.tris[i as usize];
                let d = geom::norm(geom::sub(closest_point_on_triangle(p, a, b, c), p));
                best = best.min(d);
                if d <= best + tolerance {
                    candidates.push((self.faces[i as usize] as usize, d));
                }
            }
        }
        faces.extend(candidates.iter().filter(|&&(_, d)| d <= best + tolerance).map(|&(f, _)| f));
        faces.sort_unstable();
        Some(best)
    }
}

fn build(nodes: &mut Vec<Node>, at: usize, order: &mut [u32], offset: usize, tris: &[[V3; 3]], centroids: &[V3]) {
    let mut bounds = Aabb::EMPTY;
    let mut cbounds = Aabb::EMPTY;
    for &i in order.iter() {
        for &v in &tris[i as usize] {
            bounds.grow(v);
        }
        cbounds.grow(centroids[i as usize]);
    }
    if order.len() <= LEAF_SIZE {
        nodes[at] = Node { bounds, first: offset as u32, count: order.len() as u32 };
        return;
    }
    let e = cbounds.extent();
    let axis = if e[0] >= e[1] && e[0] >= e[2] {
        0
    } else if e[1] >= e[2] {
        1
    } else {
        2
    };
    let mid = order.len() / 2;
    order.select_nth_unstable_by(mid, |&a, &b| centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis]));
    let left = nodes.len();
    nodes.push(Node { bounds: Aabb::EMPTY, first: 0, count: 0 });
    nodes.push(Node { bounds: Aabb::EMPTY, first: 0, count: 0 });
    nodes[at] = Node { bounds, first: left as u32, count: 0 };
    let (lo, hi) = order.split_at_mut(mid);
    build(nodes, left, lo, offset, tris, centroids);
    build(nodes, left + 1, hi, offset + mid, tris, centroids);
}

/// The closest point to `p` on triangle (a, b, c) (Ericson, Real-Time Collision Detection, §5.1.5).
pub fn closest_point_on_triangle(p: V3, a: V3, b: V3, c: V3) -> V3 {
    use geom::{add, dot, scale, sub};
    let ab = sub(b, a);
    let ac = sub(c, a);
    let ap = sub(p, a);
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = sub(p, b);
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return add(a, scale(ab, v));
    }
    let cp = sub(p, c);
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return add(a, scale(ac, w));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return add(b, scale(sub(c, b), w));
    }
    let denom = va + vb + vc;
    if denom.abs() < f64::MIN_POSITIVE {
        // A degenerate triangle: fall back to the nearest corner.
        let da = dot(sub(p, a), sub(p, a));
        let db = dot(sub(p, b), sub(p, b));
        let dc = dot(sub(p, c), sub(p, c));
        return if da <= db && da <= dc {
            a
        } else if db <= dc {
            b
        } else {
            c
        };
    }
    let v = vb / denom;
    let w = vc / denom;
    add(a, add(scale(ab, v), scale(ac, w)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn closest_on_triangle_regions() {
        let (a, b, c) = ([0., 0., 0.], [1., 0., 0.], [0., 1., 0.]);
        let q = closest_point_on_triangle([0.2, 0.2, 5.], a, b, c);
        assert!(geom::norm(geom::sub(q, [0.2, 0.2, 0.])) < 1e-15, "{q:?}");
        assert_eq!(closest_point_on_triangle([-1., -1., 0.], a, b, c), a);
        assert_eq!(closest_point_on_triangle([2., -1., 0.], a, b, c), b);
        assert_eq!(closest_point_on_triangle([0.5, -1., 0.], a, b, c), [0.5, 0., 0.]);
        let q = closest_point_on_triangle([1., 1., 0.], a, b, c);
        assert!((q[0] - 0.5).abs() < 1e-12 && (q[1] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn bvh_matches_brute_force() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let n = 300;
        let verts: Vec<[f32; 3]> = (0..n * 3).map(|_| [rng.random(), rng.random(), rng.random()]).collect();
        let faces: Vec<[u32; 3]> = (0..n as u32).map(|i| [3 * i, 3 * i + 1, 3 * i + 2]).collect();
        let mesh = Mesh::new(verts, faces).unwrap();
        let bvh = Bvh::new(&mesh);
        for _ in 0..200 {
            let p = [rng.random_range(-0.5..1.5), rng.random_range(-0.5..1.5), rng.random_range(-0.5..1.5)];
            let got = bvh.closest(p).unwrap();
            let dist: Vec<f64> = (0..mesh.num_faces())
                .map(|f| {
                    let [a, b, c] = mesh.triangle(f);
                    geom::norm(geom::sub(closest_point_on_triangle(p, a, b, c), p))
                })
                .collect();
            let brute = dist.iter().copied().fold(f64::INFINITY, f64::min);
            assert!((got.distance - brute).abs() < 1e-12, "{} vs {brute}", got.distance);
            // The faces within a tolerance of the closest: exactly the brute-force set.
            for tolerance in [0.0, 0.02, 0.1] {
                let mut faces = Vec::new();
                assert_eq!(bvh.closest_faces(p, tolerance, &mut faces), Some(brute));
                let want: Vec<usize> = (0..dist.len()).filter(|&f| dist[f] <= brute + tolerance).collect();
                assert_eq!(faces, want, "tolerance {tolerance}");
            }
        }
        assert!(Bvh::new(&Mesh::empty()).closest([0.; 3]).is_none());
        assert!(Bvh::new(&Mesh::empty()).closest_faces([0.; 3], 0.1, &mut Vec::new()).is_none());
    }
}

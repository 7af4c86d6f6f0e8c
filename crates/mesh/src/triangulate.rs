//! Polygon triangulation by ear clipping.

use crate::geom::{self, V3};

/// Triangulate one polygon face, given as indices into `positions`, by ear clipping.
///
/// The polygon is projected onto the plane of its Newell normal, so planar and mildly non-planar
/// polygons, convex or not (L shapes, stars), are handled. Every triangle keeps the polygon's winding:
/// its normal points the way of the polygon's. Collinear corners are allowed.
///
/// Consecutive repeated corners are merged first; a polygon with `n` corners left gives `n - 2`
/// triangles, and a triangle is returned as it is. A polygon without area (all corners on one line,
/// or on one point), with an index out of range of `positions`, or with more than
/// [`MAX_EAR_CLIP_CORNERS`] corners gives a triangle fan instead. Fewer than 3 corners give no
/// triangles.
///
/// This never panics, and its work is bounded: past a budget of corner tests proportional to `n²`
/// (self-intersecting polygons can need more) the remaining corners are clipped greedily, most
/// convex first.
pub fn triangulate_polygon(positions: &[[f32; 3]], polygon: &[u32]) -> Vec<[u32; 3]> {
    let mut poly: Vec<u32> = Vec::with_capacity(polygon.len());
    for &i in polygon {
        if poly.last() != Some(&i) {
            poly.push(i);
        }
    }
    while poly.len() > 1 && poly.first() == poly.last() {
        poly.pop();
    }
    let n = poly.len();
    if n < 3 {
        return Vec::new();
    }
    if n == 3 {
        return vec![[poly[0], poly[1], poly[2]]];
    }
    if n > MAX_EAR_CLIP_CORNERS {
        return fan(&poly);
    }
    let mut pts3 = Vec::with_capacity(n);
    for &i in &poly {
        match positions.get(i as usize) {
            Some(&p) => pts3.push(geom::to64(p)),
            None => return fan(&poly),
        }
    }
    match project(&pts3) {
        Some((pts, eps)) => ear_clip(&poly, &pts, eps),
        None => fan(&poly),
    }
}

/// Polygons with more corners than this are fanned, not ear-clipped (ear clipping costs `O(n²)`).
pub const MAX_EAR_CLIP_CORNERS: usize = 4096;

/// The fan (p0, p_i, p_i+1).
fn fan(poly: &[u32]) -> Vec<[u32; 3]> {
    (1..poly.len().saturating_sub(1)).map(|i| [poly[0], poly[i], poly[i + 1]]).collect()
}

/// Project the corners onto the plane of the Newell normal, in a frame where the polygon winds
/// counter-clockwise. Also gives a tolerance for 2D cross products. `None` when there is no plane.
fn project(pts3: &[V3]) -> Option<(Vec<[f64; 2]>, f64)> {
    let n = pts3.len();
    let inv = 1.0 / n as f64;
    let centre = pts3.iter().fold([0.0; 3], |acc, &p| geom::add(acc, geom::scale(p, inv)));
    let rel: Vec<V3> = pts3.iter().map(|&p| geom::sub(p, centre)).collect();
    let mut normal = [0.0; 3];
    for (i, a) in rel.iter().enumerate() {
        let b = rel[(i + 1) % n];
        normal[0] += (a[1] - b[1]) * (a[2] + b[2]);
        normal[1] += (a[2] - b[2]) * (a[0] + b[0]);
        normal[2] += (a[0] - b[0]) * (a[1] + b[1]);
    }
    let radius2 = rel.iter().map(|&p| geom::dot(p, p)).fold(0.0, f64::max);
    let len = geom::norm(normal);
    // `len` is twice the projected area; compare with the size of the polygon.
    if !(len.is_finite() && radius2.is_finite()) || len <= 1e-12 * radius2 {
        return None;
    }
    let nz = geom::scale(normal, 1.0 / len);
    // A first axis perpendicular to the normal, from the coordinate axis least aligned with it.
    let k = (0..3).min_by(|&a, &b| nz[a].abs().total_cmp(&nz[b].abs())).unwrap_or(0);
    let mut axis = [0.0; 3];
    axis[k] = 1.0;
    let u = geom::normalize(geom::cross(axis, nz));
    let v = geom::cross(nz, u); // (u, v, n) is right-handed, so the polygon winds counter-clockwise
    let pts = rel.iter().map(|&p| [geom::dot(p, u), geom::dot(p, v)]).collect();
    Some((pts, 1e-12 * radius2))
}

#[inline]
fn cross2(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// How strict the ear test is; relaxed when a whole turn around the polygon finds no ear.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// A strictly convex corner, no other corner inside the triangle or on its border.
    Strict,
    /// A convex or straight corner, no other corner strictly inside the triangle.
    Relaxed,
    /// Whatever corner is most convex (the polygon self-intersects or is numerically degenerate).
    Force,
}

/// Ear clipping of a counter-clockwise polygon `pts` (indices `poly`).
fn ear_clip(poly: &[u32], pts: &[[f64; 2]], eps: f64) -> Vec<[u32; 3]> {
    let n = poly.len();
    let mut prev: Vec<usize> = (0..n).map(|i| (i + n - 1) % n).collect();
    let mut next: Vec<usize> = (0..n).map(|i| (i + 1) % n).collect();
    let mut out = Vec::with_capacity(n - 2);
    let mut remaining = n;
    let mut i = 0;
    let mut misses = 0;
    let mut mode = Mode::Strict;
    // Corner tests left before giving up on proper ears (a simple polygon needs far fewer).
    let mut budget = 4 * n * n;
    while remaining > 3 {
        let b = if mode == Mode::Force { most_convex(i, &next, remaining, pts, &prev) } else { i };
        let (a, c) = (prev[b], next[b]);
        if mode == Mode::Force || is_ear(a, b, c, &next, pts, eps, mode, &mut budget) {
            out.push([poly[a], poly[b], poly[c]]);
            next[a] = c;
            prev[c] = a;
            remaining -= 1;
            i = c;
            misses = 0;
            if budget > 0 {
                mode = Mode::Strict;
            }
        } else if budget == 0 {
            mode = Mode::Force;
        } else {
            i = c;
            misses += 1;
            if misses >= remaining {
                misses = 0;
                mode = if mode == Mode::Strict { Mode::Relaxed } else { Mode::Force };
            }
        }
    }
    out.push([poly[prev[i]], poly[i], poly[next[i]]]);
    out
}

fn most_convex(start: usize, next: &[usize], remaining: usize, pts: &[[f64; 2]], prev: &[usize]) -> usize {
    let mut best = start;
    let mut best_cross = f64::NEG_INFINITY;
    let mut j = start;
    for _ in 0..remaining {
        let c = cross2(pts[prev[j]], pts[j], pts[next[j]]);
        if c > best_cross {
            best_cross = c;
            best = j;
        }
        j = next[j];
    }
    best
}

#[allow(clippy::too_many_arguments)]
fn is_ear(
    a: usize,
    b: usize,
    c: usize,
    next: &[usize],
    pts: &[[f64; 2]],
    eps: f64,
    mode: Mode,
    budget: &mut usize,
) -> bool {
    let (pa, pb, pc) = (pts[a], pts[b], pts[c]);
    let turn = cross2(pa, pb, pc);
    let convex = match mode {
        Mode::Strict => turn > eps,
        _ => turn > -eps,
    };
    if !convex {
        return false;
    }
    // No other corner may lie in the triangle (corners on a, b or c themselves do not count).
    let mut j = next[c];
    while j != a {
        if *budget == 0 {
            return false;
        }
        *budget -= 1;
        let p = pts[j];
        if p != pa && p != pb && p != pc {
            let (d0, d1, d2) = (cross2(pa, pb, p), cross2(pb, pc, p), cross2(pc, pa, p));
            let inside = match mode {
                Mode::Strict => d0 >= -eps && d1 >= -eps && d2 >= -eps,
                _ => d0 > eps && d1 > eps && d2 > eps,
            };
            if inside {
                return false;
            }
        }
        j = next[j];
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Signed area of a polygon in the xy plane.
    fn shoelace(p: &[[f32; 3]]) -> f64 {
        let n = p.len();
        (0..n)
            .map(|i| {
                let (a, b) = (p[i], p[(i + 1) % n]);
                a[0] as f64 * b[1] as f64 - b[0] as f64 * a[1] as f64
            })
            .sum::<f64>()
            / 2.0
    }

    /// Signed area of a triangle in the xy plane.
    fn tri_area(p: &[[f32; 3]], t: [u32; 3]) -> f64 {
        let [a, b, c] = t.map(|i| geom::to64(p[i as usize]));
        geom::triangle_cross(a, b, c)[2] / 2.0
    }

    /// Even-odd point in polygon (xy plane).
    fn inside(p: &[[f32; 3]], q: [f64; 2]) -> bool {
        let n = p.len();
        let mut inside = false;
        for i in 0..n {
            let (a, b) = (p[i], p[(i + 1) % n]);
            let (ax, ay, bx, by) = (a[0] as f64, a[1] as f64, b[0] as f64, b[1] as f64);
            if (ay > q[1]) != (by > q[1]) && q[0] < ax + (q[1] - ay) * (bx - ax) / (by - ay) {
                inside = !inside;
            }
        }
        inside
    }

    /// n - 2 triangles, all with the polygon's orientation, areas adding up, centroids inside.
    fn check_planar(p: &[[f32; 3]]) {
        let poly: Vec<u32> = (0..p.len() as u32).collect();
        let tris = triangulate_polygon(p, &poly);
        assert_eq!(tris.len(), p.len() - 2);
        let area = shoelace(p);
        let sum: f64 = tris.iter().map(|&t| tri_area(p, t)).sum();
        assert!((sum - area).abs() < 1e-5 * area.abs(), "area {sum} vs {area}");
        for &t in &tris {
            let a = tri_area(p, t);
            assert!(a * area.signum() >= -1e-9, "triangle {t:?} is flipped");
            let c = t.iter().fold([0.0; 2], |acc, &i| {
                [acc[0] + p[i as usize][0] as f64 / 3.0, acc[1] + p[i as usize][1] as f64 / 3.0]
            });
            if a.abs() > 1e-9 {
                assert!(inside(p, c), "triangle {t:?} lies outside the polygon");
            }
        }
    }

    fn l_shape() -> Vec<[f32; 3]> {
        vec![[0., 0., 0.], [2., 0., 0.], [2., 1., 0.], [1., 1., 0.], [1., 2., 0.], [0., 2., 0.]]
    }

    fn star(points: usize) -> Vec<[f32; 3]> {
        (0..2 * points)
            .map(|i| {
                let r = if i % 2 == 0 { 1.0 } else { 0.4 };
                let t = std::f64::consts::PI * i as f64 / points as f64;
                [(r * t.cos()) as f32, (r * t.sin()) as f32, 0.0]
            })
            .collect()
    }

    #[test]
    fn triangle_is_returned_as_is() {
        let p = [[0.; 3], [1., 0., 0.], [0., 1., 0.]];
        assert_eq!(triangulate_polygon(&p, &[2, 0, 1]), vec![[2, 0, 1]]);
    }

    #[test]
    fn too_few_corners() {
        let p = [[0.; 3], [1., 0., 0.]];
        assert!(triangulate_polygon(&p, &[0, 1]).is_empty());
        assert!(triangulate_polygon(&p, &[]).is_empty());
        assert!(triangulate_polygon(&p, &[0, 1, 1, 0]).is_empty());
    }

    #[test]
    fn l_shape_and_star() {
        check_planar(&l_shape());
        let mut l = l_shape();
        l.reverse();
        check_planar(&l);
        check_planar(&star(5));
        check_planar(&star(12));
        let mut s = star(7);
        s.rotate_left(3);
        s.reverse();
        check_planar(&s);
    }

    #[test]
    fn collinear_corners() {
        // A unit square with a corner in the middle of every side.
        let p = [
            [0., 0., 0.],
            [0.5, 0., 0.],
            [1., 0., 0.],
            [1., 0.5, 0.],
            [1., 1., 0.],
            [0.5, 1., 0.],
            [0., 1., 0.],
            [0., 0.5, 0.],
        ];
        check_planar(&p);
        // No degenerate triangle was needed.
        let tris = triangulate_polygon(&p, &(0..8).collect::<Vec<_>>());
        assert!(tris.iter().all(|&t| tri_area(&p, t) > 1e-6));
    }

    #[test]
    fn comb_polygon() {
        // A comb: many reflex corners.
        let mut p = vec![[0., 0., 0.], [7., 0., 0.]];
        for k in (0..7).rev() {
            let x = k as f32;
            p.push([x + 1.0, 3.0, 0.0]);
            p.push([x + 0.5, 1.0, 0.0]);
        }
        p.pop();
        p.push([0.0, 3.0, 0.0]);
        check_planar(&p);
    }

    #[test]
    fn orientation_in_3d_is_kept() {
        // The L shape on a tilted plane, both windings: every triangle normal agrees with the polygon's.
        let rot = |p: [f32; 3]| -> [f32; 3] {
            let (c, s) = (0.6f32, 0.8f32);
            [p[0], c * p[1] - s * p[2], s * p[1] + c * p[2] + 3.0]
        };
        let pts: Vec<[f32; 3]> = l_shape().into_iter().map(rot).collect();
        for reverse in [false, true] {
            let mut poly: Vec<u32> = (0..6).collect();
            if reverse {
                poly.reverse();
            }
            let tris = triangulate_polygon(&pts, &poly);
            assert_eq!(tris.len(), 4);
            // Polygon normal by Newell, compared to each triangle's.
            let mut nrm = [0.0; 3];
            for i in 0..6 {
                let (a, b) = (geom::to64(pts[poly[i] as usize]), geom::to64(pts[poly[(i + 1) % 6] as usize]));
                nrm = geom::add(nrm, geom::cross(a, b));
            }
            let mut area = 0.0;
            for t in tris {
                let [a, b, c] = t.map(|i| geom::to64(pts[i as usize]));
                let tn = geom::triangle_cross(a, b, c);
                assert!(geom::dot(tn, nrm) > 0.0, "triangle {t:?} is flipped");
                area += geom::norm(tn) / 2.0;
            }
            assert!((area - 3.0).abs() < 1e-5);
        }
    }

    #[test]
    fn degenerate_falls_back_to_a_fan() {
        let p = [[0.; 3], [1., 0., 0.], [2., 0., 0.], [3., 0., 0.]];
        assert_eq!(triangulate_polygon(&p, &[0, 1, 2, 3]), vec![[0, 1, 2], [0, 2, 3]]);
        let same = [[1.0f32; 3]; 5];
        assert_eq!(triangulate_polygon(&same, &[0, 1, 2, 3, 4]).len(), 3);
        // Out-of-range indices do not panic.
        assert_eq!(triangulate_polygon(&p, &[0, 1, 9, 3]), vec![[0, 1, 9], [0, 9, 3]]);
        // Non-finite positions do not panic either.
        let nan = [[f32::NAN; 3], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.]];
        assert_eq!(triangulate_polygon(&nan, &[0, 1, 2, 3]).len(), 2);
    }

    #[test]
    fn self_intersecting_still_gives_n_minus_2() {
        // A bow tie and a pentagram (edges crossing).
        let bow = [[0., 0., 0.], [1., 1., 0.], [1., 0., 0.], [0., 1., 0.]];
        assert_eq!(triangulate_polygon(&bow, &[0, 1, 2, 3]).len(), 2);
        let penta: Vec<[f32; 3]> = (0..5)
            .map(|i| {
                let t = std::f64::consts::TAU * (2 * i) as f64 / 5.0;
                [t.cos() as f32, t.sin() as f32, 0.0]
            })
            .collect();
        assert_eq!(triangulate_polygon(&penta, &[0, 1, 2, 3, 4]).len(), 3);
    }

    #[test]
    fn big_polygons_are_bounded() {
        // A zig-zag self-intersecting polygon of 3000 corners: finishes, n - 2 triangles.
        let n = 3000;
        let p: Vec<[f32; 3]> = (0..n)
            .map(|i| {
                let t = std::f64::consts::TAU * (i * 1499 % n) as f64 / n as f64;
                [t.cos() as f32, t.sin() as f32, 0.0]
            })
            .collect();
        let poly: Vec<u32> = (0..n as u32).collect();
        assert_eq!(triangulate_polygon(&p, &poly).len(), n - 2);
        // Past the limit: a fan.
        let n = MAX_EAR_CLIP_CORNERS + 1;
        let circle: Vec<[f32; 3]> = (0..n)
            .map(|i| {
                let t = std::f64::consts::TAU * i as f64 / n as f64;
                [t.cos() as f32, t.sin() as f32, 0.0]
            })
            .collect();
        let poly: Vec<u32> = (0..n as u32).collect();
        let tris = triangulate_polygon(&circle, &poly);
        assert_eq!(tris.len(), n - 2);
        assert_eq!(tris[5], [0, 6, 7]);
    }

    proptest! {
        /// Star-shaped polygons around the origin (random radii, sorted angles).
        #[test]
        fn random_star_shaped(radii in proptest::collection::vec(0.2f64..2.0, 4..40), twist in 0.0f64..6.3) {
            let n = radii.len();
            let p: Vec<[f32; 3]> = radii
                .iter()
                .enumerate()
                .map(|(i, r)| {
                    let t = twist + std::f64::consts::TAU * i as f64 / n as f64;
                    [(r * t.cos()) as f32, (r * t.sin()) as f32, 0.0]
                })
                .collect();
            check_planar(&p);
        }
    }
}

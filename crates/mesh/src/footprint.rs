//! A shape's footprint on the ground plane (the internal frame's `xy`, z up) and the turn about the
//! up axis that makes its bounding rectangle smallest.
//!
//! Low-poly assets are modelled square to the axes: a box, a building or a chair seen from above has
//! its smallest bounding rectangle along its own walls. [`Footprint::smallest_turn`] finds that
//! rectangle (it has a side on an edge of the convex hull), so a shape turned by any yaw can be
//! turned back onto the axes, up to a quarter turn.

use crate::geom::{turn_about_z, Aabb, V3};

/// What a shape looks like from above for turning it about the up axis: the convex hull of its
/// points' `xy` projections, and their height range.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Footprint {
    /// The hull, counter-clockwise, without collinear points (fewer than three for a line or a
    /// point seen from above).
    hull: Vec<[f64; 2]>,
    /// The lowest and highest `z` (`+∞, −∞` for no points).
    z: (f64, f64),
}

impl Footprint {
    /// The footprint of the finite points among `points`.
    pub fn of<I: IntoIterator<Item = V3>>(points: I) -> Footprint {
        let mut z = (f64::INFINITY, f64::NEG_INFINITY);
        let mut xy = Vec::new();
        for p in points.into_iter().filter(|p| p.iter().all(|c| c.is_finite())) {
            z = (z.0.min(p[2]), z.1.max(p[2]));
            xy.push([p[0], p[1]]);
        }
        Footprint { hull: convex_hull_xy(xy), z }
    }

    /// The yaw `θ ∈ [0, π/2)` (radians, counter-clockwise about +z) of the smallest-area rectangle
    /// that holds the footprint: turning the shape by `−θ` ([`turn_about_z`]) puts that rectangle's
    /// sides on the axes. `θ` is 0 when the axis-aligned rectangle is within a relative `1e-6` of
    /// the smallest (a shape already square to the axes stays as it is), and for a footprint that is
    /// a point or a line.
    pub fn smallest_turn(&self) -> f64 {
        if self.hull.len() < 3 {
            return 0.0;
        }
        let axis_aligned = rectangle_area(&self.hull, 0.0);
        let mut best = (axis_aligned, 0.0);
        for (i, a) in self.hull.iter().enumerate() {
            let b = self.hull[(i + 1) % self.hull.len()];
            let theta = (b[1] - a[1]).atan2(b[0] - a[0]).rem_euclid(std::f64::consts::FRAC_PI_2);
            let area = rectangle_area(&self.hull, theta);
            if area < best.0 {
                best = (area, theta);
            }
        }
        if best.0 >= axis_aligned * (1.0 - 1e-6) {
            return 0.0;
        }
        best.1
    }

    /// The bounding box of the shape turned by `angle` about the z axis (empty for no points).
    pub fn turned_box(&self, angle: f64) -> Aabb {
        let mut b = Aabb::from_points(self.hull.iter().map(|&[x, y]| turn_about_z([x, y, 0.0], angle)));
        if self.z.0 <= self.z.1 && !b.is_empty() {
            (b.min[2], b.max[2]) = self.z;
        }
        b
    }
}

/// The area of the rectangle with sides along `θ` and `θ + π/2` that holds `hull`.
fn rectangle_area(hull: &[[f64; 2]], theta: f64) -> f64 {
    let (s, c) = theta.sin_cos();
    let (mut u0, mut u1, mut v0, mut v1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for p in hull {
        let (u, v) = (c * p[0] + s * p[1], -s * p[0] + c * p[1]);
        (u0, u1, v0, v1) = (u0.min(u), u1.max(u), v0.min(v), v1.max(v));
    }
    (u1 - u0) * (v1 - v0)
}

/// The convex hull of `pts` counter-clockwise (Andrew's monotone chain), without collinear points.
fn convex_hull_xy(mut pts: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    // The lower chain left to right, then the upper chain right to left; each drops its last point,
    // which starts the other.
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(pts.len() + 1);
    let upper: Vec<[f64; 2]> = pts.iter().rev().copied().collect();
    for chain in [&pts, &upper] {
        let first = hull.len();
        for &p in chain {
            while hull.len() >= first + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::FRAC_PI_2;

    /// The corners of a `w × d × h` box centred at `(cx, cy)`, turned by `yaw`.
    fn box_corners(w: f64, d: f64, yaw: f64, (cx, cy): (f64, f64)) -> Vec<V3> {
        let mut v = Vec::new();
        for (x, y, z) in [(-1., -1., 0.), (1., -1., 0.), (1., 1., 0.), (-1., 1., 0.), (-1., -1., 1.), (1., 1., 1.)] {
            let p = turn_about_z([x * w / 2.0, y * d / 2.0, z], yaw);
            v.push([p[0] + cx, p[1] + cy, p[2]]);
        }
        v
    }

    fn turn_of(points: impl IntoIterator<Item = V3>) -> f64 {
        Footprint::of(points).smallest_turn()
    }

    /// Distance between two angles modulo a quarter turn.
    fn quarter_gap(a: f64, b: f64) -> f64 {
        let d = (a - b).rem_euclid(FRAC_PI_2);
        d.min(FRAC_PI_2 - d)
    }

    #[test]
    fn the_hull_drops_inner_and_collinear_points() {
        let square = vec![[0., 0.], [1., 0.], [0.5, 0.], [1., 1.], [0., 1.], [0.5, 0.5], [0., 0.]];
        assert_eq!(convex_hull_xy(square), vec![[0., 0.], [1., 0.], [1., 1.], [0., 1.]]);
        assert_eq!(convex_hull_xy(vec![[0., 0.], [1., 1.], [2., 2.]]).len(), 2);
    }

    #[test]
    fn no_points_have_an_empty_box() {
        assert!(Footprint::of([]).turned_box(0.3).is_empty());
        let line = Footprint::of([[0., 0., 1.], [2., 0., 3.]]).turned_box(std::f64::consts::FRAC_PI_2);
        assert!((line.min[1] - 0.0).abs() < 1e-12 && (line.max[1] - 2.0).abs() < 1e-12, "{line:?}");
        assert_eq!((line.min[2], line.max[2]), (1.0, 3.0));
    }

    #[test]
    fn degenerate_footprints_turn_nothing() {
        assert_eq!(turn_of([]), 0.0);
        assert_eq!(turn_of([[1., 2., 3.], [1., 2., 5.]]), 0.0); // one point seen from above
        assert_eq!(turn_of([[0., 0., 0.], [1., 1., 0.], [2., 2., 1.]]), 0.0); // a line
        assert_eq!(turn_of([[f64::NAN, 0., 0.], [1., 0., 0.], [0., 1., 0.]]), 0.0);
    }

    #[test]
    fn square_footprints_stay_and_a_regular_polygon_turns_to_an_edge() {
        assert_eq!(turn_of(box_corners(2.0, 0.5, 0.0, (3.0, -1.0))), 0.0);
        assert_eq!(turn_of(box_corners(2.0, 0.5, FRAC_PI_2, (0.0, 0.0))), 0.0);
        // A regular 16-gon's smallest rectangle has its sides on edges: with edges facing the axes
        // it stays; with a corner on the x axis it turns by half an edge's angle, π/16 (mod π/8).
        let ring = |phase: f64| -> Vec<V3> {
            (0..16).map(|k| turn_about_z([1.0, 0.0, 0.0], phase + k as f64 * FRAC_PI_2 / 4.0)).collect()
        };
        assert_eq!(turn_of(ring(FRAC_PI_2 / 8.0)), 0.0);
        // (Any edge will do: the polygon repeats every π/8.)
        let theta = turn_of(ring(0.0));
        let gap = (theta - FRAC_PI_2 / 8.0).rem_euclid(FRAC_PI_2 / 4.0);
        assert!(gap.min(FRAC_PI_2 / 4.0 - gap) < 1e-9, "{theta}");
    }

    proptest! {
        #[test]
        fn a_turned_box_is_found_up_to_a_quarter_turn(
            w in 0.2f64..3.0, d in 0.2f64..3.0, yaw in -7.0f64..7.0, cx in -5.0f64..5.0, cy in -5.0f64..5.0,
        ) {
            // A square footprint has the same area at every turn that is a multiple of π/2, and a
            // nearly square one nearly so: keep the sides apart, and the turn clear of the axes.
            prop_assume!((w / d - 1.0).abs() > 0.05);
            prop_assume!(quarter_gap(yaw, 0.0) > 1e-3);
            let theta = turn_of(box_corners(w, d, yaw, (cx, cy)));
            prop_assert!((0.0..FRAC_PI_2).contains(&theta));
            prop_assert!(quarter_gap(theta, yaw) < 1e-9, "θ {theta} for yaw {yaw}");
            // Turned back by −θ, the box is square to the axes: its footprint area is w·d.
            let back: Vec<V3> = box_corners(w, d, yaw, (cx, cy)).into_iter().map(|p| turn_about_z(p, -theta)).collect();
            let hull = convex_hull_xy(back.iter().map(|p| [p[0], p[1]]).collect());
            prop_assert!((rectangle_area(&hull, 0.0) - w * d).abs() < 1e-9 * (1.0 + w * d));
            // The footprint's own turned box is the box of the turned corners, heights included.
            let b = Footprint::of(box_corners(w, d, yaw, (cx, cy))).turned_box(-theta);
            prop_assert_eq!((b.min[2], b.max[2]), (0.0, 1.0));
            let e = b.extent();
            prop_assert!((e[0] * e[1] - w * d).abs() < 1e-9 * (1.0 + w * d), "{:?}", e);
        }
    }
}

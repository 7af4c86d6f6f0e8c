//! A small builder for closed low-poly parts, the 2D ear clipper their flat polygons need, and the
//! parameter recorder [`Draw`] every family draws its random parameters from.
//!
//! Everything here works in f64; the generator converts to the f32 [`Mesh`](crate::Mesh) at the very end.
//! Every constructor returns a *closed, consistently outward-oriented* [`Part`]: each face is
//! counter-clockwise seen from outside, vertices are shared between the faces that meet at them, and
//! flat polygons are split into the minimal `n - 2` triangles.

use std::collections::HashMap;
use std::f64::consts::{PI, TAU};

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde_json::{Map, Value};

use crate::geom::{self, V3};

/// A point of a planar outline or of a lathe profile (`[r, z]`).
pub(crate) type P2 = [f64; 2];

/// One closed part of a shape, under construction.
#[derive(Clone, Debug, Default)]
pub(crate) struct Part {
    pub(crate) verts: Vec<V3>,
    pub(crate) faces: Vec<[u32; 3]>,
}

impl Part {
    /// Add a vertex and return its index.
    pub(crate) fn vertex(&mut self, p: V3) -> u32 {
        self.verts.push(p);
        (self.verts.len() - 1) as u32
    }

    /// Add triangle `(a, b, c)`, counter-clockwise seen from outside.
    pub(crate) fn tri(&mut self, a: u32, b: u32, c: u32) {
        debug_assert!(a != b && b != c && a != c, "degenerate triangle {a} {b} {c}");
        self.faces.push([a, b, c]);
    }

    /// Add triangle `(a, b, c)`, flipped if needed so that its normal points away from `inside`.
    /// Only for convex parts, where every face sees `inside` from behind.
    pub(crate) fn tri_outward(&mut self, a: u32, b: u32, c: u32, inside: V3) {
        let [pa, pb, pc] = [a, b, c].map(|i| self.verts[i as usize]);
        let n = geom::triangle_cross(pa, pb, pc);
        let centroid = geom::scale(geom::add(geom::add(pa, pb), pc), 1.0 / 3.0);
        if geom::dot(n, geom::sub(centroid, inside)) >= 0.0 {
            self.tri(a, b, c);
        } else {
            self.tri(a, c, b);
        }
    }

    /// Add the planar quad `a b c d` (counter-clockwise seen from outside) as two triangles, split
    /// along its shorter diagonal (`a`–`c` on a tie).
    pub(crate) fn quad(&mut self, a: u32, b: u32, c: u32, d: u32) {
        let p = |i: u32| self.verts[i as usize];
        let ac = geom::norm(geom::sub(p(a), p(c)));
        let bd = geom::norm(geom::sub(p(b), p(d)));
        if ac <= bd * (1.0 + 1e-9) {
            self.tri(a, b, c);
            self.tri(a, c, d);
        } else {
            self.tri(a, b, d);
            self.tri(b, c, d);
        }
    }

    /// Add the planar simple polygon `ring` (counter-clockwise seen from outside) as `n - 2` triangles:
    /// a fan when it is convex, ear clipping otherwise.
    pub(crate) fn polygon(&mut self, ring: &[u32]) {
        let pts: Vec<V3> = ring.iter().map(|&i| self.verts[i as usize]).collect();
        let (u, v) = plane_basis(newell_normal(&pts));
        let flat: Vec<P2> = pts.iter().map(|&p| [geom::dot(p, u), geom::dot(p, v)]).collect();
        for [a, b, c] in triangulate(&flat) {
            self.tri(ring[a], ring[b], ring[c]);
        }
    }

    /// Like [`Part::polygon`], but reverses `ring` first if it faces `inside` (convex parts only).
    pub(crate) fn polygon_outward(&mut self, ring: &[u32], inside: V3) {
        let pts: Vec<V3> = ring.iter().map(|&i| self.verts[i as usize]).collect();
        let n = newell_normal(&pts);
        let centroid = geom::scale(pts.iter().fold([0.0; 3], |s, &p| geom::add(s, p)), 1.0 / pts.len() as f64);
        if geom::dot(n, geom::sub(centroid, inside)) >= 0.0 {
            self.polygon(ring);
        } else {
            let rev: Vec<u32> = ring.iter().rev().copied().collect();
            self.polygon(&rev);
        }
    }

    /// Apply `f` to every vertex. `f` must preserve orientation (a rotation, a positive scale, a
    /// translation or a composition of them), otherwise the winding would turn inward.
    pub(crate) fn map(mut self, f: impl Fn(V3) -> V3) -> Part {
        for v in &mut self.verts {
            *v = f(*v);
        }
        self
    }

    pub(crate) fn translate(self, t: V3) -> Part {
        self.map(|p| geom::add(p, t))
    }

    /// Scale each axis by a positive factor.
    pub(crate) fn scale(self, s: V3) -> Part {
        debug_assert!(s.iter().all(|&k| k > 0.0), "a non-positive scale would flip or flatten the part");
        self.map(|p| [p[0] * s[0], p[1] * s[1], p[2] * s[2]])
    }

    /// Rotate about the z axis by `angle` radians (counter-clockwise seen from above).
    pub(crate) fn rotate_z(self, angle: f64) -> Part {
        self.map(|p| geom::turn_about_z(p, angle))
    }

    /// Stand a part built lying on the xy plane up: `(x, y, z) → (x, −z, y)`, a rotation of +90° about
    /// x. An outline drawn in (x, y) and extruded along z ends up drawn in (x, z), extruded along −y.
    pub(crate) fn standing(self) -> Part {
        self.map(|p| [p[0], -p[2], p[1]])
    }

    /// Lay a part built along z down along x: `(x, y, z) → (z, x, y)` (a cyclic axis permutation, so a
    /// rotation). An outline drawn in (x, y) ends up drawn in (y, z) and extruded along x.
    pub(crate) fn along_x(self) -> Part {
        self.map(|p| [p[2], p[0], p[1]])
    }
}

/// Newell's normal of a planar polygon: its direction is the normal of the counter-clockwise side.
fn newell_normal(pts: &[V3]) -> V3 {
    let mut n = [0.0; 3];
    for (i, &a) in pts.iter().enumerate() {
        let b = pts[(i + 1) % pts.len()];
        n[0] += (a[1] - b[1]) * (a[2] + b[2]);
        n[1] += (a[2] - b[2]) * (a[0] + b[0]);
        n[2] += (a[0] - b[0]) * (a[1] + b[1]);
    }
    n
}

/// An orthonormal basis `(u, v)` of the plane with normal `n`, with `u × v` along `n`, so that a polygon
/// counter-clockwise about `n` stays counter-clockwise in `(u, v)` coordinates.
fn plane_basis(n: V3) -> (V3, V3) {
    let n = geom::normalize(n);
    let helper = if n[0].abs() < 0.9 { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
    let u = geom::normalize(geom::cross(n, helper));
    (u, geom::cross(n, u))
}

#[inline]
fn cross2(o: P2, a: P2, b: P2) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Signed area of a 2D polygon (positive when counter-clockwise).
pub(crate) fn signed_area(pts: &[P2]) -> f64 {
    let n = pts.len();
    0.5 * (0..n).map(|i| pts[i][0] * pts[(i + 1) % n][1] - pts[(i + 1) % n][0] * pts[i][1]).sum::<f64>()
}

/// Triangulate a simple counter-clockwise polygon into `n - 2` counter-clockwise triangles: a fan from
/// the first corner when it is strictly convex (as modelling tools fill a cylinder's cap), otherwise
/// ear clipping followed by Delaunay edge flips (the "beauty" fill of modelling tools, which avoids
/// fans of slivers on outlines such as a staircase's side).
pub(crate) fn triangulate(pts: &[P2]) -> Vec<[usize; 3]> {
    let n = pts.len();
    assert!(n >= 3, "a polygon needs at least 3 corners");
    let convex = (0..n).all(|i| cross2(pts[(i + n - 1) % n], pts[i], pts[(i + 1) % n]) > 0.0);
    if convex {
        (1..n - 1).map(|i| [0, i, i + 1]).collect()
    } else {
        let mut tris = ear_clip(pts);
        delaunay_flips(pts, &mut tris);
        tris
    }
}

/// Lawson's flips towards the constrained Delaunay triangulation: while some interior diagonal has the
/// opposite corner of its neighbour strictly inside a triangle's circumcircle (and the quad around it
/// is convex), flip it. Boundary edges belong to one triangle only and never flip. Cocircular
/// corners (a rectangle's) are left as they are.
fn delaunay_flips(pts: &[P2], tris: &mut [[usize; 3]]) {
    let scale = pts.iter().fold(0.0f64, |m, p| m.max(p[0].abs()).max(p[1].abs())).max(f64::MIN_POSITIVE);
    let eps = 1e-9 * scale.powi(4);
    for _ in 0..tris.len() * tris.len() + 1 {
        // Directed edge → (triangle, corner opposite the edge), in a deterministic order.
        let mut edges = std::collections::BTreeMap::new();
        for (t, tri) in tris.iter().enumerate() {
            for k in 0..3 {
                edges.insert((tri[k], tri[(k + 1) % 3]), (t, tri[(k + 2) % 3]));
            }
        }
        let flip = edges.iter().find_map(|(&(a, b), &(t0, c))| {
            let &(t1, d) = edges.get(&(b, a))?;
            let convex = cross2(pts[c], pts[a], pts[d]) > 0.0 && cross2(pts[d], pts[b], pts[c]) > 0.0;
            (convex && in_circle(pts[a], pts[b], pts[c], pts[d]) > eps).then_some((t0, t1, [c, a, d], [d, b, c]))
        });
        match flip {
            Some((t0, t1, n0, n1)) => {
                tris[t0] = n0;
                tris[t1] = n1;
            }
            None => return,
        }
    }
}

/// Positive when `d` lies inside the circumcircle of the counter-clockwise triangle `abc`.
fn in_circle(a: P2, b: P2, c: P2, d: P2) -> f64 {
    let r = |p: P2| [p[0] - d[0], p[1] - d[1], (p[0] - d[0]).powi(2) + (p[1] - d[1]).powi(2)];
    let (a, b, c) = (r(a), r(b), r(c));
    a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) + a[2] * (b[0] * c[1] - b[1] * c[0])
}

/// Ear clipping of a simple counter-clockwise polygon (no repeated points, no three consecutive
/// collinear corners). Of all valid ears it clips the best-shaped one first, which gives the tidy
/// triangulations an artist would draw (a star's points first, then its convex core).
pub(crate) fn ear_clip(pts: &[P2]) -> Vec<[usize; 3]> {
    let n = pts.len();
    let (lo, hi) = pts.iter().fold(([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]), |(lo, hi), p| {
        ([lo[0].min(p[0]), lo[1].min(p[1])], [hi[0].max(p[0]), hi[1].max(p[1])])
    });
    let diag2 = (hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2);
    let eps = 1e-12 * diag2;
    let mut ring: Vec<usize> = (0..n).collect();
    let mut out = Vec::with_capacity(n - 2);
    while ring.len() > 3 {
        let m = ring.len();
        let corner = |i: usize| (ring[(i + m - 1) % m], ring[i], ring[(i + 1) % m]);
        let mut best: Option<(usize, f64)> = None;
        for i in 0..m {
            let (ia, ib, ic) = corner(i);
            let (a, b, c) = (pts[ia], pts[ib], pts[ic]);
            if cross2(a, b, c) <= eps {
                continue; // reflex or flat corner: not an ear
            }
            let blocked =
                ring.iter().any(|&j| j != ia && j != ib && j != ic && in_closed_triangle(pts[j], a, b, c, eps));
            if blocked {
                continue;
            }
            let q = triangle_quality(a, b, c);
            if best.is_none_or(|(_, bq)| q > bq) {
                best = Some((i, q));
            }
        }
        // A simple polygon always has an ear; the fallback only guards against rounding trouble.
        let i = best.map(|(i, _)| i).unwrap_or_else(|| {
            (0..m)
                .max_by(|&x, &y| {
                    let (a, b, c) = corner(x);
                    let (d, e, f) = corner(y);
                    cross2(pts[a], pts[b], pts[c]).total_cmp(&cross2(pts[d], pts[e], pts[f]))
                })
                .expect("non-empty ring")
        });
        let (ia, ib, ic) = corner(i);
        out.push([ia, ib, ic]);
        ring.remove(i);
    }
    out.push([ring[0], ring[1], ring[2]]);
    out
}

/// Whether `p` is inside or on the counter-clockwise triangle `abc`.
fn in_closed_triangle(p: P2, a: P2, b: P2, c: P2, eps: f64) -> bool {
    cross2(a, b, p) >= -eps && cross2(b, c, p) >= -eps && cross2(c, a, p) >= -eps
}

/// `4√3 · area / Σ edge²`: 1 for an equilateral triangle, towards 0 for a sliver.
fn triangle_quality(a: P2, b: P2, c: P2) -> f64 {
    let d2 = |p: P2, q: P2| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
    let area = 0.5 * cross2(a, b, c);
    4.0 * 3f64.sqrt() * area / (d2(a, b) + d2(b, c) + d2(c, a))
}

/// The regular `sides`-gon of circumradius `radius`, counter-clockwise, first corner at angle `phase`.
pub(crate) fn ngon(sides: usize, radius: f64, phase: f64) -> Vec<P2> {
    (0..sides)
        .map(|j| {
            let t = phase + TAU * j as f64 / sides as f64;
            [radius * t.cos(), radius * t.sin()]
        })
        .collect()
}

/// The phase that puts an edge of a regular `sides`-gon flat at the bottom (−y side); for 4 and 8
/// sides the edges are then axis-aligned.
pub(crate) fn flat_phase(sides: usize) -> f64 {
    -PI / 2.0 + PI / sides as f64
}

/// A prism over a simple counter-clockwise `outline` between heights `z0 < z1`: `4n − 4` triangles.
pub(crate) fn extrude(outline: &[P2], z0: f64, z1: f64) -> Part {
    debug_assert!(signed_area(outline) > 0.0, "outline must be counter-clockwise");
    debug_assert!(z1 > z0);
    let n = outline.len();
    let mut p = Part::default();
    let bot: Vec<u32> = outline.iter().map(|q| p.vertex([q[0], q[1], z0])).collect();
    let top: Vec<u32> = outline.iter().map(|q| p.vertex([q[0], q[1], z1])).collect();
    let tris = triangulate(outline);
    for &[a, b, c] in &tris {
        p.tri(bot[a], bot[c], bot[b]);
        p.tri(top[a], top[b], top[c]);
    }
    for i in 0..n {
        let j = (i + 1) % n;
        p.quad(bot[i], bot[j], top[j], top[i]);
    }
    p
}

/// The axis-aligned box `[min, max]`: 8 vertices, 12 triangles.
pub(crate) fn cuboid(min: V3, max: V3) -> Part {
    let outline = [[min[0], min[1]], [max[0], min[1]], [max[0], max[1]], [min[0], max[1]]];
    extrude(&outline, min[2], max[2])
}

/// A box of size `size` centred on `(cx, cy)` in the xy plane, from height `z0` up.
pub(crate) fn block(cx: f64, cy: f64, z0: f64, size: V3) -> Part {
    cuboid([cx - size[0] / 2.0, cy - size[1] / 2.0, z0], [cx + size[0] / 2.0, cy + size[1] / 2.0, z0 + size[2]])
}

/// One level of a lathe: a ring of vertices, or a single vertex on the axis.
enum Level {
    Pole(u32),
    Ring(Vec<u32>),
}

fn ring_vertices(p: &mut Part, r: f64, z: f64, sides: usize, phase: f64) -> Vec<u32> {
    (0..sides)
        .map(|j| {
            let t = phase + TAU * j as f64 / sides as f64;
            p.vertex([r * t.cos(), r * t.sin(), z])
        })
        .collect()
}

/// Revolve the open profile `[r, z]` about the z axis with `sides` segments.
///
/// The profile runs from bottom to top with the solid on its left (for a plain cylinder: up the
/// outside). An end with `r == 0` becomes a single pole vertex (a fan of triangles, no degenerate
/// slivers); an end with `r > 0` is closed by a flat cap. Interior points need `r > 0`.
pub(crate) fn revolve(profile: &[P2], sides: usize, phase: f64) -> Part {
    assert!(profile.len() >= 2 && sides >= 3);
    let mut p = Part::default();
    let levels: Vec<Level> = profile
        .iter()
        .enumerate()
        .map(|(i, &[r, z])| {
            if r == 0.0 {
                assert!(i == 0 || i == profile.len() - 1, "only the ends of a profile may lie on the axis");
                Level::Pole(p.vertex([0.0, 0.0, z]))
            } else {
                Level::Ring(ring_vertices(&mut p, r, z, sides, phase))
            }
        })
        .collect();
    if let Level::Ring(bottom) = &levels[0] {
        let rev: Vec<u32> = bottom.iter().rev().copied().collect();
        p.polygon(&rev);
    }
    for w in levels.windows(2) {
        for j in 0..sides {
            let k = (j + 1) % sides;
            match (&w[0], &w[1]) {
                (Level::Ring(a), Level::Ring(b)) => p.quad(a[j], a[k], b[k], b[j]),
                (Level::Pole(o), Level::Ring(b)) => p.tri(*o, b[k], b[j]),
                (Level::Ring(a), Level::Pole(o)) => p.tri(a[j], a[k], *o),
                (Level::Pole(_), Level::Pole(_)) => panic!("two consecutive poles"),
            }
        }
    }
    if let Some(Level::Ring(top)) = levels.last() {
        p.polygon(&top.clone());
    }
    p
}

/// Revolve the closed counter-clockwise profile loop `[r, z]` (all `r > 0`) about the z axis: a torus,
/// a lamp-shade shell or a ring. `2 · n · sides` triangles.
pub(crate) fn revolve_loop(profile: &[P2], sides: usize, phase: f64) -> Part {
    debug_assert!(signed_area(profile) > 0.0, "profile loop must be counter-clockwise in (r, z)");
    let mut p = Part::default();
    let rings: Vec<Vec<u32>> = profile.iter().map(|&[r, z]| ring_vertices(&mut p, r, z, sides, phase)).collect();
    for i in 0..rings.len() {
        let (a, b) = (&rings[i], &rings[(i + 1) % rings.len()]);
        for j in 0..sides {
            let k = (j + 1) % sides;
            p.quad(a[j], a[k], b[k], b[j]);
        }
    }
    p
}

/// A solid of revolution between two radii: cylinder, frustum, or (with `r1 == 0`) cone.
pub(crate) fn frustum(sides: usize, r0: f64, r1: f64, z0: f64, z1: f64, phase: f64) -> Part {
    revolve(&[[r0, z0], [r1, z1]], sides, phase)
}

/// The unit icosphere (a vertex at each pole, as modelling tools build it), subdivided
/// `subdivisions` times: `20 · 4^s` triangles.
pub(crate) fn icosphere(subdivisions: u32) -> Part {
    let mut p = Part::default();
    let (z, r) = (1.0 / 5f64.sqrt(), 2.0 / 5f64.sqrt());
    let top = p.vertex([0.0, 0.0, 1.0]);
    let upper: Vec<u32> = ngon(5, r, 0.0).iter().map(|q| p.vertex([q[0], q[1], z])).collect();
    let lower: Vec<u32> = ngon(5, r, PI / 5.0).iter().map(|q| p.vertex([q[0], q[1], -z])).collect();
    let bottom = p.vertex([0.0, 0.0, -1.0]);
    let o = [0.0; 3];
    for j in 0..5 {
        let k = (j + 1) % 5;
        p.tri_outward(top, upper[j], upper[k], o);
        p.tri_outward(upper[j], lower[j], upper[k], o);
        p.tri_outward(lower[j], lower[k], upper[k], o);
        p.tri_outward(bottom, lower[k], lower[j], o);
    }
    for _ in 0..subdivisions {
        let faces = std::mem::take(&mut p.faces);
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut midpoint = |p: &mut Part, a: u32, b: u32| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                let m = geom::normalize(geom::add(p.verts[a as usize], p.verts[b as usize]));
                p.vertex(m)
            })
        };
        for [a, b, c] in faces {
            let ab = midpoint(&mut p, a, b);
            let bc = midpoint(&mut p, b, c);
            let ca = midpoint(&mut p, c, a);
            p.tri(a, ab, ca);
            p.tri(ab, b, bc);
            p.tri(ca, bc, c);
            p.tri(ab, bc, ca);
        }
    }
    p
}

/// Round to 4 significant digits, for readable parameter records.
fn round_sig(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let k = 3 - x.abs().log10().floor() as i32;
    if k >= 0 {
        let m = 10f64.powi(k);
        (x * m).round() / m
    } else {
        let m = 10f64.powi(-k);
        (x / m).round() * m
    }
}

/// Draws random parameters and records them (rounded to 4 significant digits) under their names.
pub(crate) struct Draw<'a> {
    rng: &'a mut ChaCha8Rng,
    params: Map<String, Value>,
}

impl<'a> Draw<'a> {
    pub(crate) fn new(rng: &'a mut ChaCha8Rng) -> Self {
        Draw { rng, params: Map::new() }
    }

    pub(crate) fn into_params(self) -> Map<String, Value> {
        self.params
    }

    /// Record a derived value.
    pub(crate) fn set(&mut self, name: &str, value: impl Into<Value>) {
        self.params.insert(name.to_owned(), value.into());
    }

    /// Record a derived length (rounded like the drawn ones).
    pub(crate) fn set_f(&mut self, name: &str, value: f64) {
        self.set(name, round_sig(value));
    }

    /// An unrecorded uniform draw in `[lo, hi)` (for noise and per-item jitter).
    pub(crate) fn raw(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.rng.random::<f64>()
    }

    /// Uniform in `[lo, hi)`.
    pub(crate) fn uniform(&mut self, name: &str, lo: f64, hi: f64) -> f64 {
        let x = self.raw(lo, hi);
        self.set_f(name, x);
        x
    }

    /// Log-uniform in `[lo, hi)` (both positive): every ratio is as likely, as suits sizes.
    pub(crate) fn log_uniform(&mut self, name: &str, lo: f64, hi: f64) -> f64 {
        let x = self.raw(lo.ln(), hi.ln()).exp();
        self.set_f(name, x);
        x
    }

    /// Uniform integer in `lo..=hi`.
    pub(crate) fn int(&mut self, name: &str, lo: usize, hi: usize) -> usize {
        let x = self.rng.random_range(lo..=hi);
        self.set(name, x);
        x
    }

    /// One of `options`, uniformly (repeat an option to weight it).
    pub(crate) fn pick<T: Copy + Into<Value>>(&mut self, name: &str, options: &[T]) -> T {
        let x = options[self.rng.random_range(0..options.len())];
        self.set(name, x);
        x
    }

    /// One of the named `options`, with the given relative weights.
    pub(crate) fn variant(&mut self, name: &str, options: &[(&'static str, f64)]) -> &'static str {
        let total: f64 = options.iter().map(|o| o.1).sum();
        let mut x = self.raw(0.0, total);
        let mut chosen = options[options.len() - 1].0;
        for &(label, w) in options {
            if x < w {
                chosen = label;
                break;
            }
            x -= w;
        }
        self.set(name, chosen);
        chosen
    }

    /// True with probability `p`.
    pub(crate) fn chance(&mut self, name: &str, p: f64) -> bool {
        let x = self.rng.random_bool(p.clamp(0.0, 1.0));
        self.set(name, x);
        x
    }

    /// An unrecorded fair coin.
    pub(crate) fn coin(&mut self) -> bool {
        self.rng.random_bool(0.5)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_triangulation(pts: &[P2]) {
        let tris = triangulate(pts);
        assert_eq!(tris.len(), pts.len() - 2);
        let total: f64 = tris.iter().map(|&[a, b, c]| 0.5 * cross2(pts[a], pts[b], pts[c])).sum();
        assert!((total - signed_area(pts)).abs() < 1e-9 * signed_area(pts), "triangles must tile the polygon");
        for &[a, b, c] in &tris {
            assert!(cross2(pts[a], pts[b], pts[c]) > 0.0, "triangle {a} {b} {c} is not counter-clockwise");
        }
    }

    #[test]
    fn ear_clipper_handles_non_convex_outlines() {
        let l = [[0., 0.], [3., 0.], [3., 1.], [1., 1.], [1., 3.], [0., 3.]];
        let u = [[0., 0.], [3., 0.], [3., 2.], [2., 2.], [2., 1.], [1., 1.], [1., 2.], [0., 2.]];
        let comb = [
            [0., 0.],
            [5., 0.],
            [5., 2.],
            [4., 2.],
            [4., 1.],
            [3., 1.],
            [3., 2.],
            [2., 2.],
            [2., 1.],
            [1., 1.],
            [1., 2.],
            [0., 2.],
        ];
        let star: Vec<P2> = (0..10)
            .map(|i| {
                let t = PI / 2.0 + PI * i as f64 / 5.0;
                let r = if i % 2 == 0 { 1.0 } else { 0.4 };
                [r * t.cos(), r * t.sin()]
            })
            .collect();
        for poly in [&l[..], &u[..], &comb[..], &star[..]] {
            check_triangulation(poly);
        }
        // The star's points are clipped as ears, leaving its convex pentagon core.
        let tris = triangulate(&star);
        let tips = tris.iter().filter(|t| t.iter().filter(|&&i| i % 2 == 0).count() == 1).count();
        assert_eq!(tips, 5);
    }

    #[test]
    fn staircase_sides_are_delaunay() {
        // A 6-step solid staircase profile: ear clipping alone leaves slivers; the flips remove them.
        let (s, run, rise) = (6usize, 0.3, 0.18);
        let mut pts = vec![[0.0, 0.0], [s as f64 * run, 0.0], [s as f64 * run, s as f64 * rise]];
        for i in (0..s).rev() {
            pts.push([i as f64 * run, (i + 1) as f64 * rise]);
            if i > 0 {
                pts.push([i as f64 * run, i as f64 * rise]);
            }
        }
        check_triangulation(&pts);
        let tris = triangulate(&pts);
        for &[a, b, c] in &tris {
            for (j, &p) in pts.iter().enumerate() {
                if ![a, b, c].contains(&j) {
                    // Only points that are not visible could violate; in this profile none may.
                    assert!(
                        in_circle(pts[a], pts[b], pts[c], p) <= 1e-9,
                        "triangle {a} {b} {c} contains {j} in its circle"
                    );
                }
            }
        }
    }

    #[test]
    fn convex_polygons_are_fans() {
        let hex = ngon(6, 1.0, 0.3);
        assert_eq!(triangulate(&hex), vec![[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]]);
    }

    #[test]
    fn rounding_keeps_four_significant_digits() {
        assert_eq!(round_sig(0.123456), 0.1235);
        assert_eq!(round_sig(12345.6), 12350.0);
        assert_eq!(round_sig(-0.00098765), -0.0009877);
        assert_eq!(round_sig(0.0), 0.0);
    }

    #[test]
    fn constructors_have_the_expected_counts() {
        assert_eq!(cuboid([0.; 3], [1.; 3]).faces.len(), 12);
        assert_eq!(frustum(8, 1.0, 0.5, 0.0, 1.0, 0.0).faces.len(), 28);
        assert_eq!(frustum(8, 1.0, 0.0, 0.0, 1.0, 0.0).faces.len(), 14);
        assert_eq!(icosphere(0).faces.len(), 20);
        assert_eq!(icosphere(1).faces.len(), 80);
        assert_eq!(icosphere(1).verts.len(), 42);
        assert_eq!(
            revolve_loop(&ngon(4, 0.2, 0.0).iter().map(|q| [q[0] + 1.0, q[1]]).collect::<Vec<_>>(), 6, 0.0).faces.len(),
            48
        );
    }
}

//! Single-part primitives: boxes, prisms, solids of revolution, spheres, tori, wedges, lathed objects
//! and rocks. Each builds a shape resting on z = 0 (the generator recentres anyway) in metre-like units.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use super::builder::{cuboid, extrude, flat_phase, frustum, icosphere, ngon, revolve, revolve_loop, Draw, Part, P2};

/// Common segment counts of modelling tools' cylinders and cones (repeats weight them).
const ROUND_SIDES: [usize; 11] = [6, 8, 8, 10, 12, 12, 16, 16, 20, 24, 32];

/// A phase that either puts a vertex or an edge midpoint towards +x.
fn round_phase(d: &mut Draw, sides: usize) -> f64 {
    if d.coin() {
        0.0
    } else {
        PI / sides as f64
    }
}

/// Box with independent log-uniform proportions (crates, planks, slabs, pillars).
pub(super) fn box_shape(d: &mut Draw) -> Vec<Part> {
    let w = d.log_uniform("width", 0.15, 2.0);
    let dp = d.log_uniform("depth", 0.15, 2.0);
    let h = d.log_uniform("height", 0.1, 2.0);
    vec![cuboid([-w / 2.0, -dp / 2.0, 0.0], [w / 2.0, dp / 2.0, h])]
}

/// Box with chamfered edges: only the vertical ones (an octagonal prism) or all twelve.
pub(super) fn beveled_box(d: &mut Draw) -> Vec<Part> {
    let w = d.log_uniform("width", 0.3, 2.0);
    let dp = d.log_uniform("depth", 0.3, 2.0);
    let h = d.log_uniform("height", 0.2, 2.0);
    let bevel = d.uniform("bevel_fraction", 0.08, 0.6) * w.min(dp).min(h) / 2.0;
    d.set_f("bevel", bevel);
    let (x, y) = (w / 2.0, dp / 2.0);
    let part = match d.variant("edges", &[("vertical", 1.0), ("all", 2.0)]) {
        "vertical" => {
            let b = bevel;
            let outline = [
                [-x + b, -y],
                [x - b, -y],
                [x, -y + b],
                [x, y - b],
                [x - b, y],
                [-x + b, y],
                [-x, y - b],
                [-x, -y + b],
            ];
            extrude(&outline, 0.0, h)
        }
        _ => chamfered_box([x, y, h / 2.0], bevel).translate([0.0, 0.0, h / 2.0]),
    };
    vec![part]
}

/// The box `[-h, h]` with all 12 edges chamfered by `b`: 6 faces, 12 bevel strips and 8 corner
/// triangles (24 vertices, 44 triangles).
fn chamfered_box(h: [f64; 3], b: f64) -> Part {
    let mut p = Part::default();
    let mut idx = [[[[0u32; 3]; 2]; 2]; 2]; // [sx][sy][sz][axis]
    for (ix, sx) in [-1.0, 1.0].into_iter().enumerate() {
        for (iy, sy) in [-1.0, 1.0].into_iter().enumerate() {
            for (iz, sz) in [-1.0, 1.0].into_iter().enumerate() {
                idx[ix][iy][iz] = [
                    p.vertex([sx * h[0], sy * (h[1] - b), sz * (h[2] - b)]),
                    p.vertex([sx * (h[0] - b), sy * h[1], sz * (h[2] - b)]),
                    p.vertex([sx * (h[0] - b), sy * (h[1] - b), sz * h[2]]),
                ];
            }
        }
    }
    let o = [0.0; 3];
    let v = |x: usize, y: usize, z: usize, axis: usize| idx[x][y][z][axis];
    let cycle = [(0, 0), (1, 0), (1, 1), (0, 1)];
    for s in 0..2 {
        p.polygon_outward(&cycle.map(|(a, c)| v(s, a, c, 0)), o);
        p.polygon_outward(&cycle.map(|(a, c)| v(a, s, c, 1)), o);
        p.polygon_outward(&cycle.map(|(a, c)| v(a, c, s, 2)), o);
    }
    for s in 0..2 {
        for t in 0..2 {
            // Strips along x (between the y and z faces), along y (x/z) and along z (x/y).
            p.polygon_outward(&[v(0, s, t, 1), v(1, s, t, 1), v(1, s, t, 2), v(0, s, t, 2)], o);
            p.polygon_outward(&[v(s, 0, t, 0), v(s, 1, t, 0), v(s, 1, t, 2), v(s, 0, t, 2)], o);
            p.polygon_outward(&[v(s, t, 0, 0), v(s, t, 1, 0), v(s, t, 1, 1), v(s, t, 0, 1)], o);
        }
    }
    for c in idx.iter().flatten().flatten() {
        p.tri_outward(c[0], c[1], c[2], o);
    }
    p
}

/// Regular prism with few sides, upright or lying on a side face.
pub(super) fn prism(d: &mut Draw) -> Vec<Part> {
    let sides = d.pick("sides", &[3usize, 3, 5, 6, 6, 7, 8]);
    let r = d.log_uniform("radius", 0.15, 1.0);
    let stretch = d.uniform("stretch", 0.7, 1.4);
    let len = r * d.log_uniform("length_ratio", 0.3, 6.0);
    let outline: Vec<P2> = ngon(sides, r, flat_phase(sides)).into_iter().map(|[x, y]| [x * stretch, y]).collect();
    let part = extrude(&outline, 0.0, len);
    let part = if d.chance("lying", 0.35) { part.along_x() } else { part };
    vec![part]
}

/// Cylinder with the segment counts modelling tools offer, upright or lying.
pub(super) fn cylinder(d: &mut Draw) -> Vec<Part> {
    let sides = d.pick("sides", &ROUND_SIDES);
    let r = d.log_uniform("radius", 0.1, 1.0);
    let h = r * d.log_uniform("height_ratio", 0.15, 8.0);
    let lying = d.chance("lying", 0.25);
    let phase = if lying { flat_phase(sides) } else { round_phase(d, sides) };
    let part = frustum(sides, r, r, 0.0, h, phase);
    vec![if lying { part.along_x() } else { part }]
}

/// Pyramid with few sides: plain, or an obelisk / spire (a tapered shaft under a pyramidal tip).
pub(super) fn pyramid(d: &mut Draw) -> Vec<Part> {
    let sides = d.pick("sides", &[3usize, 4, 4, 4, 5, 6, 8]);
    let r = d.log_uniform("radius", 0.2, 1.0);
    let phase = flat_phase(sides);
    let part = match d.variant("variant", &[("plain", 2.0), ("obelisk", 1.0)]) {
        "plain" => {
            let h = r * d.log_uniform("height_ratio", 0.6, 2.5);
            frustum(sides, r, 0.0, 0.0, h, phase)
        }
        _ => {
            let shaft = r * d.log_uniform("shaft_ratio", 1.5, 8.0);
            let taper = d.uniform("taper", 0.55, 1.0);
            let tip = r * taper * d.uniform("tip_ratio", 0.5, 2.0);
            revolve(&[[r, 0.0], [r * taper, shaft], [0.0, shaft + tip]], sides, phase)
        }
    };
    let stretch = if sides == 4 { d.uniform("stretch", 0.6, 1.0) } else { 1.0 };
    vec![part.scale([1.0, stretch, 1.0])]
}

/// Cone: plain, tipped (a cylinder under a cone: pencil, rocket, spire) or a bicone (spinning top, gem).
pub(super) fn cone(d: &mut Draw) -> Vec<Part> {
    let sides = d.pick("sides", &ROUND_SIDES);
    let r = d.log_uniform("radius", 0.1, 1.0);
    let phase = round_phase(d, sides);
    let profile: Vec<P2> = match d.variant("variant", &[("plain", 3.0), ("tipped", 1.5), ("bicone", 0.7)]) {
        "plain" => vec![[r, 0.0], [0.0, r * d.log_uniform("height_ratio", 0.5, 4.0)]],
        "tipped" => {
            let body = r * d.log_uniform("body_ratio", 1.0, 8.0);
            let tip = r * d.log_uniform("tip_ratio", 0.5, 3.0);
            vec![[r, 0.0], [r, body], [0.0, body + tip]]
        }
        _ => {
            let lower = r * d.log_uniform("lower_ratio", 0.4, 2.0);
            let upper = r * d.log_uniform("upper_ratio", 0.3, 2.0);
            vec![[0.0, 0.0], [r, lower], [0.0, lower + upper]]
        }
    };
    vec![revolve(&profile, sides, phase)]
}

/// Frustum (truncated pyramid or cone), narrowing upward or (bucket, flower pot) widening.
pub(super) fn frustum_shape(d: &mut Draw) -> Vec<Part> {
    let sides = d.pick("sides", &[3usize, 4, 4, 5, 6, 8, 8, 10, 12, 16, 20, 24, 32]);
    let r = d.log_uniform("radius", 0.15, 1.0);
    let ratio = d.uniform("top_ratio", 0.15, 0.9);
    let h = r * d.log_uniform("height_ratio", 0.3, 4.0);
    let (r0, r1) = if d.chance("inverted", 0.3) { (r * ratio, r) } else { (r, r * ratio) };
    let phase = if sides <= 8 { flat_phase(sides) } else { round_phase(d, sides) };
    vec![frustum(sides, r0, r1, 0.0, h, phase)]
}

/// Low-poly UV sphere (possibly an ellipsoid), a dome (hemisphere on a flat base) or a capsule.
pub(super) fn uv_sphere(d: &mut Draw) -> Vec<Part> {
    let seg = d.pick("segments", &[6usize, 8, 8, 10, 12, 12, 16]);
    let r = d.log_uniform("radius", 0.2, 1.0);
    let phase = round_phase(d, seg);
    let part = match d.variant("variant", &[("sphere", 3.0), ("dome", 1.0), ("capsule", 1.0)]) {
        "sphere" => {
            let rings = d.int("rings", 3, (seg / 2 + 2).min(8));
            let profile: Vec<P2> = (0..=rings)
                .map(|i| {
                    let t = PI * i as f64 / rings as f64;
                    let rr = if i == 0 || i == rings { 0.0 } else { t.sin() };
                    [rr * r, -t.cos() * r]
                })
                .collect();
            let sz = d.uniform("stretch_z", 0.6, 1.5);
            revolve(&profile, seg, phase).scale([1.0, 1.0, sz])
        }
        "dome" => {
            let bands = d.int("bands", 2, 5);
            let profile: Vec<P2> = (0..=bands)
                .map(|i| {
                    let t = FRAC_PI_2 * i as f64 / bands as f64;
                    let rr = if i == bands { 0.0 } else { t.cos() };
                    [rr * r, t.sin() * r]
                })
                .collect();
            let sz = d.uniform("stretch_z", 0.5, 1.3);
            revolve(&profile, seg, phase).scale([1.0, 1.0, sz])
        }
        _ => {
            let bands = d.int("cap_bands", 2, 4);
            let half = r * d.log_uniform("body_ratio", 0.5, 4.0) / 2.0;
            let cap = |i: usize| FRAC_PI_2 * i as f64 / bands as f64;
            let mut profile: Vec<P2> = vec![[0.0, -half - r]];
            profile.extend((1..=bands).map(|i| [cap(i).sin() * r, -half - cap(i).cos() * r]));
            profile.extend((0..bands).map(|i| [cap(i).cos() * r, half + cap(i).sin() * r]));
            profile.push([0.0, half + r]);
            let part = revolve(&profile, seg, phase);
            if d.chance("lying", 0.3) {
                part.along_x()
            } else {
                part
            }
        }
    };
    vec![part]
}

/// Icosphere (subdivision 0 or 1), possibly squashed or stretched.
pub(super) fn ico_sphere(d: &mut Draw) -> Vec<Part> {
    let sub = d.pick("subdivisions", &[0u32, 1]);
    let r = d.log_uniform("radius", 0.2, 1.0);
    let sz = if d.chance("stretched", 0.4) { d.uniform("stretch_z", 0.6, 1.5) } else { 1.0 };
    vec![icosphere(sub).scale([r, r, r * sz])]
}

/// Low-poly torus, lying flat or standing like a wheel.
pub(super) fn torus(d: &mut Draw) -> Vec<Part> {
    let major = d.pick("major_segments", &[6usize, 8, 8, 10, 12, 12, 16]);
    let minor = d.pick("minor_segments", &[3usize, 4, 4, 5, 6, 6, 8]);
    let big_r = d.log_uniform("major_radius", 0.3, 1.0);
    let small_r = big_r * d.uniform("tube_ratio", 0.12, 0.55);
    let minor_phase = if d.coin() { 0.0 } else { PI / minor as f64 };
    let profile: Vec<P2> = ngon(minor, small_r, minor_phase).into_iter().map(|[x, z]| [big_r + x, z]).collect();
    let part = revolve_loop(&profile, major, round_phase(d, major));
    vec![if d.chance("standing", 0.3) { part.standing() } else { part }]
}

/// Wedge / ramp: a right-triangle, roof, sloped-slab or landing profile extruded horizontally.
pub(super) fn wedge(d: &mut Draw) -> Vec<Part> {
    let len = d.log_uniform("length", 0.3, 3.0);
    let h = len * d.log_uniform("slope", 0.15, 1.5);
    let w = d.log_uniform("width", 0.2, 2.5);
    let outline: Vec<P2> = match d.variant("variant", &[("wedge", 2.0), ("roof", 1.0), ("ramp", 1.5), ("landing", 1.5)])
    {
        "wedge" => vec![[0.0, 0.0], [len, 0.0], [0.0, h]],
        "roof" => vec![[0.0, 0.0], [len, 0.0], [len * d.uniform("apex", 0.25, 0.75), h]],
        "ramp" => vec![[0.0, 0.0], [len, 0.0], [len, h * d.uniform("low_end", 0.08, 0.5)], [0.0, h]],
        _ => vec![[0.0, 0.0], [len, 0.0], [len * d.uniform("landing_end", 0.15, 0.6), h], [0.0, h]],
    };
    vec![extrude(&outline, 0.0, w).standing()]
}

/// A lathed object: barrel, vase, bottle, goblet or finial, from a profile with rising z.
pub(super) fn lathe(d: &mut Draw) -> Vec<Part> {
    let sides = d.pick("sides", &[6usize, 8, 8, 10, 12, 12, 16, 16, 20, 24]);
    let r = d.log_uniform("radius", 0.1, 0.6);
    let h = r * d.log_uniform("height_ratio", 1.0, 5.0);
    let profile: Vec<P2> = match d
        .variant("variant", &[("barrel", 1.0), ("vase", 1.5), ("bottle", 1.0), ("goblet", 0.8), ("finial", 0.7)])
    {
        "barrel" => {
            let n = d.int("rings", 3, 6);
            let bulge = d.uniform("bulge", 0.08, 0.25);
            (0..n)
                .map(|i| {
                    let t = i as f64 / (n - 1) as f64;
                    [r * (1.0 - bulge * (2.0 * t - 1.0).powi(2)), h * t]
                })
                .collect()
        }
        "vase" => {
            let n = d.int("rings", 4, 7);
            let mut rad = d.raw(0.4, 0.8);
            (0..n)
                .map(|i| {
                    let t = i as f64 / (n - 1) as f64;
                    let z = if i == 0 || i == n - 1 { h * t } else { h * (t + d.raw(-0.3, 0.3) / (n - 1) as f64) };
                    let point = [r * rad, z];
                    rad = (rad + d.raw(-0.35, 0.35)).clamp(0.25, 1.0);
                    point
                })
                .collect()
        }
        "bottle" => {
            let body = h * d.uniform("body_fraction", 0.45, 0.7);
            let shoulder = body + (h - body) * d.uniform("shoulder_fraction", 0.2, 0.5);
            let neck = r * d.uniform("neck_ratio", 0.2, 0.45);
            let mut profile = vec![[r, 0.0], [r, body], [neck, shoulder], [neck, h]];
            if d.chance("lip", 0.5) {
                let lip = (h - shoulder) * 0.1;
                profile.insert(3, [neck, h - lip]);
                profile.insert(4, [neck * 1.25, h - lip]);
                profile[5][0] = neck * 1.25;
            }
            profile
        }
        "goblet" => {
            let foot = r * d.uniform("foot_ratio", 0.6, 1.0);
            let foot_h = h * d.uniform("foot_fraction", 0.03, 0.08);
            let stem = r * d.uniform("stem_ratio", 0.1, 0.25);
            let cup_z = h * d.uniform("stem_fraction", 0.3, 0.55);
            vec![
                [foot, 0.0],
                [foot, foot_h],
                [stem, foot_h * 1.6],
                [stem, cup_z],
                [r * 0.85, cup_z + (h - cup_z) * 0.5],
                [r, h],
            ]
        }
        _ => {
            let n = d.int("rings", 3, 5);
            let mut profile: Vec<P2> = (0..n)
                .map(|i| {
                    let t = i as f64 / n as f64;
                    [r * (0.3 + 0.7 * (PI * (t * 0.9 + 0.1)).sin() * d.raw(0.6, 1.0)), h * t]
                })
                .collect();
            profile.push([0.0, h]);
            profile
        }
    };
    vec![revolve(&profile, sides, round_phase(d, sides))]
}

/// A rock: an icosphere with every vertex pushed in or out along its ray (still a closed, embedded
/// star-shaped surface), squashed and resting on the ground.
pub(super) fn rock(d: &mut Draw) -> Vec<Part> {
    let sub = d.pick("subdivisions", &[0u32, 1, 1]);
    let size = d.log_uniform("size", 0.2, 2.0);
    let rough = d.uniform("roughness", 0.1, if sub == 0 { 0.35 } else { 0.25 });
    let sy = d.uniform("stretch_y", 0.6, 1.1);
    let sz = d.uniform("stretch_z", 0.35, 0.9);
    let mut part = icosphere(sub);
    for v in &mut part.verts {
        let k = 1.0 + d.raw(-rough, rough);
        *v = [v[0] * k, v[1] * k, v[2] * k];
    }
    let tilt = d.raw(0.0, TAU);
    vec![part.rotate_z(tilt).scale([size, size * sy, size * sz])]
}

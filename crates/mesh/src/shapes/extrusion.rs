//! Extrusions of non-convex outlines (letters L, T, U, a stair profile, stars, crosses, arrows).
//!
//! Each outline is a simple counter-clockwise polygon without collinear neighbours, so every side of
//! the extrusion is one quad and each cap is ear-clipped into `n − 2` triangles. An outline either
//! lies flat (drawn in x/y, extruded up along z: a footprint, a slab) or stands (drawn in x/z, extruded
//! along y: a bracket, a sign, a staircase).

use std::f64::consts::PI;

use super::builder::{extrude, Draw, Part, P2};

/// Extrude `outline` by `depth`, lying flat or standing.
fn place(outline: &[P2], depth: f64, standing: bool) -> Part {
    let part = extrude(outline, 0.0, depth);
    if standing {
        part.standing()
    } else {
        part
    }
}

/// Draw the orientation and the extrusion depth for an outline of size `size`.
fn orientation(d: &mut Draw, size: f64, p_standing: f64) -> (bool, f64) {
    let standing = d.chance("standing", p_standing);
    let depth = if standing {
        size * d.log_uniform("depth_ratio", 0.06, 0.6)
    } else {
        size * d.log_uniform("depth_ratio", 0.05, 1.2)
    };
    (standing, depth)
}

/// An L: overall `w × h`, vertical bar `a` wide, horizontal bar `b` high.
pub(super) fn l_outline(w: f64, h: f64, a: f64, b: f64) -> Vec<P2> {
    vec![[0.0, 0.0], [w, 0.0], [w, b], [a, b], [a, h], [0.0, h]]
}

pub(super) fn extrude_l(d: &mut Draw) -> Vec<Part> {
    let w = d.log_uniform("width", 0.4, 3.0);
    let h = w * d.log_uniform("height_ratio", 0.5, 2.0);
    let a = w * d.uniform("bar_fraction", 0.15, 0.6);
    let b = h * d.uniform("foot_fraction", 0.15, 0.6);
    let (standing, depth) = orientation(d, w.max(h), 0.4);
    vec![place(&l_outline(w, h, a, b), depth, standing)]
}

pub(super) fn extrude_t(d: &mut Draw) -> Vec<Part> {
    let w = d.log_uniform("width", 0.4, 3.0);
    let h = w * d.log_uniform("height_ratio", 0.5, 2.0);
    let a = w * d.uniform("stem_fraction", 0.15, 0.5) / 2.0;
    let b = h * d.uniform("bar_fraction", 0.15, 0.5);
    let x = w / 2.0;
    let outline = [[-a, 0.0], [a, 0.0], [a, h - b], [x, h - b], [x, h], [-x, h], [-x, h - b], [-a, h - b]];
    let (standing, depth) = orientation(d, w.max(h), 0.4);
    vec![place(&outline, depth, standing)]
}

pub(super) fn extrude_u(d: &mut Draw) -> Vec<Part> {
    let w = d.log_uniform("width", 0.4, 3.0);
    let h = w * d.log_uniform("height_ratio", 0.4, 2.0);
    let t = w * d.uniform("wall_fraction", 0.08, 0.35);
    let tb = h * d.uniform("base_fraction", 0.1, 0.5);
    let outline = [[0.0, 0.0], [w, 0.0], [w, h], [w - t, h], [w - t, tb], [t, tb], [t, h], [0.0, h]];
    // Standing, a U is an arch, a bracket or a cradle; flat, a U-shaped footprint.
    let (standing, depth) = orientation(d, w.max(h), 0.5);
    vec![place(&outline, depth, standing)]
}

/// A staircase seen from the side (rising along +x), always standing and extruded across its width:
/// a solid block of steps, or a slab whose underside runs parallel to the pitch.
pub(super) fn stairs(d: &mut Draw) -> Vec<Part> {
    let steps = d.int("steps", 2, 10);
    let rise = d.uniform("rise", 0.14, 0.21);
    let run = d.uniform("run", 0.24, 0.34);
    let width = d.uniform("width", 0.6, 2.5);
    let s = steps as f64;
    let mut outline: Vec<P2> = match d.variant("variant", &[("solid", 3.0), ("slab", 2.0)]) {
        "solid" => vec![[0.0, 0.0], [s * run, 0.0]],
        _ => vec![[0.0, 0.0], [run, 0.0], [s * run, (s - 1.0) * rise]],
    };
    outline.push([s * run, s * rise]);
    for i in (0..steps).rev() {
        outline.push([i as f64 * run, (i + 1) as f64 * rise]);
        if i > 0 {
            outline.push([i as f64 * run, i as f64 * rise]);
        }
    }
    vec![place(&outline, width, true)]
}

/// A `points`-pointed star, points up, flat (a badge, a floor tile) or standing (an ornament).
pub(super) fn star(d: &mut Draw) -> Vec<Part> {
    let points = d.pick("points", &[4usize, 5, 5, 5, 6, 6, 7, 8]);
    let r = d.log_uniform("radius", 0.3, 1.5);
    let inner = r * d.uniform("inner_ratio", 0.3, 0.6);
    let outline: Vec<P2> = (0..2 * points)
        .map(|i| {
            let t = PI / 2.0 + PI * i as f64 / points as f64;
            let rr = if i % 2 == 0 { r } else { inner };
            [rr * t.cos(), rr * t.sin()]
        })
        .collect();
    let standing = d.chance("standing", 0.4);
    let depth = r * d.log_uniform("depth_ratio", 0.08, 0.5);
    vec![place(&outline, depth, standing)]
}

/// A cross: a plus sign (flat or standing) or a Latin cross (standing, long lower arm).
pub(super) fn cross(d: &mut Draw) -> Vec<Part> {
    let size = d.log_uniform("size", 0.4, 2.5);
    let a = size * d.uniform("bar_fraction", 0.08, 0.22) / 2.0;
    let (left, right, down, up, c, standing) = match d.variant("variant", &[("plus", 2.0), ("latin", 1.0)]) {
        "plus" => {
            let arm = size / 2.0;
            let asym = d.uniform("asymmetry", 0.0, 0.3);
            let c = a * d.uniform("crossbar_ratio", 0.7, 1.4);
            (arm, arm * (1.0 - asym), arm, arm * (1.0 - asym), c, d.chance("standing", 0.4))
        }
        _ => {
            let arm = size * d.uniform("arm_fraction", 0.22, 0.35);
            let up = size * d.uniform("top_fraction", 0.18, 0.3);
            d.set("standing", true);
            (arm, arm, size - up, up, a, true)
        }
    };
    let outline = [
        [-a, -down],
        [a, -down],
        [a, -c],
        [right, -c],
        [right, c],
        [a, c],
        [a, up],
        [-a, up],
        [-a, c],
        [-left, c],
        [-left, -c],
        [-a, -c],
    ];
    let depth = size * d.log_uniform("depth_ratio", 0.04, if standing { 0.25 } else { 0.6 });
    vec![place(&outline, depth, standing)]
}

/// An arrow pointing along +x: plain, with a notched tail, or double-headed.
pub(super) fn arrow(d: &mut Draw) -> Vec<Part> {
    let len = d.log_uniform("length", 0.5, 3.0);
    let s = len * d.uniform("shaft_fraction", 0.05, 0.15);
    let hw = s * d.uniform("head_ratio", 1.6, 3.0);
    let hl = len * d.uniform("head_fraction", 0.15, 0.35);
    let outline: Vec<P2> = match d.variant("variant", &[("plain", 2.0), ("notched", 1.0), ("double", 1.0)]) {
        "double" => {
            let shaft = len - 2.0 * hl;
            vec![
                [0.0, 0.0],
                [hl, -hw],
                [hl, -s],
                [hl + shaft, -s],
                [hl + shaft, -hw],
                [len, 0.0],
                [hl + shaft, hw],
                [hl + shaft, s],
                [hl, s],
                [hl, hw],
            ]
        }
        variant => {
            let shaft = len - hl;
            let mut outline = vec![[0.0, -s], [shaft, -s], [shaft, -hw], [len, 0.0], [shaft, hw], [shaft, s], [0.0, s]];
            if variant == "notched" {
                outline.push([shaft * d.uniform("notch_fraction", 0.05, 0.2), 0.0]);
            }
            outline
        }
    };
    let (standing, depth) = orientation(d, len, 0.4);
    vec![place(&outline, depth.min(len * 0.3), standing)]
}

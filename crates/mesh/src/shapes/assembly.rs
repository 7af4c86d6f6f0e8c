//! Multi-part assemblies, as in artists' low-poly kits: furniture, lamps, buildings, towers, fences,
//! trees and columns. Every part is a separate closed surface; parts touch or pass into each other but
//! are placed so that no two parts share a vertex position (a leg's corner is never exactly a table
//! top's corner), which keeps the union clean after a tokenizer merges coincident vertices.
//!
//! Units are metres and proportions follow real furniture and buildings.

use std::f64::consts::{FRAC_1_SQRT_2, FRAC_PI_4, PI, TAU};

use super::builder::{block, extrude, flat_phase, frustum, icosphere, ngon, revolve, revolve_loop, Draw, Part, P2};
use super::extrusion::l_outline;

/// How a piece of furniture's legs are shaped.
#[derive(Clone, Copy, Debug)]
enum LegStyle {
    /// A square section.
    Square,
    /// A round section with this many sides.
    Round(usize),
    /// A square section narrowing towards the floor.
    Tapered,
}

fn leg_style(d: &mut Draw, name: &str) -> LegStyle {
    match d.variant(name, &[("square", 3.0), ("round", 1.5), ("tapered", 1.0)]) {
        "square" => LegStyle::Square,
        "round" => LegStyle::Round(d.pick(&format!("{name}_sides"), &[6usize, 8, 8, 10, 12])),
        _ => LegStyle::Tapered,
    }
}

/// A leg of width `s` centred on `(x, y)`, from `z0` up to `z1`.
fn leg(style: LegStyle, s: f64, x: f64, y: f64, z0: f64, z1: f64) -> Part {
    match style {
        LegStyle::Square => block(x, y, z0, [s, s, z1 - z0]),
        LegStyle::Round(k) => frustum(k, s / 2.0, s / 2.0, z0, z1, 0.0).translate([x, y, 0.0]),
        LegStyle::Tapered => {
            let r = s * FRAC_1_SQRT_2;
            frustum(4, r * 0.6, r, z0, z1, FRAC_PI_4).translate([x, y, 0.0])
        }
    }
}

/// A box `size` centred on `(cx, cy)` from `z0`, turned by `angle` about its own vertical axis.
fn turned_block(cx: f64, cy: f64, z0: f64, size: [f64; 3], angle: f64) -> Part {
    block(0.0, 0.0, z0, size).rotate_z(angle).translate([cx, cy, 0.0])
}

/// A rectangular or round table.
pub(super) fn table(d: &mut Draw) -> Vec<Part> {
    let h = d.uniform("height", 0.4, 1.05);
    let t = d.uniform("top_thickness", 0.025, 0.07);
    let mut parts = Vec::new();
    if d.variant("variant", &[("rect", 2.0), ("round", 1.0)]) == "rect" {
        let w = d.uniform("width", 0.6, 2.0);
        let dp = w * d.uniform("depth_ratio", 0.45, 1.0);
        if d.chance("cut_corners", 0.2) {
            let c = d.uniform("corner_cut", 0.02, 0.12).min(dp / 4.0);
            let (x, y) = (w / 2.0, dp / 2.0);
            let outline = [
                [-x + c, -y],
                [x - c, -y],
                [x, -y + c],
                [x, y - c],
                [x - c, y],
                [-x + c, y],
                [-x, y - c],
                [-x, -y + c],
            ];
            parts.push(extrude(&outline, h - t, h));
        } else {
            parts.push(block(0.0, 0.0, h - t, [w, dp, t]));
        }
        let style = leg_style(d, "legs");
        let s = d.uniform("leg_width", 0.035, 0.08);
        let inset = d.uniform("leg_inset", 0.015, 0.12);
        let (lx, ly) = (w / 2.0 - inset - s / 2.0, dp / 2.0 - inset - s / 2.0);
        for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            parts.push(leg(style, s, sx * lx, sy * ly, 0.0, h - t));
        }
        if d.chance("apron", 0.4) {
            let ah = d.uniform("apron_height", 0.05, 0.12);
            let at = s * 0.5;
            for sy in [-1.0, 1.0] {
                parts.push(block(0.0, sy * ly, h - t - ah, [2.0 * lx, at, ah]));
            }
            for sx in [-1.0, 1.0] {
                parts.push(block(sx * lx, 0.0, h - t - ah, [at, 2.0 * ly, ah]));
            }
        }
    } else {
        let r = d.uniform("radius", 0.3, 0.75);
        let k = d.pick("top_sides", &[12usize, 16, 16, 20, 24, 32]);
        parts.push(frustum(k, r, r, h - t, h, 0.0));
        if d.variant("base", &[("pedestal", 1.5), ("legs", 1.0)]) == "pedestal" {
            let pk = d.pick("pole_sides", &[6usize, 8, 8, 10, 12]);
            let pr = d.uniform("pole_radius", 0.03, 0.09);
            parts.push(frustum(pk, pr, pr, 0.0, h - t, 0.0));
            let rf = r * d.uniform("foot_ratio", 0.45, 0.75);
            let fh = d.uniform("foot_height", 0.025, 0.07);
            if d.variant("foot", &[("disc", 1.0), ("feet", 1.0)]) == "disc" {
                let fk = d.pick("foot_sides", &[8usize, 12, 16, 16, 24]);
                parts.push(frustum(fk, rf, rf * d.uniform("foot_taper", 0.6, 1.0), 0.0, fh, 0.0));
            } else {
                let n = d.int("feet", 3, 4);
                let fw = pr * d.uniform("foot_width_ratio", 0.6, 1.2);
                let a0 = d.raw(0.0, TAU);
                for i in 0..n {
                    let a = a0 + TAU * i as f64 / n as f64;
                    // Each foot runs from just behind the pole's axis outward (so opposite feet
                    // never share their inner corners).
                    let (len, mid) = (rf + 0.3 * fw, (rf - 0.3 * fw) / 2.0);
                    parts.push(turned_block(a.cos() * mid, a.sin() * mid, 0.0, [len, fw, fh], a));
                }
            }
        } else {
            let n = d.int("legs", 3, 4);
            let style = leg_style(d, "leg_style");
            let s = d.uniform("leg_width", 0.035, 0.07);
            let rl = r * d.uniform("leg_radius_ratio", 0.55, 0.8);
            let a0 = d.raw(0.0, TAU);
            for i in 0..n {
                let a = a0 + TAU * i as f64 / n as f64;
                parts.push(leg(style, s, rl * a.cos(), rl * a.sin(), 0.0, h - t));
            }
        }
    }
    parts
}

/// A chair (seat, four legs, a back of posts with a rail and slats, a panel or a ladder) or a stool.
pub(super) fn chair(d: &mut Draw) -> Vec<Part> {
    let seat_h = d.uniform("seat_height", 0.4, 0.5);
    let w = d.uniform("width", 0.38, 0.55);
    let dp = d.uniform("depth", 0.38, 0.55);
    let t = d.uniform("seat_thickness", 0.03, 0.07);
    let style = leg_style(d, "legs");
    let s = d.uniform("leg_width", 0.03, 0.055);
    let inset = d.uniform("leg_inset", 0.005, 0.03);
    let (lx, ly) = (w / 2.0 - inset - s / 2.0, dp / 2.0 - inset - s / 2.0);
    let under = seat_h - t;
    let mut parts = vec![block(0.0, 0.0, under, [w, dp, t])];
    for sx in [-1.0, 1.0] {
        parts.push(leg(style, s, sx * lx, -ly, 0.0, under));
    }
    if d.chance("backless", 0.15) {
        for sx in [-1.0, 1.0] {
            parts.push(leg(style, s, sx * lx, ly, 0.0, under));
        }
    } else {
        let hb = d.uniform("back_height", 0.3, 0.55);
        let top = seat_h + hb;
        let post = if let LegStyle::Tapered = style { LegStyle::Square } else { style };
        for sx in [-1.0, 1.0] {
            parts.push(leg(post, s, sx * lx, ly, 0.0, top));
        }
        let rt = s * 0.6;
        match d.variant("back", &[("rail", 2.0), ("panel", 1.0), ("ladder", 1.0)]) {
            "rail" => {
                let rh = d.uniform("rail_height", 0.05, 0.14);
                parts.push(block(0.0, ly, top - rh, [2.0 * lx, rt, rh]));
                let n = d.int("slats", 0, 4);
                let sw = d.uniform("slat_width", 0.02, 0.06).min(2.0 * lx / (n as f64 + 1.0) * 0.6);
                for i in 0..n {
                    let x = -lx + 2.0 * lx * (i + 1) as f64 / (n + 1) as f64;
                    parts.push(block(x, ly, seat_h, [sw, rt * 0.8, hb - rh]));
                }
            }
            "panel" => {
                let ph = hb * d.uniform("panel_fraction", 0.35, 0.75);
                parts.push(block(0.0, ly, top - ph, [2.0 * lx, rt, ph]));
            }
            _ => {
                let n = d.int("rails", 2, 4);
                let rh = d.uniform("rail_height", 0.03, 0.07);
                for i in 0..n {
                    let z = top - rh - (i as f64) * (hb * 0.6) / n as f64;
                    parts.push(block(0.0, ly, z, [2.0 * lx, rt, rh]));
                }
            }
        }
    }
    if d.chance("stretchers", 0.35) {
        let z = d.uniform("stretcher_height", 0.08, 0.2);
        for sx in [-1.0, 1.0] {
            parts.push(block(sx * lx, 0.0, z, [s * 0.5, 2.0 * ly, s * 0.6]));
        }
    }
    parts
}

/// A shelf or bookcase: two sides, top and bottom boards, shelves, optional back, divider and plinth.
pub(super) fn shelf(d: &mut Draw) -> Vec<Part> {
    let w = d.uniform("width", 0.5, 1.6);
    let dp = d.uniform("depth", 0.25, 0.5);
    let h = d.uniform("height", 0.5, 2.2);
    let t = d.uniform("board_thickness", 0.015, 0.04);
    let mut parts = Vec::new();
    for sx in [-1.0, 1.0] {
        parts.push(block(sx * (w / 2.0 - t / 2.0), 0.0, 0.0, [t, dp, h]));
    }
    let back = d.chance("back", 0.6);
    let bt = if back { d.uniform("back_thickness", 0.004, 0.012) } else { 0.0 };
    let recess = d.uniform("front_recess", 0.0, 0.02);
    // Boards reach half-way into the sides, so their corners never meet the sides' corners.
    let (y0, y1) = (-dp / 2.0 + recess, dp / 2.0 - bt);
    let board = |z0: f64| block(0.0, (y0 + y1) / 2.0, z0, [w - t, y1 - y0, t]);
    let plinth = d.chance("plinth", 0.4);
    let ph = if plinth { d.uniform("plinth_height", 0.04, 0.1) } else { 0.0 };
    let bottom_top = ph + t;
    parts.push(board(ph));
    let top_bottom = if d.variant("top", &[("inset", 1.0), ("cap", 1.0)]) == "inset" {
        parts.push(board(h - t));
        h - t
    } else {
        let o = d.uniform("cap_overhang", 0.005, 0.03);
        parts.push(block(0.0, -o / 2.0, h, [w + 2.0 * o, dp + o, t]));
        h
    };
    let n = d.int("shelves", 1, (((h - 0.3) / 0.3).floor() as usize).clamp(1, 6));
    let gap = top_bottom - bottom_top;
    for i in 1..=n {
        parts.push(board(bottom_top + gap * i as f64 / (n + 1) as f64 - t / 2.0));
    }
    if back {
        parts.push(block(0.0, dp / 2.0 - bt / 2.0, 0.0, [w - t / 2.0, bt, h]));
    }
    if w > 0.9 && d.chance("divider", 0.3) {
        parts.push(block(0.0, (y0 + y1) / 2.0, bottom_top, [t, y1 - y0, top_bottom - bottom_top]));
    }
    if plinth {
        let pr = d.uniform("plinth_recess", 0.01, 0.04);
        parts.push(block(0.0, -dp / 2.0 + pr + t / 2.0, 0.0, [w - 1.5 * t, t, ph]));
    }
    parts
}

/// A desk or floor lamp: base, pole and a shade (a shell over a bulb, a solid frustum, or a cone).
pub(super) fn lamp(d: &mut Draw) -> Vec<Part> {
    let floor = d.chance("floor_lamp", 0.4);
    let sc = if floor { 1.6 } else { 1.0 };
    let h = if floor { d.uniform("height", 1.2, 1.8) } else { d.uniform("height", 0.35, 0.7) };
    let mut parts = Vec::new();
    let bk = d.pick("base_sides", &[8usize, 10, 12, 12, 16, 16, 20, 24]);
    let br = sc * d.uniform("base_radius", 0.06, 0.13);
    let bh = sc * d.uniform("base_height", 0.015, 0.045);
    parts.push(match d.variant("base", &[("disc", 2.0), ("frustum", 1.5), ("box", 1.0), ("dome", 1.0)]) {
        "disc" => frustum(bk, br, br, 0.0, bh, 0.0),
        "frustum" => frustum(bk, br, br * d.uniform("base_taper", 0.5, 0.85), 0.0, bh * 1.5, 0.0),
        "box" => block(0.0, 0.0, 0.0, [2.0 * br, 2.0 * br * d.uniform("base_aspect", 0.6, 1.0), bh]),
        _ => {
            let bands = d.int("base_bands", 2, 3);
            let profile: Vec<P2> = (0..=bands)
                .map(|i| {
                    let a = PI / 2.0 * i as f64 / bands as f64;
                    [if i == bands { 0.0 } else { br * a.cos() }, bh * 2.0 * a.sin()]
                })
                .collect();
            revolve(&profile, bk, 0.0)
        }
    });
    let pk = d.pick("pole_sides", &[6usize, 8, 8, 10, 12]);
    let pr = sc * d.uniform("pole_radius", 0.006, 0.014);
    let sk = d.pick("shade_sides", &[8usize, 10, 12, 12, 16, 16, 20, 24, 32]);
    let sb = sc * d.uniform("shade_bottom_radius", 0.08, 0.18);
    let st = sb * d.uniform("shade_top_ratio", 0.45, 0.9);
    let sh = (sc * d.uniform("shade_height", 0.1, 0.25)).min(0.45 * h);
    let (z0, z1) = (h - sh, h);
    let pole_top = match d.variant("shade", &[("shell", 2.0), ("solid", 1.0), ("cone", 0.7)]) {
        "shell" => {
            let e = sc * d.uniform("shade_thickness", 0.003, 0.008);
            parts.push(revolve_loop(&[[sb, z0], [st, z1], [st - e, z1], [sb - e, z0]], sk, 0.0));
            let rb = (sc * d.uniform("bulb_radius", 0.025, 0.045)).min(0.6 * (st - e));
            let zc = z0 + sh * 0.3;
            let bulb = if d.coin() { icosphere(d.pick("bulb_subdivisions", &[0u32, 1])) } else { low_sphere(6, 4) };
            parts.push(bulb.scale([rb, rb, rb]).translate([0.0, 0.0, zc]));
            zc
        }
        "solid" => {
            parts.push(frustum(sk, sb, st, z0, z1, 0.0));
            z0 + sh * 0.5
        }
        _ => {
            parts.push(frustum(sk, sb, 0.0, z0, z1 + sh * 0.2, 0.0));
            z0 + sh * 0.3
        }
    };
    parts.push(frustum(pk, pr, pr, bh * 0.5, pole_top, 0.0));
    parts
}

/// The unit UV sphere with `seg` segments and `rings` rings.
fn low_sphere(seg: usize, rings: usize) -> Part {
    let profile: Vec<P2> = (0..=rings)
        .map(|i| {
            let a = PI * i as f64 / rings as f64;
            [if i == 0 || i == rings { 0.0 } else { a.sin() }, -a.cos()]
        })
        .collect();
    revolve(&profile, seg, 0.0)
}

/// A simple building: a box (or L-shaped) body, a gable / hip / pyramid / flat / shed roof, and
/// optional door, windows and chimney (boxes sunk into the walls and roof).
pub(super) fn building(d: &mut Draw) -> Vec<Part> {
    let floors = d.int("floors", 1, 3);
    let fh = d.uniform("floor_height", 2.6, 3.2);
    let wall_h = floors as f64 * fh;
    let w = d.uniform("width", 5.0, 12.0);
    let dp = w * d.uniform("depth_ratio", 0.5, 1.0);
    let o = d.uniform("overhang", 0.15, 0.6);
    let mut parts = Vec::new();
    let l_shape = d.variant("footprint", &[("rect", 4.0), ("l", 1.0)]) == "l";
    let (bar_a, bar_b) = (w * d.uniform("wing_fraction", 0.35, 0.6), dp * d.uniform("front_fraction", 0.35, 0.6));
    let (roof_top, chimney_base) = if l_shape {
        let outline: Vec<P2> =
            l_outline(w, dp, bar_a, bar_b).into_iter().map(|[x, y]| [x - w / 2.0, y - dp / 2.0]).collect();
        parts.push(extrude(&outline, 0.0, wall_h));
        let st = d.uniform("slab_thickness", 0.15, 0.4);
        let roof: Vec<P2> = l_outline(w + 2.0 * o, dp + 2.0 * o, bar_a + 2.0 * o, bar_b + 2.0 * o)
            .into_iter()
            .map(|[x, y]| [x - w / 2.0 - o, y - dp / 2.0 - o])
            .collect();
        parts.push(extrude(&roof, wall_h, wall_h + st));
        d.set("roof", "flat");
        (wall_h + st, wall_h + st * 0.5)
    } else {
        parts.push(block(0.0, 0.0, 0.0, [w, dp, wall_h]));
        let (x, y) = (w / 2.0 + o, dp / 2.0 + o);
        let pitch = d.uniform("pitch_deg", 20.0, 45.0).to_radians();
        let roof = d.variant("roof", &[("gable", 4.0), ("hip", 2.5), ("pyramid", 1.0), ("flat", 1.5), ("shed", 1.0)]);
        let inside = [0.0, 0.0, wall_h + 0.1];
        match roof {
            "gable" => {
                let rh = y * pitch.tan();
                parts.push(extrude(&[[-y, 0.0], [y, 0.0], [0.0, rh]], -x, x).along_x().translate([0.0, 0.0, wall_h]));
                (wall_h + rh, wall_h + 0.05)
            }
            "hip" | "pyramid" => {
                let rh = y * pitch.tan();
                let ridge =
                    if roof == "hip" { (x - y * d.uniform("hip_fraction", 0.5, 1.0)).max(0.2 * x) } else { 0.0 };
                let mut p = Part::default();
                let base = [[-x, -y], [x, -y], [x, y], [-x, y]].map(|[a, b]| p.vertex([a, b, wall_h]));
                p.polygon_outward(&base, inside);
                if ridge > 0.0 {
                    let r0 = p.vertex([-ridge, 0.0, wall_h + rh]);
                    let r1 = p.vertex([ridge, 0.0, wall_h + rh]);
                    p.polygon_outward(&[base[0], base[1], r1, r0], inside);
                    p.polygon_outward(&[base[2], base[3], r0, r1], inside);
                    p.tri_outward(base[1], base[2], r1, inside);
                    p.tri_outward(base[3], base[0], r0, inside);
                } else {
                    let apex = p.vertex([0.0, 0.0, wall_h + rh]);
                    for i in 0..4 {
                        p.tri_outward(base[i], base[(i + 1) % 4], apex, inside);
                    }
                }
                parts.push(p);
                (wall_h + rh, wall_h + 0.05)
            }
            "flat" => {
                let st = d.uniform("slab_thickness", 0.15, 0.4);
                parts.push(block(0.0, 0.0, wall_h, [2.0 * x, 2.0 * y, st]));
                (wall_h + st, wall_h + st * 0.5)
            }
            _ => {
                let low = d.uniform("low_thickness", 0.15, 0.35);
                let high = low + 2.0 * y * (pitch * 0.5).tan();
                let outline = [[-y, 0.0], [y, 0.0], [y, low], [-y, high]];
                parts.push(extrude(&outline, -x, x).along_x().translate([0.0, 0.0, wall_h]));
                (wall_h + high, wall_h + 0.05)
            }
        }
    };
    // The door and the windows: boxes sunk half into the walls.
    let proj = d.uniform("trim_depth", 0.04, 0.12);
    let door = if d.chance("door", 0.85) {
        let dw = d.uniform("door_width", 0.9, 1.3);
        let dh = d.uniform("door_height", 2.0, 2.3).min(fh - 0.4);
        let dx = d.uniform("door_x", -0.5, 0.5) * (w - 2.0 * dw);
        parts.push(block(dx, -dp / 2.0, 0.0, [dw, 2.0 * proj, dh]));
        Some((dx, dw))
    } else {
        None
    };
    let per_floor = d.int("windows_per_floor", 0, 3);
    let side_windows = d.int("side_windows_per_floor", 0, 2);
    if per_floor + side_windows > 0 {
        let ww = d.uniform("window_width", 0.6, 1.2);
        let wh = d.uniform("window_height", 0.8, 1.4).min(fh - 1.0);
        let mut budget = 20usize;
        let mut push = |parts: &mut Vec<Part>, p: Part| {
            if budget > 0 {
                budget -= 1;
                parts.push(p);
            }
        };
        for f in 0..floors {
            let z = f as f64 * fh + (fh - wh) * 0.6;
            // Front (y = −D/2) and, for a plain box, back facades along x.
            let facades: &[f64] = if l_shape { &[-1.0] } else { &[-1.0, 1.0] };
            for &side in facades {
                for i in 0..per_floor {
                    let cx = -w / 2.0 + w * (i as f64 + 0.5) / per_floor as f64;
                    let hits_door =
                        door.is_some_and(|(dx, dw)| f == 0 && side < 0.0 && (cx - dx).abs() < (ww + dw) / 2.0 + 0.2);
                    if !hits_door {
                        push(&mut parts, block(cx, side * dp / 2.0, z, [ww, 2.0 * proj, wh]));
                    }
                }
            }
            // The left side (x = −W/2) spans the whole depth for both footprints.
            for i in 0..side_windows {
                let cy = -dp / 2.0 + dp * (i as f64 + 0.5) / side_windows as f64;
                push(&mut parts, block(-w / 2.0, cy, z, [2.0 * proj, ww, wh]));
                if !l_shape {
                    push(&mut parts, block(w / 2.0, cy, z, [2.0 * proj, ww, wh]));
                }
            }
        }
    }
    if d.chance("chimney", 0.45) {
        let cs = d.uniform("chimney_size", 0.4, 0.8);
        let (cx, cy) = if l_shape {
            (-w / 2.0 + bar_a / 2.0, -dp / 2.0 + bar_b / 2.0)
        } else {
            (d.uniform("chimney_x", -0.35, 0.35) * w, d.uniform("chimney_y", -0.25, 0.25) * dp)
        };
        let top = roof_top + d.uniform("chimney_rise", 0.3, 1.0);
        parts.push(block(cx, cy, chimney_base, [cs, cs, top - chimney_base]));
    }
    parts
}

/// A round or polygonal tower: optional plinth, a (tapered) body, a cone roof, battlements or a flat
/// cap, and a few windows.
pub(super) fn tower(d: &mut Draw) -> Vec<Part> {
    let k = d.pick("sides", &[4usize, 6, 8, 8, 10, 12, 12, 16]);
    let r = d.uniform("radius", 1.5, 4.0);
    let h = r * d.uniform("height_ratio", 2.0, 6.0);
    let phase = flat_phase(k);
    let rt = r * if d.chance("tapered", 0.4) { d.uniform("taper", 0.8, 0.97) } else { 1.0 };
    let mut parts = vec![frustum(k, r, rt, 0.0, h, phase)];
    if d.chance("plinth", 0.5) {
        let pr = r * d.uniform("plinth_ratio", 1.08, 1.25);
        let ph = d.uniform("plinth_height", 0.4, 1.5);
        parts.push(frustum(k, pr, pr * d.uniform("plinth_taper", 0.95, 1.0), 0.0, ph, phase));
    }
    // Faces of the k-gon: face j's outward normal points at angle phase + (j + ½)·2π/k.
    let apothem = |rad: f64| rad * (PI / k as f64).cos();
    let face_angle = |j: usize| phase + TAU * (j as f64 + 0.5) / k as f64;
    match d.variant("top", &[("cone", 2.0), ("battlements", 2.0), ("flat", 0.7)]) {
        "cone" => {
            let cr = rt * d.uniform("roof_overhang", 1.05, 1.3);
            let ch = cr * d.uniform("roof_height_ratio", 1.0, 2.5);
            parts.push(frustum(k, cr, 0.0, h, h + ch, phase));
        }
        "battlements" => {
            let cr = rt * d.uniform("crown_ratio", 1.08, 1.2);
            let crown_h = d.uniform("crown_height", 0.6, 1.4);
            parts.push(frustum(k, cr, cr, h - crown_h, h, phase));
            let per_face = if k <= 6 { 2 } else { 1 };
            let mh = d.uniform("merlon_height", 0.5, 1.0);
            let md = d.uniform("merlon_depth", 0.3, 0.6);
            let side = 2.0 * cr * (PI / k as f64).sin();
            let mw = side / per_face as f64 * d.uniform("merlon_fill", 0.4, 0.6);
            let corners = ngon(k, cr, phase);
            for j in 0..k {
                let (a, b) = (corners[j], corners[(j + 1) % k]);
                let ang = face_angle(j);
                let inward = [-ang.cos() * md * 0.45, -ang.sin() * md * 0.45];
                for i in 0..per_face {
                    let f = (i as f64 + 0.5) / per_face as f64;
                    let c = [a[0] + (b[0] - a[0]) * f + inward[0], a[1] + (b[1] - a[1]) * f + inward[1]];
                    parts.push(turned_block(c[0], c[1], h - 0.05, [md, mw, mh + 0.05], ang));
                }
            }
        }
        _ => {
            let fr = rt * d.uniform("cap_ratio", 1.03, 1.12);
            parts.push(frustum(k, fr, fr, h, h + d.uniform("cap_height", 0.2, 0.5), phase));
        }
    }
    let windows = d.int("windows", 0, 4.min(k));
    let mut used = Vec::new();
    for _ in 0..windows {
        let mut j = (d.raw(0.0, k as f64) as usize).min(k - 1);
        while used.contains(&j) {
            j = (j + 1) % k;
        }
        used.push(j);
        let z = h * d.raw(0.3, 0.8);
        let rz = r + (rt - r) * z / h;
        let side = 2.0 * rz * (PI / k as f64).sin();
        let ww = (side * 0.4).min(0.9);
        let wh = ww * d.raw(1.4, 2.2);
        parts.push(block(apothem(rz), 0.0, z - wh / 2.0, [0.3, ww, wh]).rotate_z(face_angle(j)));
    }
    parts
}

/// A bench: a slab or slatted seat on two panels or four legs, with an optional slatted backrest.
pub(super) fn bench(d: &mut Draw) -> Vec<Part> {
    let len = d.uniform("length", 1.0, 2.2);
    let dp = d.uniform("depth", 0.35, 0.5);
    let seat_h = d.uniform("seat_height", 0.4, 0.48);
    let t = d.uniform("seat_thickness", 0.03, 0.07);
    let under = seat_h - t;
    let mut parts = Vec::new();
    if d.variant("seat", &[("slab", 1.0), ("slats", 1.5)]) == "slab" {
        parts.push(block(0.0, 0.0, under, [len, dp, t]));
    } else {
        let n = d.int("slats", 2, 5);
        let sd = dp / n as f64 * d.uniform("slat_fill", 0.6, 0.85);
        for i in 0..n {
            parts.push(block(0.0, -dp / 2.0 + dp * (i as f64 + 0.5) / n as f64, under, [len, sd, t]));
        }
    }
    let pt = d.uniform("support_thickness", 0.04, 0.08);
    let inset = pt / 2.0 + len * d.uniform("support_inset", 0.03, 0.15);
    let sx = len / 2.0 - inset;
    if d.variant("supports", &[("panels", 1.0), ("legs", 1.0)]) == "panels" {
        let pd = dp * d.uniform("panel_depth_ratio", 0.8, 0.95);
        for s in [-1.0, 1.0] {
            parts.push(block(s * sx, 0.0, 0.0, [pt, pd, under]));
        }
    } else {
        let ly = dp / 2.0 - pt / 2.0 - 0.012;
        for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            parts.push(block(a * sx, b * ly, 0.0, [pt, pt, under]));
        }
        if d.chance("stretcher", 0.5) {
            parts.push(block(0.0, 0.0, under * 0.3, [2.0 * sx, pt * 0.6, pt * 0.8]));
        }
    }
    if d.chance("backrest", 0.5) {
        let bh = d.uniform("back_height", 0.25, 0.45);
        let pp = pt * 0.9;
        let yp = dp / 2.0 + pp / 2.0 - 0.01;
        for s in [-1.0, 1.0] {
            parts.push(block(s * sx, yp, under - 0.05, [pp, pp, bh + t + 0.05]));
        }
        let n = d.int("back_boards", 1, 3);
        let bb = (d.uniform("board_height", 0.06, 0.14)).min(bh / n as f64 * 0.8);
        for i in 0..n {
            let z = seat_h + bh - bb - i as f64 * (bh - bb) / n as f64;
            parts.push(block(0.0, yp, z, [len * 0.97, pp * 0.6, bb]));
        }
    }
    parts
}

/// A picket-style post of width `s` and height `h` with a pointed top, standing on `(x, y)`.
fn pointed_post(s: f64, h: f64, tip: f64, x: f64, y: f64) -> Part {
    let outline = [[-s / 2.0, 0.0], [s / 2.0, 0.0], [s / 2.0, h], [0.0, h + tip], [-s / 2.0, h]];
    extrude(&outline, 0.0, s).standing().translate([x, y + s / 2.0, 0.0])
}

/// A fence: posts (flat or pointed) joined by rails, optionally with pickets in front.
pub(super) fn fence(d: &mut Draw) -> Vec<Part> {
    let pickets = d.variant("style", &[("rails", 3.0), ("pickets", 2.0)]) == "pickets";
    let posts = if pickets { d.int("posts", 2, 4) } else { d.int("posts", 2, 5) };
    let spacing = if pickets { d.uniform("spacing", 0.8, 1.6) } else { d.uniform("spacing", 1.2, 2.5) };
    let ps = d.uniform("post_width", 0.08, 0.16);
    let ph = d.uniform("post_height", 0.8, 1.6);
    let pointed = d.chance("pointed_posts", 0.4);
    let tip = ps * d.uniform("tip_ratio", 0.4, 1.0);
    let xs: Vec<f64> = (0..posts).map(|i| (i as f64 - (posts - 1) as f64 / 2.0) * spacing).collect();
    let mut parts: Vec<Part> = xs
        .iter()
        .map(|&x| if pointed { pointed_post(ps, ph, tip, x, 0.0) } else { block(x, 0.0, 0.0, [ps, ps, ph]) })
        .collect();
    let rails = if pickets { 2 } else { d.int("rails", 1, 3) };
    let rh = d.uniform("rail_height", 0.06, 0.14);
    let rt = d.uniform("rail_thickness", 0.03, 0.06);
    let ext = d.uniform("rail_overrun", 0.02, 0.15);
    let front = pickets || d.chance("rails_in_front", 0.5);
    let ry = if front { -ps / 2.0 - rt / 2.0 + 0.005 } else { 0.0 };
    let span = xs[posts - 1] - xs[0] + ps + 2.0 * ext;
    for j in 0..rails {
        let z = ph * (0.2 + 0.65 * (j as f64 + 0.5) / rails as f64) - rh / 2.0;
        parts.push(block(0.0, ry, z, [span, rt, rh]));
    }
    if pickets {
        let n = d.int("pickets_per_section", 2, 6);
        let pw = d.uniform("picket_width", 0.06, 0.12).min(spacing / (n as f64 + 1.0) * 0.7);
        let pkh = ph * d.uniform("picket_height_ratio", 0.7, 1.0);
        let pt = d.uniform("picket_thickness", 0.015, 0.03);
        let pointed_pickets = d.chance("pointed_pickets", 0.6);
        let py = ry - rt / 2.0 - pt / 2.0 + 0.003;
        for &x0 in &xs[..posts - 1] {
            for i in 0..n {
                let x = x0 + spacing * (i + 1) as f64 / (n + 1) as f64;
                parts.push(if pointed_pickets {
                    let outline =
                        [[-pw / 2.0, 0.0], [pw / 2.0, 0.0], [pw / 2.0, pkh], [0.0, pkh + pw * 0.6], [-pw / 2.0, pkh]];
                    extrude(&outline, 0.0, pt).standing().translate([x, py + pt / 2.0, 0.02])
                } else {
                    block(x, py, 0.02, [pw, pt, pkh])
                });
            }
        }
    }
    parts
}

/// A low-poly tree: a tapered trunk under stacked cones (pine), a rough ball, a cluster of balls, or
/// a tall ellipsoid (poplar).
pub(super) fn tree(d: &mut Draw) -> Vec<Part> {
    let tk = d.pick("trunk_sides", &[5usize, 6, 6, 7, 8]);
    let tr = d.uniform("trunk_radius", 0.06, 0.25);
    let taper = d.uniform("trunk_taper", 0.55, 0.9);
    let clear = d.uniform("trunk_clear_height", 0.5, 2.0);
    let phase = d.raw(0.0, TAU);
    let mut parts = Vec::new();
    let trunk_top = match d.variant("crown", &[("pine", 2.0), ("round", 2.0), ("cluster", 1.0), ("poplar", 1.0)]) {
        "pine" => {
            let tiers = d.int("tiers", 1, 4);
            let r0 = d.uniform("crown_radius", 0.5, 1.4).max(tr * 3.0);
            let shrink = d.uniform("tier_shrink", 0.62, 0.85);
            let ck = d.pick("crown_sides", &[6usize, 7, 8, 8, 10, 12]);
            let hr = d.uniform("tier_height_ratio", 1.0, 1.8);
            let overlap = d.uniform("tier_step", 0.35, 0.6);
            // Conifers branch low: the lowest tier starts under half the clear height.
            let base = clear * 0.45;
            let mut z = base;
            for i in 0..tiers {
                let ri = r0 * shrink.powi(i as i32);
                let hi = ri * hr * if i + 1 == tiers { 1.3 } else { 1.0 };
                parts.push(frustum(ck, ri, 0.0, z, z + hi, phase + i as f64 * PI / ck as f64));
                z += hi * overlap;
            }
            base + r0 * hr * 0.3
        }
        "round" => {
            let big_r = d.uniform("crown_radius", 0.5, 1.5).max(tr * 3.0);
            let sz = d.uniform("crown_stretch_z", 0.8, 1.3);
            let zc = clear + big_r * sz * 0.85;
            parts.push(blob(d, big_r, sz).translate([0.0, 0.0, zc]));
            zc
        }
        "cluster" => {
            let n = d.int("balls", 2, 4);
            let big_r = d.uniform("crown_radius", 0.5, 1.3).max(tr * 3.0);
            let sz = d.uniform("crown_stretch_z", 0.8, 1.2);
            let zc = clear + big_r * sz * 0.85;
            parts.push(blob(d, big_r, sz).translate([0.0, 0.0, zc]));
            let a0 = d.raw(0.0, TAU);
            for i in 1..n {
                let a = a0 + TAU * i as f64 / (n - 1) as f64;
                let ri = big_r * d.raw(0.55, 0.8);
                let off = big_r * d.raw(0.45, 0.7);
                let z = zc + big_r * d.raw(-0.2, 0.5);
                parts.push(blob(d, ri, sz).translate([off * a.cos(), off * a.sin(), z]));
            }
            zc
        }
        _ => {
            let seg = d.pick("crown_segments", &[6usize, 8, 8, 10]);
            let rings = d.int("crown_rings", 4, 6);
            let big_r = d.uniform("crown_radius", 0.35, 0.8).max(tr * 2.5);
            let sz = d.uniform("crown_stretch_z", 1.8, 3.0);
            let zc = clear + big_r * sz * 0.85;
            parts.push(low_sphere(seg, rings).scale([big_r, big_r, big_r * sz]).translate([0.0, 0.0, zc]));
            zc
        }
    };
    parts.push(frustum(tk, tr, tr * taper, 0.0, trunk_top, phase));
    parts
}

/// A rough ball of radius `r` (a perturbed icosphere), stretched by `sz` vertically, centred at 0.
fn blob(d: &mut Draw, r: f64, sz: f64) -> Part {
    let sub = if d.coin() { 0 } else { 1 };
    let rough = d.raw(0.06, 0.18);
    let mut part = icosphere(sub);
    for v in &mut part.verts {
        let k = 1.0 + d.raw(-rough, rough);
        *v = [v[0] * k, v[1] * k, v[2] * k];
    }
    part.rotate_z(d.raw(0.0, TAU)).scale([r, r, r * sz])
}

/// A classical column: square plinth (one or two steps), optional torus moulding, a (tapered) shaft,
/// an optional flared echinus and a square abacus.
pub(super) fn column(d: &mut Draw) -> Vec<Part> {
    let a = d.uniform("plinth_width", 0.4, 1.0);
    let plinth_h = a * d.uniform("plinth_height_ratio", 0.15, 0.4);
    let k = d.pick("sides", &[8usize, 10, 12, 12, 16, 16, 20]);
    let sr = a * d.uniform("shaft_radius_ratio", 0.3, 0.42);
    let sh = a * d.uniform("shaft_height_ratio", 3.0, 8.0);
    let taper = if d.chance("tapered", 0.5) { d.uniform("taper", 0.8, 0.97) } else { 1.0 };
    let phase = if d.coin() { 0.0 } else { PI / k as f64 };
    let mut parts = vec![block(0.0, 0.0, 0.0, [a, a, plinth_h])];
    let mut base = plinth_h;
    if d.chance("second_step", 0.4) {
        let a2 = a * d.uniform("step_ratio", 0.8, 0.92);
        let h2 = plinth_h * d.uniform("step_height_ratio", 0.3, 0.7);
        parts.push(block(0.0, 0.0, base, [a2, a2, h2]));
        base += h2;
    }
    if d.chance("torus", 0.35) {
        let m = d.pick("torus_minor_segments", &[3usize, 4, 4, 6]);
        let tube = sr * d.uniform("torus_tube_ratio", 0.1, 0.2);
        let profile: Vec<P2> =
            ngon(m, tube, 0.0).into_iter().map(|[x, z]| [sr * 0.98 + x, base + tube * 0.8 + z]).collect();
        parts.push(revolve_loop(&profile, k, phase + PI / k as f64));
    }
    let top = base + sh;
    parts.push(frustum(k, sr, sr * taper, base, top, phase));
    let mut cap = top;
    if d.chance("echinus", 0.6) {
        let eh = a * d.uniform("echinus_height_ratio", 0.1, 0.25);
        let er = a * d.uniform("echinus_radius_ratio", 0.42, 0.5);
        parts.push(frustum(k, sr * taper * 0.97, er, top - 0.01 * a, top + eh, phase));
        cap = top + eh;
    }
    let ab = a * d.uniform("abacus_ratio", 0.85, 1.05);
    parts.push(block(0.0, 0.0, cap, [ab, ab, a * d.uniform("abacus_height_ratio", 0.1, 0.25)]));
    parts
}

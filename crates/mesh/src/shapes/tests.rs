//! Validity tests over every family and many seeds.

use std::collections::{HashMap, HashSet};

use proptest::prelude::*;

use super::*;
use crate::geom;

fn only(family: Family, yaw: Yaw) -> ShapeOptions {
    ShapeOptions { families: vec![family], yaw, ..ShapeOptions::default() }
}

/// The faces of each connected component (faces joined through shared vertex indices).
fn components(mesh: &Mesh) -> Vec<Vec<usize>> {
    let mut parent: Vec<usize> = (0..mesh.num_vertices()).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for f in mesh.faces() {
        for k in 1..3 {
            let (a, b) = (root(&mut parent, f[0] as usize), root(&mut parent, f[k] as usize));
            parent[a] = b;
        }
    }
    let mut groups: HashMap<usize, Vec<usize>> = HashMap::new();
    for (fi, f) in mesh.faces().iter().enumerate() {
        groups.entry(root(&mut parent, f[0] as usize)).or_default().push(fi);
    }
    let mut out: Vec<Vec<usize>> = groups.into_values().collect();
    out.sort();
    out
}

/// Everything the module documentation promises about a shape; `Err` says what is wrong.
fn check(shape: &Shape, opts: &ShapeOptions) -> Result<(), String> {
    let m = &shape.mesh;
    let n = m.num_faces();
    if n < opts.min_faces || n > opts.max_faces {
        return Err(format!("{n} faces, outside {}..={}", opts.min_faces, opts.max_faces));
    }
    let (lo, hi) = shape.family.face_range();
    if n < lo || n > hi {
        return Err(format!("{n} faces, outside the declared range {lo}..={hi}"));
    }
    let bbox = m.bbox();
    let diag = geom::norm(bbox.extent());
    if bbox.min[2].abs() > 1e-6 * diag || bbox.center()[0].abs() > 1e-6 * diag || bbox.center()[1].abs() > 1e-6 * diag {
        return Err(format!("not standing on z = 0 centred in x, y: {bbox:?}"));
    }
    // Every directed edge once, and its reverse present: closed, edge-manifold, consistently oriented.
    let mut directed = HashSet::new();
    for (fi, f) in m.faces().iter().enumerate() {
        for k in 0..3 {
            if !directed.insert((f[k], f[(k + 1) % 3])) {
                return Err(format!("directed edge {}→{} used twice (face {fi})", f[k], f[(k + 1) % 3]));
            }
        }
    }
    if let Some(&(a, b)) = directed.iter().find(|&&(a, b)| !directed.contains(&(b, a))) {
        return Err(format!("edge {a}→{b} has no opposite: a hole"));
    }
    for fi in 0..n {
        if m.face_area(fi) <= 1e-9 * diag * diag {
            return Err(format!("face {fi} is degenerate: {:?}", m.triangle(fi)));
        }
    }
    let mut seen = HashSet::new();
    for f in m.faces() {
        let mut key = *f;
        key.sort_unstable();
        if !seen.insert(key) {
            return Err(format!("duplicate face {f:?}"));
        }
    }
    // No two vertices at the same position, even in different parts; none unused.
    let mut positions = HashSet::new();
    for v in m.vertices() {
        if !positions.insert(v.map(f32::to_bits)) {
            return Err(format!("duplicate vertex position {v:?}"));
        }
    }
    let used: HashSet<u32> = m.faces().iter().flatten().copied().collect();
    if used.len() != m.num_vertices() {
        return Err(format!("{} of {} vertices unused", m.num_vertices() - used.len(), m.num_vertices()));
    }
    let comps = components(m);
    if shape.params["parts"] != comps.len() {
        return Err(format!("{} components but params say {}", comps.len(), shape.params["parts"]));
    }
    if !shape.family.is_assembly() && comps.len() != 1 {
        return Err(format!("a single-part family has {} parts", comps.len()));
    }
    for faces in &comps {
        let verts: HashSet<u32> = faces.iter().flat_map(|&f| m.faces()[f]).collect();
        let volume: f64 = faces
            .iter()
            .map(|&f| {
                let [a, b, c] = m.triangle(f);
                geom::dot(a, geom::cross(b, c)) / 6.0
            })
            .sum();
        if volume <= 1e-9 * diag.powi(3) {
            return Err(format!("a part has signed volume {volume}: inward or flat"));
        }
        // Euler characteristic: 2 for a sphere-like part, 0 for a ring (torus, lamp-shade shell).
        let euler = verts.len() as i64 - (faces.len() * 3 / 2) as i64 + faces.len() as i64;
        let ring_ok = shape.family.is_assembly() || shape.family == Family::Torus;
        if !(euler == 2 || (euler == 0 && ring_ok)) {
            return Err(format!("a part has Euler characteristic {euler}"));
        }
    }
    Ok(())
}

#[track_caller]
fn assert_clean(seed: u64, opts: &ShapeOptions) -> Shape {
    let shape = procedural(seed, opts);
    if let Err(e) = check(&shape, opts) {
        panic!("{} seed {seed}: {e}\nparams: {}", shape.family, shape.params);
    }
    shape
}

#[test]
fn every_family_is_clean_for_many_seeds() {
    for family in Family::ALL {
        for (i, yaw) in [Yaw::Free, Yaw::Quarter, Yaw::None].into_iter().enumerate() {
            let opts = only(family, yaw);
            let count = if i == 0 { 50 } else { 10 };
            for seed in 0..count {
                let shape = assert_clean(seed, &opts);
                assert_eq!(shape.family, family);
            }
        }
    }
}

#[test]
fn generation_is_deterministic() {
    for family in Family::ALL {
        let opts = only(family, Yaw::Free);
        for seed in [0, 1, 99, u64::MAX] {
            assert_eq!(procedural(seed, &opts), procedural(seed, &opts), "{family} seed {seed}");
        }
    }
    let opts = ShapeOptions::default();
    assert_eq!(procedural(12345, &opts), procedural(12345, &opts));
}

#[test]
fn different_seeds_give_different_meshes() {
    for family in Family::ALL {
        let opts = only(family, Yaw::None);
        let meshes: Vec<Mesh> = (0..20).map(|s| procedural(s, &opts).mesh).collect();
        for i in 0..meshes.len() {
            for j in i + 1..meshes.len() {
                assert_ne!(meshes[i], meshes[j], "{family}: seeds {i} and {j} give the same mesh");
            }
        }
    }
}

#[test]
fn quarter_yaw_keeps_boxes_axis_aligned() {
    let mut swapped = 0;
    for seed in 0..50 {
        let shape = assert_clean(seed, &only(Family::Box, Yaw::Quarter));
        let bbox = shape.mesh.bbox();
        for v in shape.mesh.vertices() {
            for k in 0..3 {
                let c = v[k] as f64;
                assert!(c == bbox.min[k] || c == bbox.max[k], "seed {seed}: vertex {v:?} is off the box corners");
            }
        }
        let p = &shape.params;
        let (w, d, h) = (p["width"].as_f64().unwrap(), p["depth"].as_f64().unwrap(), p["height"].as_f64().unwrap());
        let e = bbox.extent();
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-3 * b;
        assert!(close(e[2], h));
        let quarter = p["yaw_deg"].as_f64().unwrap();
        assert!([0.0, 90.0, 180.0, 270.0].contains(&quarter));
        if quarter == 90.0 || quarter == 270.0 {
            assert!(close(e[0], d) && close(e[1], w), "seed {seed}: {e:?} vs {w} × {d}");
            swapped += 1;
        } else {
            assert!(close(e[0], w) && close(e[1], d), "seed {seed}: {e:?} vs {w} × {d}");
        }
    }
    assert!(swapped > 0 && swapped < 50, "quarter turns should sometimes swap width and depth");
}

#[test]
fn free_yaw_turns_shapes() {
    let turned = (0..20)
        .filter(|&seed| {
            let m = procedural(seed, &only(Family::Box, Yaw::Free)).mesh;
            let b = m.bbox();
            m.vertices().iter().any(|v| v[0] as f64 != b.min[0] && v[0] as f64 != b.max[0])
        })
        .count();
    assert!(turned >= 18, "only {turned} of 20 freely yawed boxes are turned");
    // Without yaw, a box is exactly as drawn.
    let shape = procedural(3, &only(Family::Box, Yaw::None));
    let e = shape.mesh.bbox().extent();
    assert!((e[0] - shape.params["width"].as_f64().unwrap()).abs() < 1e-3 * e[0]);
    assert_eq!(shape.params["yaw_deg"], 0.0);
}

#[test]
fn face_budget_is_respected() {
    for (min_faces, max_faces) in [(4, 24), (12, 40), (60, 100), (150, 400)] {
        for family in Family::ALL {
            let (lo, hi) = family.face_range();
            let opts = ShapeOptions { families: vec![family], min_faces, max_faces, yaw: Yaw::Free };
            if lo > max_faces || hi < min_faces {
                assert!(opts.validate().is_err(), "{family} cannot meet {min_faces}..={max_faces}");
                continue;
            }
            for seed in 0..8 {
                assert_clean(seed, &opts);
            }
        }
        // All families mixed: families that cannot fit are skipped, the rest re-drawn.
        let opts = ShapeOptions { families: Vec::new(), min_faces, max_faces, yaw: Yaw::Quarter };
        for seed in 0..30 {
            assert_clean(seed, &opts);
        }
    }
}

#[test]
fn invalid_options_are_rejected() {
    let bad = ShapeOptions { min_faces: 50, max_faces: 40, ..ShapeOptions::default() };
    assert!(bad.validate().is_err());
    let bad = ShapeOptions { families: vec![Family::Box], min_faces: 14, ..ShapeOptions::default() };
    assert!(bad.validate().unwrap_err().to_string().contains("no chosen shape family"));
    assert!(ShapeOptions::default().validate().is_ok());
}

#[test]
#[should_panic(expected = "min_faces 10 is greater than max_faces 5")]
fn generate_panics_on_invalid_options() {
    procedural(0, &ShapeOptions { min_faces: 10, max_faces: 5, ..ShapeOptions::default() });
}

#[test]
fn try_generate_explains_impossible_budgets() {
    let e = try_procedural(0, &ShapeOptions { min_faces: 10, max_faces: 5, ..ShapeOptions::default() }).unwrap_err();
    assert!(e.to_string().contains("greater than"), "{e}");
    // Closed triangle meshes have an even face count: a window holding only 13 cannot be met.
    let e = try_procedural(0, &ShapeOptions { min_faces: 13, max_faces: 13, ..ShapeOptions::default() }).unwrap_err();
    assert!(e.to_string().contains("too narrow"), "{e}");
}

#[test]
fn family_names_round_trip() {
    let names: HashSet<&str> = Family::ALL.iter().map(|f| f.name()).collect();
    assert_eq!(names.len(), Family::ALL.len());
    for f in Family::ALL {
        assert_eq!(f.name().parse::<Family>().unwrap(), f);
        assert_eq!(f.to_string(), f.name());
        assert_eq!(serde_json::to_value(f).unwrap(), f.name(), "serde and name() must agree");
    }
    assert_eq!("UV-Sphere".parse::<Family>().unwrap(), Family::UvSphere);
    assert!("teapot".parse::<Family>().unwrap_err().to_string().contains("extrude_l"));
    for y in [Yaw::None, Yaw::Quarter, Yaw::Free] {
        assert_eq!(y.name().parse::<Yaw>().unwrap(), y);
        assert_eq!(serde_json::to_value(y).unwrap(), y.name());
    }
    assert!("sideways".parse::<Yaw>().is_err());
}

#[test]
fn default_options_reach_every_family() {
    let opts = ShapeOptions::default();
    let mut counts: HashMap<Family, usize> = HashMap::new();
    for seed in 0..900 {
        let shape = assert_clean(seed, &opts);
        *counts.entry(shape.family).or_default() += 1;
    }
    for f in Family::ALL {
        assert!(counts.get(&f).copied().unwrap_or(0) >= 10, "{f} drawn {:?} times in 900", counts.get(&f));
    }
}

/// Face-count statistics per family (run with `--nocapture` to see the table).
#[test]
fn face_count_table() {
    let seeds = 400u64;
    println!("{:<12} {:>5} {:>5} {:>7} {:>5} {:>9}", "family", "min", "max", "mean", "parts", "declared");
    for family in Family::ALL {
        let opts = only(family, Yaw::Free);
        let shapes: Vec<Shape> = (0..seeds).map(|s| procedural(s, &opts)).collect();
        let faces: Vec<usize> = shapes.iter().map(|s| s.mesh.num_faces()).collect();
        let parts: Vec<u64> = shapes.iter().map(|s| s.params["parts"].as_u64().unwrap()).collect();
        let (lo, hi) = family.face_range();
        let (fmin, fmax) = (*faces.iter().min().unwrap(), *faces.iter().max().unwrap());
        assert!(lo <= fmin && fmax <= hi, "{family}: observed {fmin}..={fmax}, declared {lo}..={hi}");
        println!(
            "{:<12} {:>5} {:>5} {:>7.1} {:>2}-{:<2} {:>4}-{}",
            family.name(),
            fmin,
            fmax,
            faces.iter().sum::<usize>() as f64 / seeds as f64,
            parts.iter().min().unwrap(),
            parts.iter().max().unwrap(),
            lo,
            hi
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn any_seed_gives_a_clean_shape(seed in any::<u64>(), yaw in 0u8..3) {
        let yaw = [Yaw::None, Yaw::Quarter, Yaw::Free][yaw as usize];
        let opts = ShapeOptions { yaw, ..ShapeOptions::default() };
        let shape = procedural(seed, &opts);
        prop_assert!(check(&shape, &opts).is_ok(), "{} seed {seed}: {:?}", shape.family, check(&shape, &opts));
    }
}

/// A longer sweep for rare failures: `cargo test -p tssr-mesh stress -- --ignored`.
#[test]
#[ignore = "slow sweep over many seeds"]
fn stress_many_seeds() {
    let mut failures = Vec::new();
    for family in Family::ALL {
        let opts = only(family, Yaw::Free);
        for seed in 0..3000 {
            let shape = procedural(seed, &opts);
            if let Err(e) = check(&shape, &opts) {
                failures.push(format!("{family} seed {seed}: {e}"));
            }
        }
    }
    assert!(failures.is_empty(), "{} failures:\n{}", failures.len(), failures[..failures.len().min(40)].join("\n"));
}

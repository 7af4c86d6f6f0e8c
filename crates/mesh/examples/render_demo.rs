//! Render a few hand-built meshes and point clouds to `/tmp/render_*.png`, to look at.
//!
//! ```text
//! cargo run --release -p tssr-mesh --example render_demo [OUT_DIR]
//! ```

use std::path::{Path, PathBuf};
use std::time::Instant;

use tssr_mesh::pointcloud::sample_points;
use tssr_mesh::render::{render_mesh, render_panels, render_points, Item, Panel, RenderOptions};
use tssr_mesh::{Mesh, PointCloud};

/// The unit cube `[0, 1]^3`, faces outward.
fn cube() -> Mesh {
    let v = (0..8u32).map(|i| [(i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32]).collect();
    let f = vec![
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];
    Mesh::new(v, f).unwrap()
}

/// A regular icosahedron of circumradius 1, faces outward.
fn icosahedron() -> Mesh {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let n = (1.0 + t * t).sqrt();
    let v: Vec<[f32; 3]> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .iter()
    .map(|p| p.map(|c| c / n))
    .collect();
    let f = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    Mesh::new(v, f).unwrap()
}

/// A low-poly "house": a box with a gable roof, z up, with some faces wrong on purpose when `broken`
/// (one flipped roof face and a missing wall triangle).
fn house(broken: bool) -> Mesh {
    let v = vec![
        [0.0, 0.0, 0.0],
        [2.0, 0.0, 0.0],
        [2.0, 1.4, 0.0],
        [0.0, 1.4, 0.0],
        [0.0, 0.0, 1.0],
        [2.0, 0.0, 1.0],
        [2.0, 1.4, 1.0],
        [0.0, 1.4, 1.0],
        [0.0, 0.7, 1.6],
        [2.0, 0.7, 1.6],
    ];
    let mut f = vec![
        [0, 3, 2],
        [0, 2, 1], // floor
        [0, 1, 5],
        [0, 5, 4], // front wall (y = 0)
        [2, 3, 7],
        [2, 7, 6], // back wall
        [1, 2, 6],
        [1, 6, 5], // right wall
        [3, 0, 4],
        [3, 4, 7], // left wall
        [4, 5, 9],
        [4, 9, 8], // front roof
        [6, 7, 8],
        [6, 8, 9], // back roof
        [5, 6, 9], // right gable
        [7, 4, 8], // left gable
    ];
    if broken {
        f[11] = [4, 8, 9]; // flipped
        f.remove(3); // a hole in the front wall
    }
    Mesh::new(v, f).unwrap()
}

/// A UV sphere with `rings` × `segments` quads (about `2 * rings * segments` faces), centred at `c`.
fn sphere(rings: u32, segments: u32, c: [f32; 3], r: f32) -> Mesh {
    let mut v = vec![[c[0], c[1], c[2] + r]];
    for i in 1..rings {
        let th = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..segments {
            let ph = std::f32::consts::TAU * j as f32 / segments as f32;
            v.push([c[0] + r * th.sin() * ph.cos(), c[1] + r * th.sin() * ph.sin(), c[2] + r * th.cos()]);
        }
    }
    v.push([c[0], c[1], c[2] - r]);
    let last = v.len() as u32 - 1;
    let at = |i: u32, j: u32| 1 + (i - 1) * segments + j % segments;
    let mut f = Vec::new();
    for j in 0..segments {
        f.push([0, at(1, j), at(1, j + 1)]);
        f.push([last, at(rings - 1, j + 1), at(rings - 1, j)]);
    }
    for i in 1..rings - 1 {
        for j in 0..segments {
            f.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
            f.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
    Mesh::new(v, f).unwrap()
}

fn save(img: &tssr_mesh::render::Image, dir: &Path, name: &str, started: Instant) {
    let path = dir.join(name);
    img.save_png(&path).unwrap();
    println!("{} ({}x{}, {:.0} ms)", path.display(), img.width(), img.height(), started.elapsed().as_secs_f64() * 1e3);
}

fn main() {
    let dir = std::env::args().nth(1).map(PathBuf::from).unwrap_or_else(|| PathBuf::from("/tmp"));
    let wire = RenderOptions { wireframe: true, ..RenderOptions::default() };
    let four = RenderOptions { views: 4, width: 384, height: 384, ..wire.clone() };

    let t = Instant::now();
    save(&render_mesh(&cube(), &RenderOptions::default()), &dir, "render_cube.png", t);
    let t = Instant::now();
    save(&render_mesh(&cube(), &wire), &dir, "render_cube_wire.png", t);
    let t = Instant::now();
    save(&render_mesh(&icosahedron(), &four), &dir, "render_ico_views.png", t);
    let t = Instant::now();
    save(&render_mesh(&house(true), &four), &dir, "render_house_broken.png", t);

    let ico = icosahedron();
    let pts = sample_points(&ico, 2048, 7).unwrap();
    let t = Instant::now();
    save(&render_points(&pts, &RenderOptions::default()), &dir, "render_points.png", t);
    let bare = PointCloud::new(pts.points().to_vec(), None).unwrap();
    let t = Instant::now();
    save(&render_points(&bare, &RenderOptions::default()), &dir, "render_points_bare.png", t);

    let good = house(false);
    let bad = house(true);
    let house_pts = sample_points(&good, 4096, 7).unwrap();
    let panels = [
        Panel::new(Item::Points(&house_pts), "input points"),
        Panel::new(Item::Mesh(&bad), format!("generated {} faces", bad.num_faces())),
        Panel::new(Item::Mesh(&good), format!("ground truth {} faces", good.num_faces())),
    ];
    let t = Instant::now();
    save(
        &render_panels(&panels, &RenderOptions { width: 384, height: 384, ..wire.clone() }),
        &dir,
        "render_panels.png",
        t,
    );
    let t = Instant::now();
    save(
        &render_panels(&panels, &RenderOptions { width: 256, height: 256, views: 3, ..wire.clone() }),
        &dir,
        "render_panels_views.png",
        t,
    );

    let dense = sphere(71, 72, [1e4, -5e3, 200.0], 30.0); // ~10k faces, far from the origin
    println!("dense sphere: {} faces", dense.num_faces());
    let t = Instant::now();
    save(&render_mesh(&dense, &wire), &dir, "render_dense_wire.png", t);
    // Every glyph of the caption font, on empty panels.
    let empty = Mesh::empty();
    let glyphs = [
        Panel::new(Item::Mesh(&empty), "ABCDEFGHIJKLMNOPQRSTUVWXYZ"),
        Panel::new(Item::Mesh(&empty), "abcdefghijklmnopqrstuvwxyz"),
        Panel::new(Item::Mesh(&empty), "0123456789 !\"#$%&'()*+,-./:;<=>?@[\\]^_`{|}~"),
    ];
    let t = Instant::now();
    save(
        &render_panels(&glyphs, &RenderOptions { width: 560, height: 64, ..wire.clone() }),
        &dir,
        "render_font.png",
        t,
    );
    let low = sphere(6, 8, [0.0; 3], 1.0);
    let t = Instant::now();
    save(&render_mesh(&low, &wire), &dir, "render_lowpoly_sphere.png", t);
}

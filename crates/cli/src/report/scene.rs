//! The 3D scene of one case for the page's viewer (`viewer.js`): the input points, the generated mesh
//! and the ground truth, all in the model's unit frame (z up) so they share one camera, as compact
//! JSON (one object a case) the page embeds.
//!
//! Format (`v` = 1): `lo`/`ext` the box the coordinates are quantised to (per axis: x = lo + q /
//! 65535 · ext), `c`/`r` the centre and radius of the sphere the camera frames (the PNG renderer's
//! frame: the union's box centre, the farthest point from it); `points` (or `null`): `n` shown of
//! `total`, `p` base64 of little-endian u16 x, y, z per point, `nrm` base64 of i8 normals (×127);
//! `gen` and `gt` (or `null`): `nv`, `nf`, `p` (u16 x, y, z per vertex as above), `f` base64 of the
//! faces' corner indices (u16 when `iw` = 2, u32 when 4). An empty output is `gen` with `nf` = 0. (The
//! viewer finds the non-manifold and open edges it marks from the faces.)

use base64::engine::general_purpose::STANDARD as B64;
use base64::Engine as _;
use serde::Serialize;
use tssr_mesh::{Mesh, PointCloud};

/// The most input points a view shows (an even subset of the model's input).
pub const MAX_POINTS: usize = 2000;
/// Quantisation levels of a coordinate.
const LEVELS: f64 = 65535.0;

#[derive(Serialize)]
struct SceneJson {
    v: u32,
    lo: [f64; 3],
    ext: [f64; 3],
    c: [f64; 3],
    r: f64,
    points: Option<PointsJson>,
    gen: Option<MeshJson>,
    gt: Option<MeshJson>,
}

#[derive(Serialize)]
struct PointsJson {
    n: usize,
    total: usize,
    p: String,
    nrm: Option<String>,
}

#[derive(Serialize)]
struct MeshJson {
    nv: usize,
    nf: usize,
    p: String,
    f: String,
    iw: u8,
}

/// The box and sphere of every finite coordinate of `points`.
struct Bounds {
    lo: [f64; 3],
    hi: [f64; 3],
}

impl Bounds {
    fn of<'a>(points: impl Iterator<Item = &'a [f32; 3]> + Clone) -> (Bounds, [f64; 3], f64) {
        let mut b = Bounds { lo: [f64::INFINITY; 3], hi: [f64::NEG_INFINITY; 3] };
        for p in points.clone().filter(|p| p.iter().all(|x| x.is_finite())) {
            for (k, &x) in p.iter().enumerate() {
                b.lo[k] = b.lo[k].min(x as f64);
                b.hi[k] = b.hi[k].max(x as f64);
            }
        }
        if b.lo[0] > b.hi[0] {
            return (Bounds { lo: [-1.0; 3], hi: [1.0; 3] }, [0.0; 3], 1.0);
        }
        let c: [f64; 3] = std::array::from_fn(|k| 0.5 * (b.lo[k] + b.hi[k]));
        let r2 = points
            .filter(|p| p.iter().all(|x| x.is_finite()))
            .map(|p| (0..3).map(|k| (p[k] as f64 - c[k]).powi(2)).sum::<f64>())
            .fold(0.0, f64::max);
        let r = r2.sqrt();
        (b, c, if r > 1e-12 { r } else { 1.0 })
    }

    fn ext(&self) -> [f64; 3] {
        std::array::from_fn(|k| self.hi[k] - self.lo[k])
    }

    /// Base64 of the u16 quantised coordinates of `points` in this box.
    fn quantise(&self, points: impl Iterator<Item = [f32; 3]>) -> String {
        let ext = self.ext();
        let mut bytes = Vec::new();
        for p in points {
            for k in 0..3 {
                let t = if ext[k] > 0.0 { (p[k] as f64 - self.lo[k]) / ext[k] } else { 0.0 };
                // NaN (never in a valid mesh) maps to 0 with the clamp's NaN-to-zero cast.
                let q = (t * LEVELS).round().clamp(0.0, LEVELS) as u16;
                bytes.extend_from_slice(&q.to_le_bytes());
            }
        }
        B64.encode(bytes)
    }
}

fn mesh_json(mesh: &Mesh, bounds: &Bounds) -> MeshJson {
    let wide = mesh.num_vertices() > 1 << 16;
    let mut f = Vec::with_capacity(mesh.num_faces() * if wide { 12 } else { 6 });
    for &i in mesh.faces().iter().flatten() {
        if wide {
            f.extend_from_slice(&i.to_le_bytes());
        } else {
            f.extend_from_slice(&(i as u16).to_le_bytes());
        }
    }
    MeshJson {
        nv: mesh.num_vertices(),
        nf: mesh.num_faces(),
        p: bounds.quantise(mesh.vertices().iter().copied()),
        f: B64.encode(f),
        iw: if wide { 4 } else { 2 },
    }
}

/// One case's scene: its JSON and what the captions say about it.
pub struct Scene {
    /// The JSON the page embeds (the format above).
    pub json: String,
    /// Points of the model's input, and how many the view shows.
    pub points: usize,
    pub points_shown: usize,
    /// Faces of the reference mesh, when there is one.
    pub reference_faces: Option<usize>,
}

impl Scene {
    /// The scene of `cloud` (at most [`MAX_POINTS`] of its points shown), the generated mesh and the
    /// reference, all in one frame. Empty items are fine (an empty `generated` shows "empty output").
    pub fn new(cloud: &PointCloud, generated: &Mesh, reference: Option<&Mesh>) -> Scene {
        let json = scene_json(cloud, generated, reference);
        let points_shown = shown(cloud.len()).len();
        Scene { json, points: cloud.len(), points_shown, reference_faces: reference.map(Mesh::num_faces) }
    }
}

/// The indices of the points shown of `n`: all of them, or [`MAX_POINTS`] evenly spread.
fn shown(n: usize) -> Vec<usize> {
    let k = n.min(MAX_POINTS);
    (0..k).map(|j| j * n / k).collect()
}

fn scene_json(cloud: &PointCloud, generated: &Mesh, reference: Option<&Mesh>) -> String {
    let idx = shown(cloud.len());
    let generated = generated.without_unreferenced();
    let reference = reference.map(Mesh::without_unreferenced);
    let all = idx
        .iter()
        .map(|&i| &cloud.points()[i])
        .chain(generated.vertices())
        .chain(reference.iter().flat_map(|m| m.vertices()));
    let (bounds, c, r) = Bounds::of(all);
    let points = (!idx.is_empty()).then(|| PointsJson {
        n: idx.len(),
        total: cloud.len(),
        p: bounds.quantise(idx.iter().map(|&i| cloud.points()[i])),
        nrm: cloud.has_normals().then(|| {
            let nrm = idx.iter().flat_map(|&i| cloud.normals()[i]);
            B64.encode(nrm.map(|x| (x * 127.0).round().clamp(-127.0, 127.0) as i8 as u8).collect::<Vec<u8>>())
        }),
    });
    let json = SceneJson {
        v: 1,
        lo: bounds.lo,
        ext: bounds.ext(),
        c,
        r,
        points,
        gen: Some(mesh_json(&generated, &bounds)),
        gt: reference.as_ref().map(|m| mesh_json(m, &bounds)),
    };
    serde_json::to_string(&json).expect("a scene of numbers and strings serialises")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetra() -> Mesh {
        let v = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        Mesh::new(v, vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]).unwrap()
    }

    fn decode_u16(s: &str) -> Vec<u16> {
        B64.decode(s).unwrap().chunks(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect()
    }

    #[test]
    fn a_scene_round_trips_through_its_quantisation() {
        let cloud = tssr_mesh::pointcloud::sample_points(&tetra(), 5000, 1).unwrap();
        let scene = Scene::new(&cloud, &tetra(), Some(&tetra()));
        assert_eq!((scene.points, scene.points_shown, scene.reference_faces), (5000, MAX_POINTS, Some(4)));
        let s: serde_json::Value = serde_json::from_str(&scene.json).unwrap();
        assert_eq!(s["points"]["n"], MAX_POINTS);
        assert_eq!(s["points"]["total"], 5000);
        assert_eq!(s["gen"]["nf"], 4);
        assert_eq!(s["gen"]["iw"], 2);
        let q = decode_u16(s["gen"]["p"].as_str().unwrap());
        let lo: Vec<f64> = (0..3).map(|k| s["lo"][k].as_f64().unwrap()).collect();
        let ext: Vec<f64> = (0..3).map(|k| s["ext"][k].as_f64().unwrap()).collect();
        for (v, want) in q.chunks(3).zip(tetra().vertices()) {
            for k in 0..3 {
                let x = lo[k] + v[k] as f64 / LEVELS * ext[k];
                assert!((x - want[k] as f64).abs() < 1e-4, "{x} vs {}", want[k]);
            }
        }
        assert_eq!(decode_u16(s["gen"]["f"].as_str().unwrap()), [0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3]);
        assert!(s["r"].as_f64().unwrap() > 0.5);
    }

    #[test]
    fn empty_output_and_no_reference_are_fine() {
        let cloud = PointCloud::new(vec![[0.5, 0.5, 0.5]], None).unwrap();
        let s: serde_json::Value = serde_json::from_str(&scene_json(&cloud, &Mesh::empty(), None)).unwrap();
        assert_eq!(s["gen"]["nf"], 0);
        assert!(s["gt"].is_null());
        assert!(s["points"]["nrm"].is_null());
        assert!(s["r"].as_f64().unwrap() > 0.0, "a single point still gets a frame");
        let none = PointCloud::new(vec![], None).unwrap();
        let s: serde_json::Value = serde_json::from_str(&scene_json(&none, &Mesh::empty(), None)).unwrap();
        assert!(s["points"].is_null());
        assert_eq!(s["ext"][0], 2.0);
    }
}

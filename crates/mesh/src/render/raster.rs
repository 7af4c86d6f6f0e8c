//! The z-buffer rasterizer: one view of an item into an anti-aliased image.
//!
//! A view is drawn in three steps:
//!
//! 1. **Setup**: faces are projected and get a flat colour (lit front side, or the red back tint);
//!    points become screen discs with a colour from their normal or their depth.
//! 2. **Raster** into a supersampled visibility buffer (inverse depth + primitive id per sample), in
//!    parallel over horizontal bands, each band with the primitives binned to it.
//! 3. **Resolve** per output pixel, in parallel over rows: each sample gets the colour of its primitive,
//!    the wireframe where it lies near an edge of its (visible) triangle, the outline where a
//!    background sample lies near the object; the samples are averaged in linear light.
//!
//! Because the wireframe comes from the visibility buffer, only edges of visible faces show, and
//! only where those faces are visible: hidden-line removal needs no depth bias.

use rayon::prelude::*;

use super::camera::Camera;
use super::{Image, Item};
use crate::geom::{self, V3};

/// Linear-light RGB.
type Rgb = [f32; 3];

/// Background (sRGB).
pub(crate) const BACKGROUND: [u8; 3] = [238, 238, 236];
/// Front faces (sRGB): a light, slightly cool grey-blue.
const FRONT: [u8; 3] = [176, 192, 214];
/// Back faces (sRGB): red, so flipped faces and holes show.
const BACK: [u8; 3] = [222, 84, 72];
/// Front faces of [`Item::Marked`]'s flagged faces (sRGB): amber.
const MARKED: [u8; 3] = [236, 178, 64];
/// Wireframe lines and the silhouette outline (sRGB).
const LINE: [u8; 3] = [30, 34, 44];
/// Points without normals, and the front of points with normals (sRGB).
const POINT: [u8; 3] = [40, 138, 180];
/// Far points without normals fade towards this (sRGB).
const POINT_FAR: [u8; 3] = [160, 200, 214];

/// Ambient light, its extra part for faces turned to the sky (camera up), key and fill strengths.
const AMBIENT: f32 = 0.12;
const SKY: f32 = 0.08;
const KEY: f32 = 0.85;
const FILL: f32 = 0.22;

/// Sample id of the background.
const NONE: u32 = u32::MAX;
/// Rows of samples per raster band.
const BAND: usize = 32;

/// How to draw a view.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Style {
    pub wireframe: bool,
}

/// A projected triangle, ready to raster: barycentric and inverse-depth planes in screen space.
#[derive(Clone, Copy, Debug)]
struct Tri {
    /// Screen position the planes are relative to (the first corner).
    ox: f32,
    oy: f32,
    /// Barycentric weight `i` at local (x, y) is `bary[i][0] * x + bary[i][1] * y + bary[i][2]`.
    bary: [[f32; 3]; 3],
    /// Inverse depth at local (x, y), the same way.
    iz: [f32; 3],
    /// Distance from corner `i` to the opposite edge's line (weight 1 ↔ that many samples).
    height: [f32; 3],
    /// Integer sample bounds, clipped to the target.
    x0: u32,
    x1: u32,
    y0: u32,
    y1: u32,
}

/// A projected point: a disc.
#[derive(Clone, Copy, Debug)]
struct Dot {
    x: f32,
    y: f32,
    iz: f32,
    /// Radius in samples.
    r: f32,
}

/// What the setup step produced: primitives, their colours and the supersampled target size.
struct Prims {
    tris: Vec<Tri>,
    dots: Vec<Dot>,
    /// Linear colour of each primitive: tris first, then dots.
    colours: Vec<Rgb>,
    /// Wireframe opacity (lower for dense meshes, so the shading still shows).
    wire_alpha: f32,
}

fn srgb_to_linear(c: [u8; 3]) -> Rgb {
    c.map(|v| {
        let v = v as f32 / 255.0;
        if v <= 0.04045 {
            v / 12.92
        } else {
            ((v + 0.055) / 1.055).powf(2.4)
        }
    })
}

fn linear_to_srgb(v: f32) -> u8 {
    let v = v.clamp(0.0, 1.0);
    let s = if v <= 0.003_130_8 { v * 12.92 } else { 1.055 * v.powf(1.0 / 2.4) - 0.055 };
    (s * 255.0 + 0.5) as u8
}

#[inline]
fn mix(a: Rgb, b: Rgb, t: f32) -> Rgb {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]
}

/// Lambert shading of a surface with unit normal `n` (already turned towards the camera).
fn shade(cam: &Camera, n: V3, base: Rgb) -> Rgb {
    let key = geom::dot(n, cam.key).max(0.0) as f32;
    let fill = geom::dot(n, cam.fill).max(0.0) as f32;
    let sky = 0.5 + 0.5 * geom::dot(n, cam.sky) as f32;
    let i = AMBIENT + SKY * sky + KEY * key + FILL * fill;
    base.map(|c| c * i)
}

/// Supersampling factor for a `width` × `height` image: 3 up to a megapixel, then 2, then 1.
pub(crate) fn supersampling(width: u32, height: u32) -> u32 {
    match width as u64 * height as u64 {
        0..=1_048_576 => 3,
        1_048_577..=4_194_304 => 2,
        _ => 1,
    }
}

/// Width of lines (wireframe, outline) in output pixels.
fn line_width(width: u32, height: u32) -> f32 {
    (width.min(height) as f32 / 512.0).clamp(1.0, 3.0)
}

/// Set up a triangle from its screen corners (x, y, 1/z); `None` if degenerate or off-target.
fn setup_tri(p: [[f64; 3]; 3], w: u32, h: u32) -> Option<Tri> {
    let (ox, oy) = (p[0][0], p[0][1]);
    let l = p.map(|q| [q[0] - ox, q[1] - oy]);
    let area = (l[1][0] - l[0][0]) * (l[2][1] - l[0][1]) - (l[1][1] - l[0][1]) * (l[2][0] - l[0][0]);
    if !area.is_finite() || area.abs() <= 1e-9 {
        return None;
    }
    let xmin = p.iter().map(|q| q[0]).fold(f64::INFINITY, f64::min);
    let xmax = p.iter().map(|q| q[0]).fold(f64::NEG_INFINITY, f64::max);
    let ymin = p.iter().map(|q| q[1]).fold(f64::INFINITY, f64::min);
    let ymax = p.iter().map(|q| q[1]).fold(f64::NEG_INFINITY, f64::max);
    // Samples sit at pixel centres: sample x covers [x, x + 1) with its centre at x + 0.5.
    let x0 = (xmin - 0.5).ceil().max(0.0);
    let x1 = (xmax - 0.5).floor().min(w as f64 - 1.0);
    let y0 = (ymin - 0.5).ceil().max(0.0);
    let y1 = (ymax - 0.5).floor().min(h as f64 - 1.0);
    if x0 > x1 || y0 > y1 {
        return None;
    }
    // Weight of corner i: the signed area of (p, j, k) over the total, for the edge j→k opposite i.
    let mut bary = [[0.0f32; 3]; 3];
    let mut height = [0.0f32; 3];
    for i in 0..3 {
        let (j, k) = ((i + 1) % 3, (i + 2) % 3);
        let (ex, ey) = (l[k][0] - l[j][0], l[k][1] - l[j][1]);
        // cross(e, q - l[j]) = ex * (y - jy) - ey * (x - jx)
        let a = -ey / area;
        let b = ex / area;
        let c = (ey * l[j][0] - ex * l[j][1]) / area;
        bary[i] = [a as f32, b as f32, c as f32];
        height[i] = (area.abs() / (ex * ex + ey * ey).sqrt()) as f32;
    }
    let mut iz = [0.0f32; 3];
    for (i, b) in bary.iter().enumerate() {
        for k in 0..3 {
            iz[k] += b[k] * p[i][2] as f32;
        }
    }
    Some(Tri {
        ox: ox as f32,
        oy: oy as f32,
        bary,
        iz,
        height,
        x0: x0 as u32,
        x1: x1 as u32,
        y0: y0 as u32,
        y1: y1 as u32,
    })
}

/// Project and colour everything in `item`, for a target of `w` × `h` samples, `ss` samples a pixel.
fn setup(item: &Item<'_>, cam: &Camera, w: u32, h: u32, ss: u32) -> Prims {
    let mut prims = Prims { tris: Vec::new(), dots: Vec::new(), colours: Vec::new(), wire_alpha: 1.0 };
    match item {
        Item::Mesh(mesh) | Item::Marked(mesh, _) => {
            let (front, back, marked) = (srgb_to_linear(FRONT), srgb_to_linear(BACK), srgb_to_linear(MARKED));
            let is_marked = |f: usize| matches!(item, Item::Marked(_, m) if m.get(f) == Some(&true));
            let projected: Vec<Option<(Tri, Rgb)>> = (0..mesh.num_faces())
                .into_par_iter()
                .map(|f| {
                    let corners = mesh.triangle(f);
                    let n = mesh.face_normal(f);
                    if n == [0.0; 3] {
                        return None;
                    }
                    let p = [cam.project(corners[0])?, cam.project(corners[1])?, cam.project(corners[2])?];
                    let tri = setup_tri(p, w, h)?;
                    let colour = if cam.faces(corners[0], n) {
                        shade(cam, n, if is_marked(f) { marked } else { front })
                    } else {
                        shade(cam, geom::scale(n, -1.0), back)
                    };
                    Some((tri, colour))
                })
                .collect();
            for (tri, colour) in projected.into_iter().flatten() {
                prims.tris.push(tri);
                prims.colours.push(colour);
            }
            // Fade the wireframe when triangles get small on screen (median size in output pixels).
            let mut sizes: Vec<f32> =
                prims.tris.iter().map(|t| t.height.iter().fold(0.0f32, |a, &b| a.max(b))).collect();
            if !sizes.is_empty() {
                let mid = sizes.len() / 2;
                let median = *sizes.select_nth_unstable_by(mid, f32::total_cmp).1 / ss as f32;
                prims.wire_alpha = ((median - 1.0) / 10.0).clamp(0.3, 0.85);
            }
        }
        Item::Points(cloud) => {
            let has_normals = cloud.has_normals();
            let (base, far, background) =
                (srgb_to_linear(POINT), srgb_to_linear(POINT_FAR), srgb_to_linear(BACKGROUND));
            let near = (cam.distance - cam.radius).max(0.0);
            let span = (2.0 * cam.radius).max(1e-12);
            for (p, n) in cloud.points().iter().zip(cloud.normals()) {
                let p = geom::to64(*p);
                let Some([x, y, iz]) = cam.project(p) else { continue };
                let n = geom::normalize(geom::to64(*n));
                let (colour, r) = if has_normals && n != [0.0; 3] {
                    if cam.faces(p, n) {
                        (shade(cam, n, base), 1.0)
                    } else {
                        // Points seen from behind (the far side, through gaps): smaller and faded.
                        (mix(shade(cam, geom::scale(n, -1.0), base), background, 0.7), 0.7)
                    }
                } else {
                    // Depth cue: near points full colour, far ones lighter.
                    let t = ((cam.distance / iz - near) / span).clamp(0.0, 1.0) as f32;
                    (mix(base, far, t), 1.0)
                };
                prims.dots.push(Dot { x: x as f32, y: y as f32, iz: iz as f32, r });
                prims.colours.push(colour);
            }
            let side = (w.min(h) / ss) as f32;
            let r_px = (0.3 * side / (prims.dots.len().max(1) as f32).sqrt()).clamp(0.9, 4.0) * (side / 512.0).max(1.0);
            for d in &mut prims.dots {
                d.r *= r_px * ss as f32;
            }
        }
    }
    prims
}

/// Raster one triangle into a band (rows `row0..row0 + rows` of a target `w` samples wide).
#[inline]
fn raster_tri(t: &Tri, id: u32, w: usize, row0: usize, depth: &mut [f32], ids: &mut [u32]) {
    let rows = depth.len() / w;
    let y0 = (t.y0 as usize).max(row0);
    let y1 = (t.y1 as usize).min(row0 + rows - 1);
    const EPS: f32 = -1e-5;
    for y in y0..=y1 {
        let ly = y as f32 + 0.5 - t.oy;
        let base = (y - row0) * w;
        let row = [
            t.bary[0][1] * ly + t.bary[0][2],
            t.bary[1][1] * ly + t.bary[1][2],
            t.bary[2][1] * ly + t.bary[2][2],
            t.iz[1] * ly + t.iz[2],
        ];
        for x in t.x0 as usize..=t.x1 as usize {
            let lx = x as f32 + 0.5 - t.ox;
            let b0 = t.bary[0][0] * lx + row[0];
            let b1 = t.bary[1][0] * lx + row[1];
            let b2 = t.bary[2][0] * lx + row[2];
            if b0 >= EPS && b1 >= EPS && b2 >= EPS {
                let z = t.iz[0] * lx + row[3];
                let i = base + x;
                if z > depth[i] {
                    depth[i] = z;
                    ids[i] = id;
                }
            }
        }
    }
}

/// Raster one disc into a band.
#[inline]
fn raster_dot(d: &Dot, id: u32, w: usize, row0: usize, depth: &mut [f32], ids: &mut [u32]) {
    let (rows, r) = (depth.len() / w, d.r);
    let y0 = ((d.y - r - 0.5).ceil().max(row0 as f32)) as usize;
    let y1 = ((d.y + r - 0.5).floor().min((row0 + rows - 1) as f32)).max(-1.0);
    let x0 = (d.x - r - 0.5).ceil().max(0.0) as usize;
    let x1 = (d.x + r - 0.5).floor().min(w as f32 - 1.0);
    if y1 < 0.0 || x1 < 0.0 {
        return;
    }
    let r2 = d.r * d.r;
    for y in y0..=y1 as usize {
        let dy = y as f32 + 0.5 - d.y;
        for x in x0..=x1 as usize {
            let dx = x as f32 + 0.5 - d.x;
            if dx * dx + dy * dy <= r2 {
                let i = (y - row0) * w + x;
                if d.iz > depth[i] {
                    depth[i] = d.iz;
                    ids[i] = id;
                }
            }
        }
    }
}

/// Render one view of `item`, framing `frame` from the given angles, into a `width` × `height` image.
/// `None` when nothing can be drawn (every face has zero area).
pub(crate) fn render_view(
    item: &Item<'_>,
    frame: &super::camera::Frame,
    azimuth_deg: f32,
    elevation_deg: f32,
    width: u32,
    height: u32,
    style: Style,
) -> Option<Image> {
    let ss = supersampling(width, height);
    let (w, h) = (width * ss, height * ss);
    let cam = Camera::fit(frame, azimuth_deg, elevation_deg, w, h);
    let prims = setup(item, &cam, w, h, ss);
    if prims.tris.is_empty() && prims.dots.is_empty() {
        return None;
    }
    let (wu, hu) = (w as usize, h as usize);

    // Bin primitives to bands by their row range.
    let bands = hu.div_ceil(BAND);
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); bands];
    for (i, t) in prims.tris.iter().enumerate() {
        for bin in &mut bins[t.y0 as usize / BAND..=t.y1 as usize / BAND] {
            bin.push(i as u32);
        }
    }
    for (i, d) in prims.dots.iter().enumerate() {
        let r = d.r;
        let (lo, hi) = (d.y - r - 0.5, d.y + r - 0.5);
        if hi < 0.0 || lo > (hu - 1) as f32 || d.x + r < 0.0 || d.x - r > w as f32 {
            continue;
        }
        let lo = (lo.max(0.0) as usize / BAND).min(bands - 1);
        let hi = (hi.max(0.0) as usize / BAND).min(bands - 1);
        for bin in &mut bins[lo..=hi] {
            bin.push((prims.tris.len() + i) as u32);
        }
    }

    let mut depth = vec![0.0f32; wu * hu];
    let mut ids = vec![NONE; wu * hu];
    let ntris = prims.tris.len();
    depth.par_chunks_mut(BAND * wu).zip(ids.par_chunks_mut(BAND * wu)).zip(bins.par_iter()).enumerate().for_each(
        |(b, ((depth, ids), bin))| {
            for &id in bin {
                let k = id as usize;
                if k < ntris {
                    raster_tri(&prims.tris[k], id, wu, b * BAND, depth, ids);
                } else {
                    raster_dot(&prims.dots[k - ntris], id, wu, b * BAND, depth, ids);
                }
            }
        },
    );
    drop(depth);

    Some(resolve(&prims, &ids, width, height, ss, style))
}

/// Average the samples of every output pixel into an sRGB image.
fn resolve(prims: &Prims, ids: &[u32], width: u32, height: u32, ss: u32, style: Style) -> Image {
    let (w, h) = ((width * ss) as usize, (height * ss) as usize);
    let ss = ss as usize;
    let ntris = prims.tris.len();
    let background = srgb_to_linear(BACKGROUND);
    let line = srgb_to_linear(LINE);
    let half_line = 0.5 * line_width(width, height) * ss as f32;
    // Outline: a background sample within `reach` samples of a triangle sample.
    let reach = half_line.round().max(1.0) as isize;
    let diag = ((reach as f32) * std::f32::consts::FRAC_1_SQRT_2).round().max(1.0) as isize;
    let offsets =
        [(reach, 0), (-reach, 0), (0, reach), (0, -reach), (diag, diag), (diag, -diag), (-diag, diag), (-diag, -diag)];
    let is_tri = |x: isize, y: isize| {
        x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h && (ids[y as usize * w + x as usize] as usize) < ntris
    };
    let outline_alpha = if style.wireframe { 1.0 } else { 0.75 };
    let norm = 1.0 / (ss * ss) as f32;

    let mut rgb = vec![0u8; width as usize * height as usize * 3];
    rgb.par_chunks_mut(width as usize * 3).enumerate().for_each(|(oy, out)| {
        for ox in 0..width as usize {
            let mut acc = [0.0f32; 3];
            for sy in oy * ss..(oy + 1) * ss {
                for sx in ox * ss..(ox + 1) * ss {
                    let id = ids[sy * w + sx];
                    let c = if id == NONE {
                        let (x, y) = (sx as isize, sy as isize);
                        if offsets.iter().any(|&(dx, dy)| is_tri(x + dx, y + dy)) {
                            mix(background, line, outline_alpha)
                        } else {
                            background
                        }
                    } else if (id as usize) < ntris {
                        let colour = prims.colours[id as usize];
                        if style.wireframe {
                            let t = &prims.tris[id as usize];
                            let (lx, ly) = (sx as f32 + 0.5 - t.ox, sy as f32 + 0.5 - t.oy);
                            let d = (0..3)
                                .map(|i| (t.bary[i][0] * lx + t.bary[i][1] * ly + t.bary[i][2]) * t.height[i])
                                .fold(f32::INFINITY, f32::min);
                            if d < half_line {
                                mix(colour, line, prims.wire_alpha)
                            } else {
                                colour
                            }
                        } else {
                            colour
                        }
                    } else {
                        prims.colours[id as usize]
                    };
                    acc = [acc[0] + c[0], acc[1] + c[1], acc[2] + c[2]];
                }
            }
            out[ox * 3..ox * 3 + 3].copy_from_slice(&acc.map(|v| linear_to_srgb(v * norm)));
        }
    });
    Image::from_rgb(width, height, rgb).expect("resolve fills width * height pixels")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_roundtrip() {
        for v in [0u8, 1, 10, 100, 128, 200, 255] {
            assert_eq!(linear_to_srgb(srgb_to_linear([v; 3])[0]), v);
        }
    }

    #[test]
    fn triangle_setup_planes() {
        // A right triangle in a 10 × 10 target, corners at inverse depths 1, 2, 3.
        let t = setup_tri([[1.0, 1.0, 1.0], [9.0, 1.0, 2.0], [1.0, 9.0, 3.0]], 10, 10).unwrap();
        let at = |x: f32, y: f32, k: usize| t.bary[k][0] * (x - t.ox) + t.bary[k][1] * (y - t.oy) + t.bary[k][2];
        assert!((at(1.0, 1.0, 0) - 1.0).abs() < 1e-6);
        assert!((at(9.0, 1.0, 1) - 1.0).abs() < 1e-6);
        assert!((at(1.0, 9.0, 2) - 1.0).abs() < 1e-6);
        assert!((t.height[1] - 8.0).abs() < 1e-5 && (t.height[2] - 8.0).abs() < 1e-5);
        let iz = t.iz[0] * 4.0 + t.iz[1] * 0.0 + t.iz[2]; // at (5, 1)
        assert!((iz - 1.5).abs() < 1e-5);
        assert_eq!((t.x0, t.x1, t.y0, t.y1), (1, 8, 1, 8));
        // Degenerate and off-target triangles are dropped.
        assert!(setup_tri([[0.0, 0.0, 1.0], [1.0, 1.0, 1.0], [2.0, 2.0, 1.0]], 10, 10).is_none());
        assert!(setup_tri([[20.0, 20.0, 1.0], [30.0, 20.0, 1.0], [20.0, 30.0, 1.0]], 10, 10).is_none());
    }

    #[test]
    fn both_windings_raster_the_same_samples() {
        let p = [[0.5, 0.5, 1.0], [7.5, 1.5, 1.0], [2.5, 6.5, 1.0]];
        let q = [p[0], p[2], p[1]];
        let count = |p: [[f64; 3]; 3]| {
            let t = setup_tri(p, 8, 8).unwrap();
            let (mut d, mut ids) = (vec![0.0; 64], vec![NONE; 64]);
            raster_tri(&t, 0, 8, 0, &mut d, &mut ids);
            ids
        };
        let a = count(p);
        assert_eq!(a, count(q));
        assert!(a.iter().filter(|&&i| i == 0).count() > 10);
    }
}

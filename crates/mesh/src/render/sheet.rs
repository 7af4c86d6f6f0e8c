//! Composition: multi-view grids and captioned panels side by side with a shared framing.

use rayon::prelude::*;

use super::camera::Frame;
use super::font::{draw_text, draw_text_centered, text_height};
use super::raster::{render_view, Style, BACKGROUND};
use super::{Image, Item, Panel, RenderOptions};
use crate::{Mesh, PointCloud};

/// Caption strip background, caption text, view labels and the "empty" note (sRGB).
const STRIP: [u8; 3] = [255, 255, 255];
const CAPTION: [u8; 3] = [40, 42, 48];
const LABEL: [u8; 3] = [130, 132, 138];
const NOTE: [u8; 3] = [150, 150, 150];
/// Lines between panels and cells (sRGB).
const SEPARATOR: [u8; 3] = [205, 205, 203];

/// Font scale for text in a view of this size: 1 up to 383 px, 2 at 384–639 px, and so on (at most 4).
fn text_scale(width: u32, height: u32) -> u32 {
    ((width.min(height) + 128) / 256).clamp(1, 4)
}

/// Height of the caption strip above panels.
fn caption_height(scale: u32) -> u32 {
    text_height(scale) + 8 * scale
}

/// Columns and rows of a grid of `k` views: one row up to 3, then two rows.
fn grid(k: usize) -> (usize, usize) {
    let rows = if k <= 3 { 1 } else { 2 };
    (k.div_ceil(rows), rows)
}

/// A blank cell with a note in the middle.
fn blank(opts: &RenderOptions, note: &str) -> Image {
    let mut img = Image::new(opts.width, opts.height, BACKGROUND);
    let s = text_scale(opts.width, opts.height);
    let y = (opts.height as i64 - text_height(s) as i64) / 2;
    draw_text_centered(&mut img, 0, opts.width, y, s, NOTE, note);
    img
}

/// One view of an item (or a blank cell reading "empty", or "no visible faces" for a mesh whose
/// faces all have zero area).
fn cell(item: &Item<'_>, frame: &Frame, azimuth_deg: f32, opts: &RenderOptions) -> Image {
    if item.is_empty() {
        return blank(opts, "empty");
    }
    let style = Style { wireframe: opts.wireframe };
    render_view(item, frame, azimuth_deg, opts.elevation_deg, opts.width, opts.height, style)
        .unwrap_or_else(|| blank(opts, "no visible faces"))
}

/// Label a view with its angles in its top-left corner.
fn label_view(img: &mut Image, x: u32, y: u32, azimuth_deg: f32, opts: &RenderOptions) {
    let s = text_scale(opts.width, opts.height).saturating_sub(1).max(1);
    let az = (azimuth_deg + 180.0).rem_euclid(360.0) - 180.0;
    let text = format!("az {az:.0} el {:.0}", opts.elevation_deg);
    draw_text(img, x as i64 + 4 * s as i64, y as i64 + 4 * s as i64, s, LABEL, &text);
}

/// Draw separator lines: vertical at the given x, horizontal at the given y (1 px, clipped).
fn separators(img: &mut Image, xs: impl IntoIterator<Item = u32>, ys: impl IntoIterator<Item = u32>) {
    let (w, h) = (img.width(), img.height());
    for x in xs {
        img.fill_rect(x as i64, 0, 1, h, SEPARATOR);
    }
    for y in ys {
        img.fill_rect(0, y as i64, w, 1, SEPARATOR);
    }
}

/// Render one item: a single `width` × `height` view, or with `views > 1` a grid of views at evenly
/// spaced azimuths (one row up to 3 views, else two), each cell `width` × `height` and labelled with
/// its angles. An empty item gives blank cells reading "empty".
pub fn render_item(item: Item<'_>, opts: &RenderOptions) -> Image {
    let opts = opts.sanitized();
    let frame = Frame::of_items(&[item]);
    let azimuths = opts.azimuths();
    let mut cells: Vec<Image> = azimuths.par_iter().map(|&az| cell(&item, &frame, az, &opts)).collect();
    if cells.len() == 1 {
        return cells.pop().expect("one cell");
    }
    let (cols, rows) = grid(cells.len());
    let (w, h) = (opts.width, opts.height);
    let mut sheet = Image::new(cols as u32 * w, rows as u32 * h, BACKGROUND);
    for (i, (img, &az)) in cells.iter().zip(&azimuths).enumerate() {
        let (x, y) = ((i % cols) as u32 * w, (i / cols) as u32 * h);
        sheet.blit(img, x, y);
        label_view(&mut sheet, x, y, az, &opts);
    }
    separators(&mut sheet, (1..cols as u32).map(|c| c * w), (1..rows as u32).map(|r| r * h));
    sheet
}

/// Render a mesh; see [`render_item`].
pub fn render_mesh(mesh: &Mesh, opts: &RenderOptions) -> Image {
    render_item(Item::Mesh(mesh), opts)
}

/// Render a point cloud; see [`render_item`].
pub fn render_points(points: &PointCloud, opts: &RenderOptions) -> Image {
    render_item(Item::Points(points), opts)
}

/// Render panels side by side, every one framed by the *same* camera (fitted to the union of their
/// bounds) so that sizes compare, each under its caption.
///
/// The image is `panels.len() * width` wide and `caption strip + views * height` tall: one column per
/// panel, one row per view (views labelled with their angles in the first column). No panels give a
/// single blank cell reading "empty".
pub fn render_panels(panels: &[Panel<'_>], opts: &RenderOptions) -> Image {
    let opts = opts.sanitized();
    if panels.is_empty() {
        return cell(&Item::Mesh(&Mesh::empty()), &Frame::of_items(&[]), 0.0, &opts);
    }
    let items: Vec<Item<'_>> = panels.iter().map(|p| p.item).collect();
    let frame = Frame::of_items(&items);
    let azimuths = opts.azimuths();
    let n = panels.len();
    let cells: Vec<Image> =
        (0..azimuths.len() * n).into_par_iter().map(|i| cell(&items[i % n], &frame, azimuths[i / n], &opts)).collect();

    let (w, h) = (opts.width, opts.height);
    let s = text_scale(w, h);
    let top = caption_height(s);
    let mut sheet = Image::new(n as u32 * w, top + azimuths.len() as u32 * h, BACKGROUND);
    sheet.fill_rect(0, 0, sheet.width(), top, STRIP);
    for (p, panel) in panels.iter().enumerate() {
        let y = (top as i64 - text_height(s) as i64) / 2;
        draw_text_centered(&mut sheet, (p as u32 * w) as i64, w, y, s, CAPTION, &panel.caption);
    }
    for (i, img) in cells.iter().enumerate() {
        let (x, y) = ((i % n) as u32 * w, top + (i / n) as u32 * h);
        sheet.blit(img, x, y);
        if azimuths.len() > 1 && i % n == 0 {
            label_view(&mut sheet, x, y, azimuths[i / n], &opts);
        }
    }
    separators(&mut sheet, (1..n as u32).map(|c| c * w), (0..azimuths.len() as u32).map(|r| top + r * h));
    sheet
}

/// Lay images out in a grid of `cols` columns, row by row, each in a cell the size of the largest
/// (top-left aligned), with separator lines between cells: e.g. a contact sheet of many
/// [`render_panels`] images. No images give a single blank cell reading "empty"; `cols` is at
/// least 1.
pub fn tile(images: &[Image], cols: usize) -> Image {
    if images.is_empty() {
        return blank(&RenderOptions::default().sanitized(), "empty");
    }
    let cols = cols.clamp(1, images.len());
    let rows = images.len().div_ceil(cols);
    let w = images.iter().map(Image::width).max().expect("not empty");
    let h = images.iter().map(Image::height).max().expect("not empty");
    let mut sheet = Image::new(cols as u32 * w, rows as u32 * h, BACKGROUND);
    for (i, img) in images.iter().enumerate() {
        sheet.blit(img, (i % cols) as u32 * w, (i / cols) as u32 * h);
    }
    separators(&mut sheet, (1..cols as u32).map(|c| c * w), (1..rows as u32).map(|r| r * h));
    sheet
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::camera::Camera;
    use crate::render::tests::cube;

    fn opts(w: u32, h: u32) -> RenderOptions {
        RenderOptions { width: w, height: h, ..Default::default() }
    }

    fn is_bg(p: [u8; 3]) -> bool {
        p == BACKGROUND
    }

    /// Pixels that differ clearly from the background.
    fn object_pixels(img: &Image) -> Vec<(u32, u32)> {
        let mut out = Vec::new();
        for y in 0..img.height() {
            for x in 0..img.width() {
                let p = img.pixel(x, y);
                if p.iter().zip(BACKGROUND).any(|(&a, b)| a.abs_diff(b) > 24) {
                    out.push((x, y));
                }
            }
        }
        out
    }

    fn dark_pixels(img: &Image) -> usize {
        img.rgb().chunks(3).filter(|p| p.iter().all(|&c| c < 110)).count()
    }

    fn reddish_pixels(img: &Image) -> usize {
        img.rgb().chunks(3).filter(|p| p[0] as i32 > p[1] as i32 + 50 && p[0] as i32 > p[2] as i32 + 50).count()
    }

    #[test]
    fn cube_has_object_in_the_middle_and_background_in_the_corners() {
        let img = render_mesh(&cube(1.0, [0.0; 3]), &opts(128, 96));
        assert_eq!((img.width(), img.height()), (128, 96));
        for (x, y) in [(0, 0), (127, 0), (0, 95), (127, 95)] {
            assert!(is_bg(img.pixel(x, y)), "corner ({x}, {y}) is {:?}", img.pixel(x, y));
        }
        assert!(!is_bg(img.pixel(64, 48)));
        assert_eq!(reddish_pixels(&img), 0, "an outward cube shows no back faces");
        // The three visible sides (top, -Y, +X) get three clearly different shades.
        let m = cube(1.0, [0.0; 3]);
        let cam = Camera::fit(&Frame::of_items(&[Item::Mesh(&m)]), -45.0, 25.0, 128, 96);
        let shade = |p: [f64; 3]| {
            let [x, y, _] = cam.project(p).unwrap();
            img.pixel(x as u32, y as u32)
        };
        let sides = [shade([0.5, 0.5, 1.0]), shade([0.5, 0.0, 0.5]), shade([1.0, 0.5, 0.5])];
        for i in 0..3 {
            let j = (i + 1) % 3;
            let diff: u32 = sides[i].iter().zip(sides[j]).map(|(&a, b)| a.abs_diff(b) as u32).sum();
            assert!(diff > 20, "sides {i} and {j} look alike: {sides:?}");
        }
    }

    #[test]
    fn wireframe_adds_dark_pixels() {
        let m = cube(1.0, [0.0; 3]);
        let plain = render_mesh(&m, &opts(128, 128));
        let wire = render_mesh(&m, &RenderOptions { wireframe: true, ..opts(128, 128) });
        assert!(dark_pixels(&wire) > dark_pixels(&plain) + 50, "{} vs {}", dark_pixels(&wire), dark_pixels(&plain));
    }

    #[test]
    fn hidden_edges_do_not_show() {
        // A big quad facing the camera (at -Y) hides a small triangle behind it: with the wireframe
        // on, the hidden triangle's edges must not change a single pixel.
        let quad = Mesh::new(
            vec![[-1.0, 0.0, -1.0], [1.0, 0.0, -1.0], [1.0, 0.0, 1.0], [-1.0, 0.0, 1.0]],
            vec![[0, 1, 2], [0, 2, 3]],
        )
        .unwrap();
        let mut both = quad.clone();
        let hidden = Mesh::new(vec![[-0.6, 0.5, -0.3], [0.6, 0.5, -0.3], [0.0, 0.5, 0.6]], vec![[0, 1, 2]]).unwrap();
        both.append(&hidden);
        let frame = Frame::of_items(&[Item::Mesh(&both)]);
        let style = Style { wireframe: true };
        let view = |m: &Mesh| render_view(&Item::Mesh(m), &frame, -90.0, 10.0, 96, 96, style).unwrap();
        assert!(view(&quad) == view(&both), "hidden edges changed the image");
        // Not vacuous: on its own, the triangle is in view with its edges drawn.
        let alone = view(&hidden);
        assert!(dark_pixels(&alone) > 20, "{}", dark_pixels(&alone));
    }

    #[test]
    fn marked_faces_show_the_highlight_colour() {
        let m = cube(1.0, [0.0; 3]);
        let amber = |img: &Image| {
            (0..img.height())
                .flat_map(|y| (0..img.width()).map(move |x| (x, y)))
                .filter(|&(x, y)| {
                    let [r, g, b] = img.pixel(x, y);
                    r > g && g as i32 > b as i32 + 40
                })
                .count()
        };
        let none = vec![false; m.num_faces()];
        let all = vec![true; m.num_faces()];
        let plain = render_item(Item::Marked(&m, &none), &opts(96, 96));
        assert_eq!(plain, render_mesh(&m, &opts(96, 96)), "nothing marked: the plain mesh");
        assert_eq!(amber(&plain), 0);
        let marked = render_item(Item::Marked(&m, &all), &opts(96, 96));
        assert!(amber(&marked) > 1000, "{}", amber(&marked));
    }

    #[test]
    fn flipped_mesh_shows_the_back_tint() {
        let m = cube(1.0, [0.0; 3]);
        let img = render_mesh(&m.flipped(), &opts(96, 96));
        assert!(reddish_pixels(&img) > 500, "{}", reddish_pixels(&img));
        // A cube with one face missing shows the red inside through the hole.
        let (v, mut f) = m.clone().into_parts();
        f.retain(|t| !(t.iter().all(|&i| (i >> 1) & 1 == 0))); // drop the y = 0 side, facing the camera
        let open = Mesh::new(v, f).unwrap();
        assert!(reddish_pixels(&render_mesh(&open, &opts(96, 96))) > 200);
    }

    #[test]
    fn framing_keeps_far_and_huge_or_tiny_meshes_inside() {
        for (s, off) in [
            (1.0, [0.0; 3]),
            (1e-3, [3.0, -2.0, 1.0]),
            (1e-9, [0.0; 3]),
            (0.5, [5e4, -2e4, 3e3]),
            (1e4, [1e6, 1e6, -1e6]),
            (7.0, [-300.0, 0.0, 40.0]),
        ] {
            for o in [opts(100, 80), RenderOptions { elevation_deg: 80.0, azimuth_deg: 30.0, ..opts(80, 100) }] {
                let img = render_mesh(&cube(s, off), &o);
                let obj = object_pixels(&img);
                let (w, h) = (img.width(), img.height());
                assert!(
                    obj.iter().all(|&(x, y)| x > 0 && y > 0 && x + 1 < w && y + 1 < h),
                    "touches border: {s} {off:?}"
                );
                let share = obj.len() as f64 / (w * h) as f64;
                assert!(share > 0.15 && share < 0.8, "share {share} for scale {s} at {off:?}");
            }
        }
    }

    #[test]
    fn points_render_with_and_without_normals() {
        let pts: Vec<[f32; 3]> = (0..400).map(|i| [(i % 20) as f32, (i / 20) as f32, ((i * 7) % 5) as f32]).collect();
        let plain = PointCloud::new(pts.clone(), None).unwrap();
        let img = render_points(&plain, &opts(128, 128));
        let n = object_pixels(&img).len();
        assert!(n > 300, "{n} point pixels");
        assert!(is_bg(img.pixel(0, 0)));
        let normals = PointCloud::new(pts, Some(vec![[0.0, 0.0, 1.0]; 400])).unwrap();
        let img = render_points(&normals, &opts(128, 128));
        assert!(object_pixels(&img).len() > 300);
    }

    fn line_mesh() -> Mesh {
        Mesh::new(vec![[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]], vec![[0, 1, 2]]).unwrap()
    }

    #[test]
    fn empty_and_degenerate_inputs_do_not_panic() {
        let o = RenderOptions { views: 3, wireframe: true, ..opts(64, 48) };
        let img = render_mesh(&Mesh::empty(), &o);
        assert_eq!((img.width(), img.height()), (192, 48));
        assert!(dark_pixels(&img) == 0 && object_pixels(&img).len() > 10, "the 'empty' note is drawn");
        render_points(&PointCloud::default(), &o);
        let one = PointCloud::new(vec![[3.0, 3.0, 3.0]; 5], None).unwrap();
        assert!(!object_pixels(&render_points(&one, &opts(64, 64))).is_empty());
        let flat = Mesh::new(vec![[1.0; 3]; 3], vec![[0, 1, 2]]).unwrap();
        assert_eq!(render_mesh(&flat, &o), render_mesh(&line_mesh(), &o), "both say 'no visible faces'");
        let planar = Mesh::new(vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], vec![[0, 1, 2]]).unwrap();
        render_mesh(&planar, &RenderOptions { elevation_deg: 0.0, azimuth_deg: -90.0, ..o.clone() });
        let nothing = render_panels(&[], &o);
        assert_eq!((nothing.width(), nothing.height()), (64, 48));
        let weird = RenderOptions { width: 0, height: 0, views: 100, azimuth_deg: f32::INFINITY, ..o };
        let img = render_mesh(&cube(1.0, [0.0; 3]), &weird);
        assert_eq!((img.width(), img.height()), (16 * 4, 16 * 2));
    }

    #[test]
    fn many_faces_render() {
        // A 120 × 120 grid of quads (28,800 faces) bent into a wave, with the wireframe.
        let n = 120u32;
        let v = (0..=n)
            .flat_map(|i| {
                (0..=n).map(move |j| [i as f32, j as f32, 4.0 * (i as f32 * 0.1).sin() * (j as f32 * 0.07).cos()])
            })
            .collect();
        let at = |i: u32, j: u32| i * (n + 1) + j;
        let f = (0..n)
            .flat_map(|i| {
                (0..n).flat_map(move |j| {
                    [[at(i, j), at(i + 1, j), at(i + 1, j + 1)], [at(i, j), at(i + 1, j + 1), at(i, j + 1)]]
                })
            })
            .collect();
        let m = Mesh::new(v, f).unwrap();
        let img = render_mesh(&m, &RenderOptions { wireframe: true, ..opts(200, 200) });
        let share = object_pixels(&img).len() as f64 / 40_000.0;
        assert!(share > 0.1, "{share}");
    }

    #[test]
    fn views_make_a_grid() {
        let m = cube(1.0, [0.0; 3]);
        for (k, (cols, rows)) in [(1, (1, 1)), (2, (2, 1)), (3, (3, 1)), (4, (2, 2)), (5, (3, 2)), (8, (4, 2))] {
            let img = render_mesh(&m, &RenderOptions { views: k, ..opts(40, 30) });
            assert_eq!((img.width(), img.height()), (cols * 40, rows * 30), "{k} views");
        }
    }

    #[test]
    fn panels_compose_side_by_side_with_shared_framing() {
        let small = cube(1.0, [0.0; 3]);
        let big = cube(2.0, [0.0; 3]);
        let pts = PointCloud::new(small.vertices().to_vec(), None).unwrap();
        let empty = Mesh::empty();
        let panels = [
            Panel::new(Item::Points(&pts), "input points"),
            Panel::new(Item::Mesh(&small), format!("generated {} faces", small.num_faces())),
            Panel::new(Item::Mesh(&big), "ground truth"),
            Panel::new(Item::Mesh(&empty), "nothing"),
        ];
        let o = opts(96, 80);
        let img = render_panels(&panels, &o);
        let top = caption_height(text_scale(96, 80));
        assert_eq!((img.width(), img.height()), (4 * 96, top + 80));
        // Captions are drawn in the strip.
        let caption_ink = (0..img.width()).flat_map(|x| (0..top).map(move |y| (x, y)));
        assert!(caption_ink.filter(|&(x, y)| img.pixel(x, y) == CAPTION).count() > 50);
        // Shared framing: the small cube covers about a quarter of the big one's pixels.
        let count = |p: u32| {
            let mut n = 0;
            for y in top..img.height() {
                for x in p * 96 + 1..(p + 1) * 96 {
                    if img.pixel(x, y).iter().zip(BACKGROUND).any(|(&a, b)| a.abs_diff(b) > 24) {
                        n += 1;
                    }
                }
            }
            n
        };
        let (small_px, big_px) = (count(1), count(2));
        let ratio = small_px as f64 / big_px as f64;
        assert!(ratio > 0.15 && ratio < 0.4, "{small_px} vs {big_px}");
        assert!(count(0) > 0);
        // Several views: one row per view under the caption strip.
        let img = render_panels(&panels[..2], &RenderOptions { views: 3, ..o });
        assert_eq!((img.width(), img.height()), (2 * 96, top + 3 * 80));
    }

    #[test]
    fn tile_places_each_image_in_its_cell() {
        let colour = |i: u8| [10 * i, 200 - 10 * i, 7];
        // Five images, one smaller than the rest: cells are the largest's size.
        let images: Vec<Image> = (0..5u8).map(|i| Image::new(if i == 3 { 20 } else { 30 }, 40, colour(i))).collect();
        let img = tile(&images, 2);
        assert_eq!((img.width(), img.height()), (60, 120));
        for i in 0..5u32 {
            let (x, y) = ((i % 2) * 30, (i / 2) * 40);
            assert_eq!(img.pixel(x + 5, y + 5), colour(i as u8), "image {i}");
        }
        // The smaller image leaves background; the missing sixth cell is background.
        assert_eq!(img.pixel(30 + 25, 40 + 5), BACKGROUND);
        assert_eq!(img.pixel(30 + 5, 80 + 5), BACKGROUND);
        // Separators between columns and rows.
        assert_eq!(img.pixel(30, 10), SEPARATOR);
        assert_eq!(img.pixel(10, 40), SEPARATOR);
        // More columns than images: one row; no images: one blank cell.
        assert_eq!(tile(&images[..2], 9).width(), 60);
        assert_eq!(tile(&images[..2], 0).width(), 30);
        assert!(tile(&[], 4).width() > 0);
    }
}

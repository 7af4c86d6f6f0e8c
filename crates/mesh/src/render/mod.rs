//! Flat-shaded PNG renders of meshes and point clouds: single views, multi-view sheets and captioned
//! panels side by side, so that a person can judge a low-poly mesh from a picture.
//!
//! What a render shows:
//!
//! - every face flat-shaded with a key light (upper front-left), a fill light and ambient, on a light
//!   neutral background, with a thin dark silhouette outline;
//! - faces seen from their back side (flipped faces, or the inside of the surface seen through a hole)
//!   in a distinct **red** tint, so inconsistent orientation and holes stand out;
//! - with [`RenderOptions::wireframe`], the edges of the *visible* faces as thin dark lines (hidden
//!   edges never show);
//! - point clouds as small depth-tested discs, shaded by their normals when they have some, otherwise
//!   one colour darkening with depth.
//!
//! Frame: meshes are Z-up. The camera looks at the centre of the object's bounds from
//! [`RenderOptions::azimuth_deg`] (measured from +X towards +Y, around +Z) and
//! [`RenderOptions::elevation_deg`] (above the XY plane), with a 40° perspective; it is placed so the
//! bounding sphere always fits the image, whatever the object's scale or position. The default 3/4
//! view (azimuth -45°, elevation 25°) sees the −Y ("front") and +X sides and the top.
//!
//! Images are anti-aliased by supersampling (3×3 samples a pixel up to one megapixel) and rasterized
//! in parallel. Nothing here panics on odd input: empty items give a blank panel reading "empty".
//!
//! ```no_run
//! use tssr_mesh::render::{render_panels, Item, Panel, RenderOptions};
//! # fn demo(points: &tssr_mesh::PointCloud, out: &tssr_mesh::Mesh, gt: &tssr_mesh::Mesh) {
//! let opts = RenderOptions { wireframe: true, ..RenderOptions::default() };
//! let sheet = render_panels(
//!     &[
//!         Panel::new(Item::Points(points), "input points"),
//!         Panel::new(Item::Mesh(out), format!("generated {} faces", out.num_faces())),
//!         Panel::new(Item::Mesh(gt), "ground truth"),
//!     ],
//!     &opts,
//! );
//! sheet.save_png(std::path::Path::new("compare.png")).unwrap();
//! # }
//! ```

mod camera;
mod font;
mod plot;
mod raster;
mod sheet;

use std::fmt;
use std::io::{self, Write};
use std::path::Path;

use crate::atomic::write_atomic;
use crate::error::{FileError, MeshError};
use crate::{Mesh, PointCloud};

pub use plot::{line_chart, Series};
pub use sheet::{render_item, render_mesh, render_panels, render_points, tile};

/// The most views a sheet shows.
pub const MAX_VIEWS: u32 = 8;
/// The largest width or height of one view, in pixels.
pub const MAX_SIDE: u32 = 4096;
/// The smallest width or height of one view, in pixels.
pub const MIN_SIDE: u32 = 16;

/// How to render.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderOptions {
    /// Width of one view in pixels (clamped to [`MIN_SIDE`]..=[`MAX_SIDE`]).
    pub width: u32,
    /// Height of one view in pixels (clamped to [`MIN_SIDE`]..=[`MAX_SIDE`]).
    pub height: u32,
    /// Draw the edges of the visible faces.
    pub wireframe: bool,
    /// Number of views at evenly spaced azimuths, starting at `azimuth_deg` (clamped to 1..=[`MAX_VIEWS`]).
    pub views: u32,
    /// Azimuth of the (first) view in degrees, from +X towards +Y around +Z.
    pub azimuth_deg: f32,
    /// Elevation of the camera above the XY plane in degrees (clamped to ±89°).
    pub elevation_deg: f32,
}

impl Default for RenderOptions {
    /// 512 × 512, no wireframe, one 3/4 view from slightly above.
    fn default() -> Self {
        RenderOptions { width: 512, height: 512, wireframe: false, views: 1, azimuth_deg: -45.0, elevation_deg: 25.0 }
    }
}

impl RenderOptions {
    /// The options with every field brought into its valid range (non-finite angles → the defaults).
    pub(crate) fn sanitized(&self) -> RenderOptions {
        let d = RenderOptions::default();
        RenderOptions {
            width: self.width.clamp(MIN_SIDE, MAX_SIDE),
            height: self.height.clamp(MIN_SIDE, MAX_SIDE),
            wireframe: self.wireframe,
            views: self.views.clamp(1, MAX_VIEWS),
            azimuth_deg: if self.azimuth_deg.is_finite() { self.azimuth_deg % 360.0 } else { d.azimuth_deg },
            elevation_deg: if self.elevation_deg.is_finite() {
                self.elevation_deg.clamp(-89.0, 89.0)
            } else {
                d.elevation_deg
            },
        }
    }

    /// The azimuths of the views, in degrees.
    pub(crate) fn azimuths(&self) -> Vec<f32> {
        let k = self.views.clamp(1, MAX_VIEWS);
        (0..k).map(|i| self.azimuth_deg + 360.0 * i as f32 / k as f32).collect()
    }
}

/// Something to render.
#[derive(Clone, Copy, Debug)]
pub enum Item<'a> {
    /// A mesh, flat-shaded.
    Mesh(&'a Mesh),
    /// A mesh whose flagged faces (one flag per face) are drawn in the highlight colour on their
    /// front (an edit's region, or its new faces).
    Marked(&'a Mesh, &'a [bool]),
    /// A point cloud.
    Points(&'a PointCloud),
}

impl Item<'_> {
    /// True when there is nothing to draw (no faces, or no points).
    pub fn is_empty(&self) -> bool {
        match self {
            Item::Mesh(m) | Item::Marked(m, _) => m.is_empty(),
            Item::Points(p) => p.is_empty(),
        }
    }
}

/// One captioned panel of [`render_panels`].
#[derive(Clone, Debug)]
pub struct Panel<'a> {
    /// What the panel shows.
    pub item: Item<'a>,
    /// Text shown above the panel (printable ASCII; other characters show as `?`).
    pub caption: String,
}

impl<'a> Panel<'a> {
    /// A panel of `item` under `caption`.
    pub fn new(item: Item<'a>, caption: impl Into<String>) -> Panel<'a> {
        Panel { item, caption: caption.into() }
    }
}

/// An 8-bit sRGB image, rows top to bottom.
///
/// Invariant: `rgb.len() == width * height * 3`.
#[derive(Clone, PartialEq, Eq)]
pub struct Image {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
}

impl fmt::Debug for Image {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Image({}x{})", self.width, self.height)
    }
}

impl Image {
    /// An image filled with one colour.
    pub fn new(width: u32, height: u32, colour: [u8; 3]) -> Image {
        let n = width as usize * height as usize;
        Image { width, height, rgb: colour.iter().copied().cycle().take(n * 3).collect() }
    }

    /// Wrap pixel data; `None` when `rgb.len() != width * height * 3`.
    pub fn from_rgb(width: u32, height: u32, rgb: Vec<u8>) -> Option<Image> {
        (rgb.len() == width as usize * height as usize * 3).then_some(Image { width, height, rgb })
    }

    /// The width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// The height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }
    /// The pixels, 3 bytes each, row by row.
    pub fn rgb(&self) -> &[u8] {
        &self.rgb
    }
    /// The pixels, consuming the image.
    pub fn into_rgb(self) -> Vec<u8> {
        self.rgb
    }

    /// The pixel at (`x`, `y`); panics when out of bounds.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        assert!(x < self.width && y < self.height, "pixel ({x}, {y}) outside a {}x{} image", self.width, self.height);
        let i = (y as usize * self.width as usize + x as usize) * 3;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// Set a pixel; out-of-bounds coordinates are ignored.
    pub(crate) fn put(&mut self, x: i64, y: i64, colour: [u8; 3]) {
        if x >= 0 && y >= 0 && x < self.width as i64 && y < self.height as i64 {
            let i = (y as usize * self.width as usize + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&colour);
        }
    }

    /// Fill a rectangle (clipped to the image).
    pub(crate) fn fill_rect(&mut self, x: i64, y: i64, w: u32, h: u32, colour: [u8; 3]) {
        for yy in y..y + h as i64 {
            for xx in x..x + w as i64 {
                self.put(xx, yy, colour);
            }
        }
    }

    /// Copy `src` with its top-left corner at (`x`, `y`) (clipped to the image).
    pub(crate) fn blit(&mut self, src: &Image, x: u32, y: u32) {
        if x >= self.width || y >= self.height {
            return;
        }
        let w = src.width.min(self.width - x) as usize;
        for row in 0..src.height.min(self.height - y) as usize {
            let s = row * src.width as usize * 3;
            let d = ((y as usize + row) * self.width as usize + x as usize) * 3;
            self.rgb[d..d + w * 3].copy_from_slice(&src.rgb[s..s + w * 3]);
        }
    }

    /// Write the image as an 8-bit RGB PNG.
    pub fn encode_png<W: Write>(&self, w: W) -> io::Result<()> {
        let to_io = |e: png::EncodingError| match e {
            png::EncodingError::IoError(e) => e,
            e => io::Error::other(e),
        };
        let mut enc = png::Encoder::new(w, self.width, self.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(to_io)?;
        writer.write_image_data(&self.rgb).map_err(to_io)?;
        writer.finish().map_err(to_io)
    }

    /// Save as a PNG file, atomically (a reader never sees a half-written file).
    pub fn save_png(&self, path: &Path) -> Result<(), FileError> {
        if self.width == 0 || self.height == 0 {
            return Err(MeshError::Invalid(format!("cannot save a {}x{} image", self.width, self.height)).at(path));
        }
        write_atomic(path, |w| self.encode_png(w)).map_err(|e| MeshError::Io(e).at(path))
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A unit cube `[0, 1]^3` scaled by `s` and moved by `off`, faces outward.
    pub(crate) fn cube(s: f32, off: [f32; 3]) -> Mesh {
        let mut v = Vec::new();
        for i in 0..8u32 {
            let c = [(i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32];
            v.push([c[0] * s + off[0], c[1] * s + off[1], c[2] * s + off[2]]);
        }
        let f = vec![
            [0, 2, 1],
            [1, 2, 3], // z = 0
            [4, 5, 6],
            [5, 7, 6], // z = 1
            [0, 1, 4],
            [1, 5, 4], // y = 0
            [2, 6, 3],
            [3, 6, 7], // y = 1
            [0, 4, 2],
            [2, 4, 6], // x = 0
            [1, 3, 5],
            [3, 7, 5], // x = 1
        ];
        Mesh::new(v, f).unwrap()
    }

    #[test]
    fn cube_faces_point_outward() {
        let m = cube(1.0, [0.0; 3]);
        for f in 0..m.num_faces() {
            let [a, b, c] = m.triangle(f);
            let centroid =
                [(a[0] + b[0] + c[0]) / 3.0 - 0.5, (a[1] + b[1] + c[1]) / 3.0 - 0.5, (a[2] + b[2] + c[2]) / 3.0 - 0.5];
            assert!(crate::geom::dot(m.face_normal(f), centroid) > 0.0, "face {f} points inward");
        }
    }

    #[test]
    fn options_are_sanitized() {
        let o = RenderOptions {
            width: 0,
            height: 100_000,
            views: 0,
            azimuth_deg: f32::NAN,
            elevation_deg: 200.0,
            ..Default::default()
        }
        .sanitized();
        assert_eq!((o.width, o.height, o.views), (MIN_SIDE, MAX_SIDE, 1));
        assert_eq!((o.azimuth_deg, o.elevation_deg), (-45.0, 89.0));
        let o = RenderOptions { views: 4, azimuth_deg: 0.0, ..Default::default() };
        assert_eq!(o.azimuths(), vec![0.0, 90.0, 180.0, 270.0]);
    }

    #[test]
    fn png_roundtrip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cube.png");
        let img = render_mesh(&cube(1.0, [0.0; 3]), &RenderOptions { width: 96, height: 64, ..Default::default() });
        img.save_png(&path).unwrap();
        let decoder = png::Decoder::new(std::fs::File::open(&path).unwrap());
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (96, 64));
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(&buf[..info.buffer_size()], img.rgb());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "temporary file left behind");
    }

    #[test]
    fn save_into_missing_dir_is_an_error_with_the_path() {
        let img = Image::new(4, 4, [0; 3]);
        let err = img.save_png(Path::new("/nonexistent-dir-tssr/x.png")).unwrap_err();
        assert!(err.to_string().contains("/nonexistent-dir-tssr/x.png"));
        assert!(Image::new(0, 4, [0; 3]).save_png(Path::new("/tmp/never-written.png")).is_err());
    }

    #[test]
    fn image_helpers() {
        let mut a = Image::new(4, 3, [1, 2, 3]);
        assert_eq!(a.rgb().len(), 36);
        a.blit(&Image::new(10, 10, [9; 3]), 3, 2);
        assert_eq!(a.pixel(3, 2), [9; 3]);
        assert_eq!(a.pixel(2, 2), [1, 2, 3]);
        a.put(-1, 100, [0; 3]); // ignored
        assert!(Image::from_rgb(2, 2, vec![0; 11]).is_none());
        assert_eq!(format!("{a:?}"), "Image(4x3)");
    }
}

//! Auto-framing perspective camera and the lights that go with it.

use super::Item;
use crate::geom::{self, Aabb, V3};

/// Half the field of view across the smaller image side.
const HALF_FOV_DEG: f64 = 20.0;
/// Share of the half-extent of the smaller image side that the bounding sphere's silhouette fills.
const FILL: f64 = 0.9;

/// The part of space a camera has to show: a sphere around the centre of the bounds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Frame {
    pub center: V3,
    pub radius: f64,
}

impl Frame {
    /// The frame of a set of items: the centre of their union bounding box and the distance from it
    /// to the farthest point (vertex used by a face, or sample point). Empty input gives the unit
    /// sphere; a degenerate extent (one point) gets a small positive radius.
    pub fn of_items(items: &[Item<'_>]) -> Frame {
        let points = || {
            items.iter().flat_map(|item| -> Box<dyn Iterator<Item = V3> + '_> {
                match item {
                    Item::Mesh(m) | Item::Marked(m, _) => {
                        Box::new(m.faces().iter().flatten().map(|&i| geom::to64(m.vertices()[i as usize])))
                    }
                    Item::Points(p) => Box::new(p.points().iter().map(|&v| geom::to64(v))),
                }
            })
        };
        let bounds = Aabb::from_points(points());
        if bounds.is_empty() {
            return Frame { center: [0.0; 3], radius: 1.0 };
        }
        let center = bounds.center();
        let r2 = points().map(|p| geom::dot(geom::sub(p, center), geom::sub(p, center))).fold(0.0, f64::max);
        // A radius too small for the f32 coordinates to resolve (one point, or all points equal) is
        // raised to a tiny share of the centre's magnitude, or to 1 at the origin.
        let magnitude = center.iter().fold(0.0f64, |m, c| m.max(c.abs()));
        let radius = r2.sqrt().max(1e-7 * magnitude);
        Frame { center, radius: if radius > 1e-300 { radius } else { 1.0 } }
    }
}

/// A perspective camera for one viewport: a pose, a pinhole projection to pixel coordinates
/// (x right, y down) and two camera-fixed lights.
#[derive(Clone, Debug)]
pub(crate) struct Camera {
    pub eye: V3,
    right: V3,
    up: V3,
    fwd: V3,
    focal: f64,
    cx: f64,
    cy: f64,
    /// Distance from the eye to the frame centre, and the frame radius (for depth cueing).
    pub distance: f64,
    pub radius: f64,
    /// Unit directions towards the key light (upper front-left) and the fill light (right, a bit low).
    pub key: V3,
    pub fill: V3,
    /// The camera's up direction, for the sky term of the ambient light.
    pub sky: V3,
}

impl Camera {
    /// A camera that shows all of `frame` in a `width` × `height` viewport, looking at its centre
    /// from `azimuth_deg` (from +X towards +Y around +Z) and `elevation_deg` (clamped to ±89°).
    pub fn fit(frame: &Frame, azimuth_deg: f32, elevation_deg: f32, width: u32, height: u32) -> Camera {
        let az = (azimuth_deg as f64).to_radians();
        let el = (elevation_deg as f64).clamp(-89.0, 89.0).to_radians();
        let to_eye = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
        let tan_half = HALF_FOV_DEG.to_radians().tan();
        // The sphere's silhouette has angular radius asin(r / d); make its tangent FILL * tan_half.
        let t = FILL * tan_half;
        let distance = frame.radius * (1.0 + 1.0 / (t * t)).sqrt();
        let eye = geom::add(frame.center, geom::scale(to_eye, distance));
        let fwd = geom::scale(to_eye, -1.0);
        let right = geom::normalize(geom::cross(fwd, [0.0, 0.0, 1.0]));
        let up = geom::cross(right, fwd);
        let light = |r: f64, u: f64, towards_viewer: f64| {
            geom::normalize(geom::add(
                geom::add(geom::scale(right, r), geom::scale(up, u)),
                geom::scale(fwd, -towards_viewer),
            ))
        };
        Camera {
            eye,
            right,
            up,
            fwd,
            focal: 0.5 * width.min(height) as f64 / tan_half,
            cx: 0.5 * width as f64,
            cy: 0.5 * height as f64,
            distance,
            radius: frame.radius,
            key: light(-0.7, 0.8, 0.6),
            fill: light(0.8, -0.15, 0.45),
            sky: up,
        }
    }

    /// Project a point: pixel x, pixel y and the relative inverse depth `distance / z` (about 1 at the
    /// frame centre, whatever the scale; larger is nearer). `None` for points not in front of the
    /// camera (which a fitted frame never contains).
    #[inline]
    pub fn project(&self, p: V3) -> Option<[f64; 3]> {
        let v = geom::sub(p, self.eye);
        let z = geom::dot(v, self.fwd);
        if !z.is_finite() || z <= 1e-9 * self.distance {
            return None;
        }
        let iz = 1.0 / z;
        let (x, y) = (geom::dot(v, self.right) * iz, geom::dot(v, self.up) * iz);
        Some([self.cx + self.focal * x, self.cy - self.focal * y, self.distance * iz])
    }

    /// True when a surface at `p` with normal `n` faces the camera.
    #[inline]
    pub fn faces(&self, p: V3, n: V3) -> bool {
        geom::dot(n, geom::sub(self.eye, p)) > 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::tests::cube;
    use crate::PointCloud;

    #[test]
    fn frame_of_items() {
        let m = cube(2.0, [10.0, 0.0, 0.0]);
        let f = Frame::of_items(&[Item::Mesh(&m)]);
        assert_eq!(f.center, [11.0, 1.0, 1.0]);
        assert!((f.radius - 3f64.sqrt()).abs() < 1e-9);
        assert_eq!(Frame::of_items(&[]), Frame { center: [0.0; 3], radius: 1.0 });
        let p = PointCloud::new(vec![[5.0; 3]; 3], None).unwrap();
        let f = Frame::of_items(&[Item::Points(&p)]);
        assert_eq!(f.center, [5.0; 3]);
        assert!(f.radius > 0.0);
        let both = Frame::of_items(&[Item::Mesh(&m), Item::Points(&p)]);
        assert!(both.radius > Frame::of_items(&[Item::Mesh(&m)]).radius);
    }

    #[test]
    fn fitted_camera_keeps_the_sphere_inside() {
        let frame = Frame { center: [1e5, -3e4, 7.0], radius: 250.0 };
        for &(az, el) in &[(-45.0, 25.0), (0.0, 0.0), (90.0, 89.0), (200.0, -60.0)] {
            let cam = Camera::fit(&frame, az, el, 300, 200);
            // Points on the sphere in many directions project inside the viewport.
            for i in 0..200 {
                let t = i as f64 * 0.37;
                let (s, c) = ((i as f64 * 0.11).sin(), (i as f64 * 0.11).cos());
                let d = [c * t.cos(), c * t.sin(), s];
                let p = geom::add(frame.center, geom::scale(d, frame.radius));
                let [x, y, iz] = cam.project(p).unwrap();
                assert!(x > 0.0 && x < 300.0 && y > 0.0 && y < 200.0, "({x}, {y}) at az {az} el {el}");
                assert!(iz > 0.0);
            }
            let [x, y, _] = cam.project(frame.center).unwrap();
            assert!((x - 150.0).abs() < 1e-6 && (y - 100.0).abs() < 1e-6);
        }
    }

    #[test]
    fn z_is_up_and_behind_is_rejected() {
        let cam = Camera::fit(&Frame { center: [0.0; 3], radius: 1.0 }, -45.0, 25.0, 100, 100);
        let [_, y_top, _] = cam.project([0.0, 0.0, 0.5]).unwrap();
        let [_, y_bottom, _] = cam.project([0.0, 0.0, -0.5]).unwrap();
        assert!(y_top < y_bottom, "+Z must be drawn up");
        // +X is towards the right of the default view, -Y towards the left.
        let [x_px, ..] = cam.project([0.5, 0.0, 0.0]).unwrap();
        let [x_my, ..] = cam.project([0.0, -0.5, 0.0]).unwrap();
        assert!(x_px > 50.0 && x_my < 50.0);
        assert!(cam.project(geom::scale(cam.eye, 2.0)).is_none());
        assert!(cam.faces([0.0; 3], geom::normalize(cam.eye)));
    }
}

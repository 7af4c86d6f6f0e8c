//! Small vector helpers on `[f64; 3]` / `[f32; 3]` and an axis-aligned box.

/// A 3-vector of `f64`.
pub type V3 = [f64; 3];

/// Widen to `f64`.
#[inline]
pub fn to64(v: [f32; 3]) -> V3 {
    [v[0] as f64, v[1] as f64, v[2] as f64]
}
/// Narrow to `f32`.
#[inline]
pub fn to32(v: V3) -> [f32; 3] {
    [v[0] as f32, v[1] as f32, v[2] as f32]
}
/// `a + b`.
#[inline]
pub fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
/// `a - b`.
#[inline]
pub fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
/// `a · s`.
#[inline]
pub fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
/// The dot product `a · b`.
#[inline]
pub fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
/// The cross product `a × b`.
#[inline]
pub fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
/// The Euclidean length `|a|`.
#[inline]
pub fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}
/// `a / |a|`, or zero for a zero vector.
#[inline]
pub fn normalize(a: V3) -> V3 {
    let n = norm(a);
    if n > 0.0 {
        scale(a, 1.0 / n)
    } else {
        [0.0; 3]
    }
}

/// `p` turned by `angle` radians counter-clockwise about the z axis.
#[inline]
pub fn turn_about_z(p: V3, angle: f64) -> V3 {
    let (s, c) = angle.sin_cos();
    [c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]]
}

/// Twice the area vector of triangle (a, b, c): its direction is the face normal.
#[inline]
pub fn triangle_cross(a: V3, b: V3, c: V3) -> V3 {
    cross(sub(b, a), sub(c, a))
}

/// Area of triangle (a, b, c).
#[inline]
pub fn triangle_area(a: V3, b: V3, c: V3) -> f64 {
    0.5 * norm(triangle_cross(a, b, c))
}

/// An axis-aligned bounding box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// The lower corner.
    pub min: V3,
    /// The upper corner.
    pub max: V3,
}

impl Aabb {
    /// The empty box (grows from the first point).
    pub const EMPTY: Aabb = Aabb { min: [f64::INFINITY; 3], max: [f64::NEG_INFINITY; 3] };

    /// The smallest box holding the points (empty for none).
    pub fn from_points<I: IntoIterator<Item = V3>>(pts: I) -> Aabb {
        let mut b = Aabb::EMPTY;
        for p in pts {
            b.grow(p);
        }
        b
    }
    /// Grow to hold `p`.
    #[inline]
    pub fn grow(&mut self, p: V3) {
        for ((lo, hi), c) in self.min.iter_mut().zip(self.max.iter_mut()).zip(p) {
            *lo = lo.min(c);
            *hi = hi.max(c);
        }
    }
    /// The smallest box holding both boxes.
    #[inline]
    pub fn union(&self, o: &Aabb) -> Aabb {
        let mut b = *self;
        b.grow(o.min);
        b.grow(o.max);
        b
    }
    /// Whether the box holds no point.
    pub fn is_empty(&self) -> bool {
        self.min[0] > self.max[0]
    }
    /// The centre.
    pub fn center(&self) -> V3 {
        scale(add(self.min, self.max), 0.5)
    }
    /// The side lengths, `max - min`.
    pub fn extent(&self) -> V3 {
        sub(self.max, self.min)
    }
    /// The longest side.
    pub fn longest_side(&self) -> f64 {
        let e = self.extent();
        e[0].max(e[1]).max(e[2])
    }
    /// Squared distance from `p` to the box (0 inside).
    #[inline]
    pub fn dist2(&self, p: V3) -> f64 {
        (0..3)
            .map(|k| {
                let v = (self.min[k] - p[k]).max(0.0).max(p[k] - self.max[k]);
                v * v
            })
            .sum()
    }
}

//! A seeded generator of artist-like low-poly meshes, so the project can train and test without any
//! mesh files.
//!
//! [`procedural`] turns a seed into a [`Shape`]: a family, a triangle [`Mesh`] and the parameters it drew.
//! [`write_dataset`] writes many of them as OBJ files with a `manifest.json`.
//!
//! # Conventions
//!
//! * **Z-up.** Every shape stands upright on the z = 0 plane, centred on the origin in x and y (its
//!   bounding box centre). Units are metre-like with realistic proportions; scale does not matter to
//!   the tokenizer, which normalises.
//! * **Clean parts.** A shape is one or more *parts*. Each part is a closed 2-manifold surface:
//!   every edge is shared by exactly two faces that traverse it in opposite directions, faces are
//!   counter-clockwise seen from outside (right-hand normals point outward, signed volume > 0),
//!   vertices are shared exactly (no duplicates), and no face is degenerate or repeated. Flat
//!   polygons use the minimal number of triangles, as an artist's triangulated export would: an
//!   n-gon as n − 2 triangles (a fan when convex, ear clipping for the non-convex outlines), a quad
//!   as 2. Parts of an assembly never share vertices and never share a vertex *position*; they may
//!   touch or pass into each other, as kit pieces do.
//! * **Yaw.** After building, a shape is turned about z by [`ShapeOptions::yaw`]: not at all, by a
//!   multiple of 90° (exactly, so axis-aligned shapes stay axis-aligned) or by any angle.
//! * **Determinism.** The same seed and options give the identical mesh, bit for bit, on every
//!   platform: all randomness comes from one `ChaCha8Rng::seed_from_u64(seed)`.
//! * **Datasets.** Shape `i` of a dataset with seed `s` is `procedural(dataset_seed(s, i), opts)`, with
//!   `dataset_seed(s, i) = s.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ i`, so datasets with different
//!   seeds do not overlap.
//! * **Face budget.** A draw whose face count falls outside
//!   `[ShapeOptions::min_faces, ShapeOptions::max_faces]` is re-drawn from the same random stream,
//!   first within the family (up to 64 times), then with a new family, so the result always fits.
//!
//! # Families
//!
//! "Faces" is the range a family can produce ([`Family::face_range`]; with the default budget of
//! 12–800 faces the counts below 12 are re-drawn) and, in parentheses, the mean over 400 seeds with
//! the default budget.
//!
//! | Family | Parts | What is drawn | Faces |
//! |---|---|---|---|
//! | `box` | 1 | width, depth, height (log-uniform 0.1–2) | 12 |
//! | `beveled_box` | 1 | size; bevel of the 4 vertical edges (octagonal prism) or of all 12 | 28–44 (39) |
//! | `prism` | 1 | 3, 5–8 sides, radius, length, x-stretch; upright or lying on a face | 8–28 (22) |
//! | `cylinder` | 1 | 6–32 sides, radius, height ratio 0.15–8; upright or lying | 20–124 (57) |
//! | `pyramid` | 1 | 3–8 sides (mostly 4), height, stretch; plain or obelisk (tapered shaft + tip) | 4–30 (18) |
//! | `cone` | 1 | 6–32 sides; plain, tipped (cylinder + cone) or bicone | 10–126 (39) |
//! | `frustum` | 1 | 3–32 sides, top/bottom ratio, narrowing or widening upward | 8–124 (46) |
//! | `uv_sphere` | 1 | 6–16 segments, 3–8 rings; sphere/ellipsoid, dome, or capsule (upright/lying) | 22–256 (92) |
//! | `icosphere` | 1 | subdivision 0 or 1, radius, vertical stretch | 20, 80 (51) |
//! | `torus` | 1 | 6–16 × 3–8 segments, tube ratio; flat or standing | 36–256 (108) |
//! | `wedge` | 1 | right-triangle wedge, roof, ramp or landing profile, extruded horizontally | 8–12 (12) |
//! | `lathe` | 1 | 6–24 sides; barrel, vase, bottle, goblet or finial profile | 32–332 (134) |
//! | `rock` | 1 | icosphere 0/1 with each vertex pushed along its ray, squashed | 20, 80 (61) |
//! | `extrude_l` | 1 | L outline (bar widths); flat footprint or standing bracket | 20 |
//! | `extrude_t` | 1 | T outline; flat or standing | 28 |
//! | `extrude_u` | 1 | U outline (wall, base); flat or standing (arch, cradle) | 28 |
//! | `stairs` | 1 | 2–10 steps of real rise/run, width; solid block or slab underside | 20–88 (54) |
//! | `star` | 1 | 4–8 points, inner ratio; flat or standing | 28–60 (42) |
//! | `cross` | 1 | plus sign (flat/standing) or Latin cross (standing) | 44 |
//! | `arrow` | 1 | plain, notched tail or double-headed; flat or standing | 24–36 (28) |
//! | `table` | 3–9 | rectangular top + 4 legs (square/round/tapered) ± apron, or round top on a pedestal or 3–4 legs | 60–300 (119) |
//! | `chair` | 5–12 | seat, 4 legs, back (rail + 0–4 slats, panel or ladder) or backless, ± stretchers | 60–272 (114) |
//! | `shelf` | 5–13 | 2 sides, bottom, inset/cap top, 1–6 shelves, ± back, divider, plinth | 60–156 (88) |
//! | `lamp` | 3–4 | base (disc/frustum/box/dome), pole, shade (shell + bulb, solid frustum or cone); desk or floor | 46–522 (199) |
//! | `building` | 2–24 | box or L body, 1–3 floors, gable/hip/pyramid/flat/shed roof, door, windows, chimney | 18–304 (137) |
//! | `tower` | 2–23 | 4–16 sides, ± taper, ± plinth, cone roof / battlements / flat cap, windows | 18–420 (162) |
//! | `bench` | 3–15 | slab or slatted seat, 2 panels or 4 legs (± stretcher), ± slatted backrest | 36–180 (96) |
//! | `fence` | 3–24 | 2–5 posts (flat or pointed), 1–3 rails, or 2–4 posts with rails and pickets | 36–376 (114) |
//! | `tree` | 2–5 | tapered trunk; 1–4 stacked cones, a rough ball, a cluster, or a poplar ellipsoid | 26–348 (87) |
//! | `column` | 3–6 | square plinth (1–2 steps), ± torus moulding, (tapered) shaft, ± echinus, abacus | 52–428 (145) |
//!
//! Every shape's `params` also records `parts` and `yaw_deg`.

mod assembly;
mod builder;
mod dataset;
mod extrusion;
mod primitives;
#[cfg(test)]
mod tests;

use std::f64::consts::TAU;
use std::fmt;
use std::str::FromStr;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::MeshError;
use crate::geom::{Aabb, V3};
use crate::mesh::Mesh;
use builder::{Draw, Part};

pub use dataset::{dataset_seed, write_dataset, Manifest, ManifestEntry};

/// A family of shapes (see the [module documentation](self) for what each draws).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    /// A rectangular box.
    Box,
    /// A box with bevelled vertical edges (an octagonal prism) or all 12 edges bevelled.
    BeveledBox,
    /// A prism of 3 or 5–8 sides, upright or lying on a face.
    Prism,
    /// A cylinder of 6–32 sides, upright or lying.
    Cylinder,
    /// A pyramid of 3–8 sides, plain or an obelisk.
    Pyramid,
    /// A cone of 6–32 sides: plain, tipped (cylinder + cone) or a bicone.
    Cone,
    /// A truncated cone of 3–32 sides, narrowing or widening upward.
    Frustum,
    /// A UV sphere: sphere, ellipsoid, dome or capsule.
    UvSphere,
    /// A (stretched) icosphere of subdivision 0 or 1.
    Icosphere,
    /// A torus, flat or standing.
    Torus,
    /// A wedge, roof, ramp or landing profile, extruded horizontally.
    Wedge,
    /// A surface of revolution: barrel, vase, bottle, goblet or finial.
    Lathe,
    /// An icosphere with randomly pushed vertices, squashed.
    Rock,
    /// An extruded L outline, flat or standing.
    ExtrudeL,
    /// An extruded T outline, flat or standing.
    ExtrudeT,
    /// An extruded U outline, flat or standing.
    ExtrudeU,
    /// A flight of 2–10 steps.
    Stairs,
    /// An extruded star of 4–8 points, flat or standing.
    Star,
    /// An extruded plus sign or Latin cross.
    Cross,
    /// An extruded arrow: plain, notched or double-headed.
    Arrow,
    /// A table: a top on legs or a pedestal.
    Table,
    /// A chair: seat, legs and an optional back.
    Chair,
    /// A shelf unit: sides, bottom, top and shelves.
    Shelf,
    /// A desk or floor lamp: base, pole and shade.
    Lamp,
    /// A building: body, roof, door, windows, chimney.
    Building,
    /// A tower: shaft with a cone roof, battlements or flat cap.
    Tower,
    /// A bench: seat on panels or legs, with an optional backrest.
    Bench,
    /// A fence section: posts with rails or pickets.
    Fence,
    /// A tree: a tapered trunk under a crown.
    Tree,
    /// A classical column: plinth, shaft, capital.
    Column,
}

impl Family {
    /// Every family, in the order of the documentation table.
    pub const ALL: [Family; 30] = [
        Family::Box,
        Family::BeveledBox,
        Family::Prism,
        Family::Cylinder,
        Family::Pyramid,
        Family::Cone,
        Family::Frustum,
        Family::UvSphere,
        Family::Icosphere,
        Family::Torus,
        Family::Wedge,
        Family::Lathe,
        Family::Rock,
        Family::ExtrudeL,
        Family::ExtrudeT,
        Family::ExtrudeU,
        Family::Stairs,
        Family::Star,
        Family::Cross,
        Family::Arrow,
        Family::Table,
        Family::Chair,
        Family::Shelf,
        Family::Lamp,
        Family::Building,
        Family::Tower,
        Family::Bench,
        Family::Fence,
        Family::Tree,
        Family::Column,
    ];

    /// The snake_case name (as in manifests, and as [`FromStr`] accepts).
    pub fn name(self) -> &'static str {
        match self {
            Family::Box => "box",
            Family::BeveledBox => "beveled_box",
            Family::Prism => "prism",
            Family::Cylinder => "cylinder",
            Family::Pyramid => "pyramid",
            Family::Cone => "cone",
            Family::Frustum => "frustum",
            Family::UvSphere => "uv_sphere",
            Family::Icosphere => "icosphere",
            Family::Torus => "torus",
            Family::Wedge => "wedge",
            Family::Lathe => "lathe",
            Family::Rock => "rock",
            Family::ExtrudeL => "extrude_l",
            Family::ExtrudeT => "extrude_t",
            Family::ExtrudeU => "extrude_u",
            Family::Stairs => "stairs",
            Family::Star => "star",
            Family::Cross => "cross",
            Family::Arrow => "arrow",
            Family::Table => "table",
            Family::Chair => "chair",
            Family::Shelf => "shelf",
            Family::Lamp => "lamp",
            Family::Building => "building",
            Family::Tower => "tower",
            Family::Bench => "bench",
            Family::Fence => "fence",
            Family::Tree => "tree",
            Family::Column => "column",
        }
    }

    /// The smallest and largest face count this family can produce.
    pub fn face_range(self) -> (usize, usize) {
        match self {
            Family::Box => (12, 12),
            Family::BeveledBox => (28, 44),
            Family::Prism => (8, 28),
            Family::Cylinder => (20, 124),
            Family::Pyramid => (4, 30),
            Family::Cone => (10, 126),
            Family::Frustum => (8, 124),
            Family::UvSphere => (22, 256),
            Family::Icosphere => (20, 80),
            Family::Torus => (36, 256),
            Family::Wedge => (8, 12),
            Family::Lathe => (32, 332),
            Family::Rock => (20, 80),
            Family::ExtrudeL => (20, 20),
            Family::ExtrudeT => (28, 28),
            Family::ExtrudeU => (28, 28),
            Family::Stairs => (20, 88),
            Family::Star => (28, 60),
            Family::Cross => (44, 44),
            Family::Arrow => (24, 36),
            Family::Table => (60, 300),
            Family::Chair => (60, 272),
            Family::Shelf => (60, 156),
            Family::Lamp => (46, 522),
            Family::Building => (18, 304),
            Family::Tower => (18, 420),
            Family::Bench => (36, 180),
            Family::Fence => (36, 376),
            Family::Tree => (26, 348),
            Family::Column => (52, 428),
        }
    }

    /// Whether shapes of this family consist of several parts.
    pub fn is_assembly(self) -> bool {
        matches!(
            self,
            Family::Table
                | Family::Chair
                | Family::Shelf
                | Family::Lamp
                | Family::Building
                | Family::Tower
                | Family::Bench
                | Family::Fence
                | Family::Tree
                | Family::Column
        )
    }

    /// Draw this family's parameters and build its parts.
    fn build(self, d: &mut Draw) -> Vec<Part> {
        match self {
            Family::Box => primitives::box_shape(d),
            Family::BeveledBox => primitives::beveled_box(d),
            Family::Prism => primitives::prism(d),
            Family::Cylinder => primitives::cylinder(d),
            Family::Pyramid => primitives::pyramid(d),
            Family::Cone => primitives::cone(d),
            Family::Frustum => primitives::frustum_shape(d),
            Family::UvSphere => primitives::uv_sphere(d),
            Family::Icosphere => primitives::ico_sphere(d),
            Family::Torus => primitives::torus(d),
            Family::Wedge => primitives::wedge(d),
            Family::Lathe => primitives::lathe(d),
            Family::Rock => primitives::rock(d),
            Family::ExtrudeL => extrusion::extrude_l(d),
            Family::ExtrudeT => extrusion::extrude_t(d),
            Family::ExtrudeU => extrusion::extrude_u(d),
            Family::Stairs => extrusion::stairs(d),
            Family::Star => extrusion::star(d),
            Family::Cross => extrusion::cross(d),
            Family::Arrow => extrusion::arrow(d),
            Family::Table => assembly::table(d),
            Family::Chair => assembly::chair(d),
            Family::Shelf => assembly::shelf(d),
            Family::Lamp => assembly::lamp(d),
            Family::Building => assembly::building(d),
            Family::Tower => assembly::tower(d),
            Family::Bench => assembly::bench(d),
            Family::Fence => assembly::fence(d),
            Family::Tree => assembly::tree(d),
            Family::Column => assembly::column(d),
        }
    }
}

impl fmt::Display for Family {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Family {
    type Err = MeshError;

    /// Parse a family name; case and `-` versus `_` do not matter (`UV-Sphere` is `uv_sphere`).
    fn from_str(s: &str) -> Result<Family, MeshError> {
        let key = s.trim().to_ascii_lowercase().replace('-', "_");
        Family::ALL.into_iter().find(|f| f.name() == key).ok_or_else(|| {
            let names: Vec<&str> = Family::ALL.iter().map(|f| f.name()).collect();
            MeshError::Invalid(format!("unknown shape family {s:?} (expected one of: {})", names.join(", ")))
        })
    }
}

/// How a generated shape is turned about the up (z) axis.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Yaw {
    /// As built: the main axes along x and y.
    None,
    /// A random multiple of 90°, applied exactly, as artists model axis-aligned.
    Quarter,
    /// A uniformly random angle.
    #[default]
    Free,
}

impl Yaw {
    /// The lower-case name (as [`FromStr`] accepts).
    pub fn name(self) -> &'static str {
        match self {
            Yaw::None => "none",
            Yaw::Quarter => "quarter",
            Yaw::Free => "free",
        }
    }
}

impl fmt::Display for Yaw {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Yaw {
    type Err = MeshError;

    fn from_str(s: &str) -> Result<Yaw, MeshError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "none" => Ok(Yaw::None),
            "quarter" => Ok(Yaw::Quarter),
            "free" => Ok(Yaw::Free),
            _ => Err(MeshError::Invalid(format!("unknown yaw mode {s:?} (expected none, quarter or free)"))),
        }
    }
}

/// What [`procedural`] may produce.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShapeOptions {
    /// The families to draw from, uniformly; empty means all of [`Family::ALL`].
    pub families: Vec<Family>,
    /// The most faces a shape may have.
    pub max_faces: usize,
    /// The fewest faces a shape may have.
    pub min_faces: usize,
    /// How shapes are turned about z.
    pub yaw: Yaw,
}

impl Default for ShapeOptions {
    /// All families, 12 to 800 faces, free yaw.
    fn default() -> Self {
        ShapeOptions { families: Vec::new(), max_faces: 800, min_faces: 12, yaw: Yaw::Free }
    }
}

impl ShapeOptions {
    /// The chosen families whose face range meets `[min_faces, max_faces]`.
    fn eligible(&self) -> Vec<Family> {
        let chosen: &[Family] = if self.families.is_empty() { &Family::ALL } else { &self.families };
        chosen
            .iter()
            .copied()
            .filter(|f| {
                let (lo, hi) = f.face_range();
                lo <= self.max_faces && hi >= self.min_faces
            })
            .collect()
    }

    /// Check that some chosen family can produce a face count within the budget.
    pub fn validate(&self) -> Result<(), MeshError> {
        if self.min_faces > self.max_faces {
            return Err(MeshError::Invalid(format!(
                "min_faces {} is greater than max_faces {}",
                self.min_faces, self.max_faces
            )));
        }
        if self.eligible().is_empty() {
            return Err(MeshError::Invalid(format!(
                "no chosen shape family can produce between {} and {} faces",
                self.min_faces, self.max_faces
            )));
        }
        Ok(())
    }
}

/// A generated shape.
#[derive(Clone, Debug, PartialEq)]
pub struct Shape {
    /// The family it was drawn from.
    pub family: Family,
    /// The z-up triangle mesh (all parts together).
    pub mesh: Mesh,
    /// The drawn parameters (lengths rounded to 4 significant digits), plus `parts` and `yaw_deg`.
    pub params: serde_json::Value,
}

/// Draws per family before another family is tried.
const TRIES_PER_FAMILY: usize = 64;
/// Families tried before giving up on a budget no draw meets.
const FAMILY_ROUNDS: usize = 256;

/// Generate the shape of `seed`: deterministic, so the same seed and options give the identical mesh.
///
/// # Panics
///
/// Where [`try_procedural`] errs: invalid options, or a face budget no draw meets.
pub fn procedural(seed: u64, opts: &ShapeOptions) -> Shape {
    try_procedural(seed, opts).unwrap_or_else(|e| panic!("{e}"))
}

/// Generate the shape of `seed`, or say why the options cannot produce one: invalid options (see
/// [`ShapeOptions::validate`]), or a face budget so narrow that no draw meets it after many tries
/// (e.g. a window that contains only odd counts: a closed triangle mesh has an even number of faces).
pub fn try_procedural(seed: u64, opts: &ShapeOptions) -> Result<Shape, MeshError> {
    opts.validate()?;
    let families = opts.eligible();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..FAMILY_ROUNDS {
        let family = families[rng.random_range(0..families.len())];
        for _ in 0..TRIES_PER_FAMILY {
            let mut d = Draw::new(&mut rng);
            let parts = family.build(&mut d);
            let faces: usize = parts.iter().map(|p| p.faces.len()).sum();
            if (opts.min_faces..=opts.max_faces).contains(&faces) {
                let yaw = match opts.yaw {
                    Yaw::None => YawTurn::Quarter(0),
                    Yaw::Quarter => YawTurn::Quarter(d.raw(0.0, 4.0).min(3.0) as u8),
                    Yaw::Free => YawTurn::Angle(d.raw(0.0, TAU)),
                };
                d.set("parts", parts.len());
                d.set_f("yaw_deg", yaw.degrees());
                let params = serde_json::Value::Object(d.into_params());
                return Ok(Shape { family, mesh: finish(parts, yaw), params });
            }
        }
    }
    Err(MeshError::Invalid(format!(
        "no shape with {}..={} faces found for seed {seed} (the face budget is too narrow for {:?})",
        opts.min_faces, opts.max_faces, families
    )))
}

/// The turn applied about z.
#[derive(Clone, Copy, Debug)]
enum YawTurn {
    /// `n` quarter turns, applied exactly by swapping and negating coordinates.
    Quarter(u8),
    /// An angle in radians.
    Angle(f64),
}

impl YawTurn {
    fn degrees(self) -> f64 {
        match self {
            YawTurn::Quarter(n) => 90.0 * n as f64,
            YawTurn::Angle(a) => a.to_degrees(),
        }
    }

    fn apply(self, p: V3) -> V3 {
        match self {
            YawTurn::Quarter(0) => p,
            YawTurn::Quarter(1) => [-p[1], p[0], p[2]],
            YawTurn::Quarter(2) => [-p[0], -p[1], p[2]],
            YawTurn::Quarter(_) => [p[1], -p[0], p[2]],
            YawTurn::Angle(a) => crate::geom::turn_about_z(p, a),
        }
    }
}

/// Turn the parts, stand them on z = 0 centred in x and y, and join them into one f32 mesh.
fn finish(parts: Vec<Part>, yaw: YawTurn) -> Mesh {
    let parts: Vec<Part> = parts.into_iter().map(|p| p.map(|v| yaw.apply(v))).collect();
    let bbox = Aabb::from_points(parts.iter().flat_map(|p| p.verts.iter().copied()));
    let c = bbox.center();
    let shift = [-c[0], -c[1], -bbox.min[2]];
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    for part in &parts {
        let off = vertices.len() as u32;
        vertices.extend(part.verts.iter().map(|v| {
            // `+ 0.0` turns a negative zero into a positive one.
            [(v[0] + shift[0]) as f32 + 0.0, (v[1] + shift[1]) as f32 + 0.0, (v[2] + shift[2]) as f32 + 0.0]
        }));
        faces.extend(part.faces.iter().map(|f| f.map(|i| i + off)));
    }
    Mesh::new(vertices, faces).expect("generated coordinates are finite and indices in range")
}

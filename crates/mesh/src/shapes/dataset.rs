//! Writing generated shapes as a dataset of OBJ files with a manifest.

use std::io::{self, Write};
use std::path::Path;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::{try_procedural, Shape, ShapeOptions};
use crate::atomic::write_atomic;
use crate::error::{AtPath, FileError};
use crate::mesh::Mesh;

/// The seed of shape `index` of a dataset with seed `seed`:
/// `seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index`.
///
/// Multiplying by the odd 64-bit golden-ratio constant spreads neighbouring dataset seeds far apart,
/// so datasets 0, 1, 2, … do not share shapes (dataset 0 uses seeds 0, 1, 2, …; dataset 1 starts at
/// 0x9E37_79B9_7F4A_7C15). `procedural(dataset_seed(seed, i), opts)` reproduces file `i`.
pub fn dataset_seed(seed: u64, index: usize) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index as u64
}

/// What [`write_dataset`] wrote, as stored in `manifest.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The dataset seed.
    pub seed: u64,
    /// The number of shapes.
    pub count: usize,
    /// The up axis of the files: `"z"` as generated, or `"y"`.
    pub up_axis: String,
    /// The options the shapes were generated with.
    pub options: ShapeOptions,
    /// One entry per file, in index order.
    pub shapes: Vec<ManifestEntry>,
}

/// One file of a dataset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ManifestEntry {
    /// The file name, e.g. `shape_00042.obj`.
    pub name: String,
    /// The seed [`procedural`] was called with (see [`dataset_seed`]).
    pub seed: u64,
    /// The family name.
    pub family: String,
    /// The number of faces.
    pub faces: usize,
    /// The number of vertices.
    pub vertices: usize,
    /// The drawn parameters.
    pub params: serde_json::Value,
}

/// Write `count` shapes into `dir` (created if missing) as `shape_00000.obj`, `shape_00001.obj`, … and
/// a `manifest.json` describing each, every file written atomically. Shape `i` is
/// `procedural(dataset_seed(seed, i), opts)`.
///
/// With `up_y` the files are y-up: `(x, y, z) → (x, z, −y)`, the inverse of the tokenizer's y-up to
/// z-up map `(x, y, z) → (x, −z, y)`.
pub fn write_dataset(
    dir: &Path,
    count: usize,
    seed: u64,
    opts: &ShapeOptions,
    up_y: bool,
) -> Result<Manifest, FileError> {
    opts.validate().at(dir)?;
    std::fs::create_dir_all(dir).at(dir)?;
    let width = count.saturating_sub(1).to_string().len().max(5);
    let shapes = (0..count)
        .into_par_iter()
        .map(|i| {
            let shape_seed = dataset_seed(seed, i);
            let shape = try_procedural(shape_seed, opts).at(dir)?;
            let name = format!("shape_{i:0width$}.obj");
            let path = dir.join(&name);
            write_atomic(&path, |w| write_obj(w, &shape, shape_seed, up_y)).at(&path)?;
            Ok(ManifestEntry {
                name,
                seed: shape_seed,
                family: shape.family.name().to_owned(),
                faces: shape.mesh.num_faces(),
                vertices: shape.mesh.num_vertices(),
                params: shape.params,
            })
        })
        .collect::<Result<Vec<_>, FileError>>()?;
    let manifest =
        Manifest { seed, count, up_axis: if up_y { "y" } else { "z" }.to_owned(), options: opts.clone(), shapes };
    let path = dir.join("manifest.json");
    write_atomic(&path, |w| {
        serde_json::to_writer_pretty(&mut *w, &manifest).map_err(io::Error::other)?;
        w.write_all(b"\n")
    })
    .at(&path)?;
    Ok(manifest)
}

/// Write `shape` as OBJ: a comment header, `v x y z` lines with the shortest decimal that reads back to
/// the same f32, and 1-based `f a b c` lines.
fn write_obj(w: &mut dyn Write, shape: &Shape, seed: u64, up_y: bool) -> io::Result<()> {
    writeln!(w, "# tssr procedural shape: family {} seed {seed}", shape.family)?;
    writeln!(
        w,
        "# {} vertices, {} faces, {}-up",
        shape.mesh.num_vertices(),
        shape.mesh.num_faces(),
        if up_y { "y" } else { "z" }
    )?;
    write_mesh(w, &shape.mesh, up_y)
}

fn write_mesh(w: &mut dyn Write, mesh: &Mesh, up_y: bool) -> io::Result<()> {
    for &[x, y, z] in mesh.vertices() {
        let [x, y, z] = if up_y { [x, z, -y + 0.0] } else { [x, y, z] };
        // Rust prints the shortest representation that parses back to the identical f32.
        writeln!(w, "v {x} {y} {z}")?;
    }
    for &[a, b, c] in mesh.faces() {
        writeln!(w, "f {} {} {}", a + 1, b + 1, c + 1)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::{procedural, Family};

    /// A minimal OBJ reader for the files above.
    fn read_obj(text: &str) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        let (mut v, mut f) = (Vec::new(), Vec::new());
        for line in text.lines() {
            let mut it = line.split_whitespace();
            match it.next() {
                Some("v") => v.push([0, 1, 2].map(|_| it.next().unwrap().parse::<f32>().unwrap())),
                Some("f") => f.push([0, 1, 2].map(|_| it.next().unwrap().parse::<u32>().unwrap() - 1)),
                _ => {}
            }
        }
        (v, f)
    }

    #[test]
    fn dataset_files_round_trip_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let opts = ShapeOptions::default();
        let m = write_dataset(dir.path(), 6, 7, &opts, false).unwrap();
        assert_eq!(m.shapes.len(), 6);
        assert_eq!(m.up_axis, "z");
        let read: Manifest =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("manifest.json")).unwrap()).unwrap();
        assert_eq!(read, m);
        for (i, e) in m.shapes.iter().enumerate() {
            assert_eq!(e.name, format!("shape_{i:05}.obj"));
            assert_eq!(e.seed, dataset_seed(7, i));
            let shape = procedural(e.seed, &opts);
            assert_eq!(e.family, shape.family.name());
            assert_eq!(e.faces, shape.mesh.num_faces());
            let (v, f) = read_obj(&std::fs::read_to_string(dir.path().join(&e.name)).unwrap());
            assert_eq!(v, shape.mesh.vertices(), "vertices must round-trip bit-exactly");
            assert_eq!(f, shape.mesh.faces());
        }
        // Nothing but the shapes and the manifest (no temporary files).
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 7);
    }

    #[test]
    fn y_up_files_invert_the_tokenizer_map() {
        let dir = tempfile::tempdir().unwrap();
        let opts = ShapeOptions { families: vec![Family::Chair], ..ShapeOptions::default() };
        let m = write_dataset(dir.path(), 2, 3, &opts, true).unwrap();
        assert_eq!(m.up_axis, "y");
        for e in &m.shapes {
            let shape = procedural(e.seed, &opts);
            let (v, f) = read_obj(&std::fs::read_to_string(dir.path().join(&e.name)).unwrap());
            assert_eq!(f, shape.mesh.faces());
            // The tokenizer's y-up → z-up map (x, y, z) → (x, −z, y) restores the generated mesh.
            let back: Vec<[f32; 3]> = v.iter().map(|&[x, y, z]| [x, -z + 0.0, y]).collect();
            assert_eq!(back, shape.mesh.vertices());
            // In the file the height is along +y.
            assert!(v.iter().all(|p| p[1] >= 0.0));
        }
    }

    #[test]
    fn datasets_with_different_seeds_differ() {
        let a: Vec<u64> = (0..100).map(|i| dataset_seed(0, i)).collect();
        let b: Vec<u64> = (0..100).map(|i| dataset_seed(1, i)).collect();
        assert!(a.iter().all(|s| !b.contains(s)));
    }

    #[test]
    fn invalid_options_are_reported_with_the_directory() {
        let dir = tempfile::tempdir().unwrap();
        let opts =
            ShapeOptions { families: vec![Family::Tower], min_faces: 4, max_faces: 10, ..ShapeOptions::default() };
        let err = write_dataset(dir.path(), 1, 0, &opts, false).unwrap_err();
        assert_eq!(err.path, dir.path());
        assert!(err.to_string().contains("no chosen shape family"), "{err}");
    }
}

//! A folder of meshes as training data: every readable mesh file under it (recursively), parsed,
//! validated and tokenized once — the pre-processing cache — so epochs never re-parse files.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use tssr_mesh::tokenizer::{tokenize, TokenizerOptions, UpAxis, Vocab};
use tssr_mesh::{read_mesh, Format, Mesh};

use crate::error::{ModelError, Result};

/// One cached training mesh.
#[derive(Clone, Debug)]
pub struct FolderItem {
    /// Path relative to the scanned folder, `/`-separated (what the split is decided on).
    pub name: String,
    /// The mesh in the internal z-up frame, as read (augmentation and tokenization happen per draw).
    pub mesh: Mesh,
    /// Faces after tokenization at the run's V, without augmentation.
    pub faces: usize,
}

/// What a scan found.
#[derive(Clone, Debug, Default)]
pub struct FolderScan {
    /// The usable meshes of the kept split, in sorted path order.
    pub items: Vec<FolderItem>,
    /// Files whose tokenized face count is over the limit (skipped).
    pub over_limit: usize,
    /// Files in the other part of the split (see [`Split`]).
    pub held_out: usize,
    /// Files that could not be read or are not valid meshes: `path: problem`.
    pub unreadable: Vec<String>,
}

/// Whether the file `name` (relative, `/`-separated) is in the held-out split: a stable hash of the
/// name (FNV-1a) modulo `every` is 0, so about 1 in `every` files are held out, the same ones on every
/// machine. `every = 0` holds nothing out.
pub fn is_held_out(name: &str, every: u64) -> bool {
    if every == 0 {
        return false;
    }
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes() {
        h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
    }
    h.is_multiple_of(every)
}

/// Which part of a folder's split a scan keeps (see [`is_held_out`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Split {
    /// The training part: every file but the held-out 1 in `every` (`every = 0`: all files).
    Training {
        /// About 1 in this many files is held out (0: none).
        every: u64,
    },
    /// The held-out part only (evaluation).
    HeldOut {
        /// About 1 in this many files is held out (0: none).
        every: u64,
    },
}

impl Split {
    fn keeps(self, name: &str) -> bool {
        match self {
            Split::Training { every } => !is_held_out(name, every),
            Split::HeldOut { every } => is_held_out(name, every),
        }
    }
}

/// The mesh files under `dir` (any format [`read_mesh`] reads, sub-folders included), in sorted
/// path order.
pub fn mesh_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    walk(dir, &mut files)?;
    Ok(files)
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    let entries = std::fs::read_dir(dir).map_err(|e| ModelError::Io { path: dir.display().to_string(), error: e })?;
    let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    paths.sort();
    for p in paths {
        if p.is_dir() {
            walk(&p, out)?;
        } else if Format::from_path(&p).is_ok() {
            out.push(p);
        }
    }
    Ok(())
}

/// Scan `dir` for mesh files (any format [`read_mesh`] reads), keeping those with `1..=max_faces`
/// faces after tokenization at `vocab` and in the `split`'s part.
/// Files are read in parallel; the order of [`FolderScan::items`] is the sorted path order.
pub fn scan_folder(dir: &Path, up: UpAxis, vocab: Vocab, max_faces: usize, split: Split) -> Result<FolderScan> {
    if !dir.is_dir() {
        return Err(ModelError::Input(format!("{}: not a directory", dir.display())));
    }
    let files = mesh_files(dir)?;
    let name_of = |p: &Path| {
        p.strip_prefix(dir)
            .unwrap_or(p)
            .components()
            .map(|c| c.as_os_str().to_string_lossy())
            .collect::<Vec<_>>()
            .join("/")
    };
    enum Outcome {
        Keep(FolderItem),
        HeldOut,
        OverLimit,
        Bad(String),
    }
    let outcomes: Vec<Outcome> = files
        .par_iter()
        .map(|p| {
            let name = name_of(p);
            if !split.keeps(&name) {
                return Outcome::HeldOut;
            }
            let mesh = match read_mesh(p).and_then(|m| m.validate(None).map(|_| m).map_err(|e| e.at(p))) {
                Ok(m) => m,
                Err(e) => return Outcome::Bad(e.to_string()),
            };
            let z_up = match up.mesh_to_internal(&mesh) {
                Ok(m) => m,
                Err(e) => return Outcome::Bad(format!("{}: {e}", p.display())),
            };
            let opts = TokenizerOptions { vocab, up: UpAxis::Z, normalize: true };
            match tokenize(&z_up, &opts) {
                Ok(t) if t.tokens.is_empty() => Outcome::Bad(format!("{}: no face survives quantisation", p.display())),
                Ok(t) if t.tokens.num_faces() > max_faces => Outcome::OverLimit,
                Ok(t) => Outcome::Keep(FolderItem { name, mesh: z_up, faces: t.tokens.num_faces() }),
                Err(e) => Outcome::Bad(format!("{}: {e}", p.display())),
            }
        })
        .collect();
    let mut scan = FolderScan::default();
    for o in outcomes {
        match o {
            Outcome::Keep(item) => scan.items.push(item),
            Outcome::HeldOut => scan.held_out += 1,
            Outcome::OverLimit => scan.over_limit += 1,
            Outcome::Bad(e) => scan.unreadable.push(e),
        }
    }
    Ok(scan)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_split_is_stable_and_about_one_in_every() {
        let names: Vec<String> = (0..10_000).map(|i| format!("kit/mesh_{i}.obj")).collect();
        let held = names.iter().filter(|n| is_held_out(n, 10)).count();
        assert!((800..1200).contains(&held), "{held}");
        assert!(!names.iter().any(|n| is_held_out(n, 0)));
        assert_eq!(is_held_out("a/b.obj", 10), is_held_out("a/b.obj", 10));
    }

    #[test]
    fn scan_keeps_small_meshes_and_counts_the_rest() {
        let dir = tempfile::tempdir().unwrap();
        let sub = dir.path().join("sub");
        std::fs::create_dir(&sub).unwrap();
        let small =
            tssr_mesh::shapes::procedural(1, &tssr_mesh::shapes::ShapeOptions { max_faces: 40, ..Default::default() });
        let big = tssr_mesh::shapes::procedural(
            2,
            &tssr_mesh::shapes::ShapeOptions { min_faces: 200, max_faces: 400, ..Default::default() },
        );
        tssr_mesh::write_mesh(&sub.join("small.obj"), &small.mesh).unwrap();
        tssr_mesh::write_mesh(&dir.path().join("big.obj"), &big.mesh).unwrap();
        std::fs::write(dir.path().join("broken.obj"), "v 0 0 0\nf 1 2 3\n").unwrap();
        std::fs::write(dir.path().join("notes.txt"), "not a mesh").unwrap();
        let vocab = Vocab::new(64).unwrap();
        let scan = scan_folder(dir.path(), UpAxis::Z, vocab, 100, Split::Training { every: 0 }).unwrap();
        assert_eq!(scan.items.len(), 1);
        assert_eq!(scan.items[0].name, "sub/small.obj");
        assert_eq!(scan.over_limit, 1);
        assert_eq!(scan.unreadable.len(), 1);
        assert!(scan.unreadable[0].contains("broken.obj"), "{:?}", scan.unreadable);
        // The two parts of a split are disjoint and cover the folder.
        let parts: Vec<usize> = [Split::Training { every: 2 }, Split::HeldOut { every: 2 }]
            .map(|split| scan_folder(dir.path(), UpAxis::Z, vocab, 1000, split).unwrap().items.len())
            .to_vec();
        assert_eq!(parts[0] + parts[1], 2, "{parts:?}");
        let e = scan_folder(&dir.path().join("nope"), UpAxis::Z, vocab, 100, Split::HeldOut { every: 3 })
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("nope") && e.contains("not a directory"), "{e}");
    }
}

//! The item stream and its bucketed batches.
//!
//! Item `n` of a run is fixed by `(seed, n)`: whether it comes from a folder (a deterministic
//! interleave at the folder share), which shape or file (a seeded shape; a file at its place in a
//! seeded per-epoch permutation), its augmentation and its point cloud. Items are grouped into pools
//! of `batch × pool_batches`; a pool is sorted by face count and cut into batches (so a batch pads
//! little), and the batches of a pool are taken in a seeded order.

use std::path::PathBuf;

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use tssr_mesh::pointcloud::sample_points;
use tssr_mesh::shapes::{try_procedural, Family, ShapeOptions, Yaw};
use tssr_mesh::tokenizer::{tokenize, TokenSeq, TokenizerOptions, UpAxis, Vocab};
use tssr_mesh::{Mesh, PointCloud};

use super::augment::{augment, Augmentation};
use super::folder::{scan_folder, FolderItem, FolderScan, Split};
use super::{derive, HELD_OUT_SEED_BASE};
use crate::error::{ModelError, Result};

// Stream tags for `derive`.
const TAG_SHAPE: u64 = 1;
const TAG_AUGMENT: u64 = 2;
const TAG_POINTS: u64 = 3;
const TAG_EPOCH: u64 = 4;
const TAG_POOL: u64 = 5;

/// Where items come from.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// The procedural generator (endless, seeded).
    Procedural,
    /// Every mesh file under a folder, recursively.
    Folder(PathBuf),
}

impl Source {
    /// Parse `procedural|DIR[,DIR…]` (any mix, comma-separated).
    pub fn parse_list(spec: &str) -> Result<Vec<Source>> {
        let sources: Vec<Source> = spec
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| if s == "procedural" { Source::Procedural } else { Source::Folder(PathBuf::from(s)) })
            .collect();
        if sources.is_empty() {
            return Err(ModelError::Input(format!("no data source in {spec:?} (expected procedural and/or folders)")));
        }
        Ok(sources)
    }
}

/// Face-count curriculum: the limit grows linearly from `start_faces` to the run's `max_faces` over
/// the first `steps` steps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Curriculum {
    /// The face limit at step 0.
    pub start_faces: usize,
    /// Steps over which the limit grows to `max_faces`.
    pub steps: u64,
}

/// Everything that decides the stream (stored with a run, so a resume rebuilds the same stream).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataOptions {
    /// Where items come from (procedural shapes and/or folders).
    pub sources: Vec<Source>,
    /// Up axis of the folder meshes (procedural shapes are built z up).
    pub up: UpAxis,
    /// Procedural families to draw from (empty: all).
    pub families: Vec<Family>,
    /// The fewest faces of a procedural shape (and the curriculum's lowest limit).
    pub min_faces: usize,
    /// The most faces an item may have (after tokenization).
    pub max_faces: usize,
    /// An optional face-count curriculum (`None`: `max_faces` from the start).
    pub curriculum: Option<Curriculum>,
    /// Share of items taken from folders when procedural shapes are mixed in.
    pub folder_share: f64,
    /// What augmentation may do to each item.
    pub augmentation: Augmentation,
    /// About 1 in this many folder files is held out of training (see `is_held_out`); 0: none.
    pub holdout_every: u64,
    /// Items per batch.
    pub batch: usize,
    /// Batches per bucketing pool.
    pub pool_batches: usize,
}

impl Default for DataOptions {
    fn default() -> Self {
        DataOptions {
            sources: vec![Source::Procedural],
            up: UpAxis::Y,
            families: Vec::new(),
            min_faces: 12,
            max_faces: 100,
            curriculum: None,
            folder_share: 0.25,
            augmentation: Augmentation::default(),
            holdout_every: 10,
            batch: 4,
            pool_batches: 8,
        }
    }
}

/// One training item.
#[derive(Clone, Debug)]
pub struct Item {
    /// The GT token sequence.
    pub tokens: TokenSeq,
    /// `points` samples of the augmented surface in the tokenizer's unit frame, with normals.
    pub cloud: PointCloud,
    /// `shape:<family>:<seed>` or `file:<name>`.
    pub origin: String,
}

/// The data stream of a run.
pub struct Dataset {
    opts: DataOptions,
    seed: u64,
    vocab: Vocab,
    points: usize,
    folder: Vec<FolderItem>,
    procedural: bool,
    pool: Option<(u64, Vec<Vec<Item>>)>,
}

impl Dataset {
    /// Build the stream: scans the folders once (the cache) and checks that the options can produce
    /// items. Returns the scans, for the log.
    pub fn new(
        opts: DataOptions,
        seed: u64,
        vocab: Vocab,
        points: usize,
    ) -> Result<(Dataset, Vec<(PathBuf, FolderScan)>)> {
        if opts.batch == 0 || opts.pool_batches == 0 {
            return Err(ModelError::Input("batch and pool_batches must be at least 1".into()));
        }
        if !(0.0..=1.0).contains(&opts.folder_share) {
            return Err(ModelError::Input(format!("folder share {} is not in [0, 1]", opts.folder_share)));
        }
        let mut folder = Vec::new();
        let mut scans = Vec::new();
        let mut procedural = false;
        for s in &opts.sources {
            match s {
                Source::Procedural => procedural = true,
                Source::Folder(dir) => {
                    let scan = scan_folder(
                        dir,
                        opts.up,
                        vocab,
                        opts.max_faces,
                        Split::Training { every: opts.holdout_every },
                    )?;
                    folder.extend(scan.items.iter().cloned());
                    scans.push((dir.clone(), scan));
                }
            }
        }
        if !procedural && folder.is_empty() {
            return Err(ModelError::Input(format!(
                "the data folders hold no usable mesh with at most {} faces",
                opts.max_faces
            )));
        }
        let ds = Dataset { opts, seed, vocab, points, folder, procedural, pool: None };
        if procedural {
            ds.shape_options(ds.face_limit(0)).validate()?;
        }
        Ok((ds, scans))
    }

    /// The options the stream was built from.
    pub fn options(&self) -> &DataOptions {
        &self.opts
    }

    /// Folder meshes in the stream.
    pub fn folder_items(&self) -> usize {
        self.folder.len()
    }

    /// The face limit at `step` (the curriculum, if any).
    pub fn face_limit(&self, step: u64) -> usize {
        let max = self.opts.max_faces;
        match self.opts.curriculum {
            Some(c) if step < c.steps && c.start_faces < max => {
                let lo = c.start_faces.max(self.opts.min_faces);
                lo + ((max - lo) as f64 * step as f64 / c.steps as f64) as usize
            }
            _ => max,
        }
    }

    fn shape_options(&self, limit: usize) -> ShapeOptions {
        ShapeOptions {
            families: self.opts.families.clone(),
            max_faces: limit,
            min_faces: self.opts.min_faces.min(limit),
            yaw: Yaw::None, // the augmentation turns every item alike
        }
    }

    fn folder_share(&self) -> f64 {
        match (self.procedural, self.folder.is_empty()) {
            (_, true) => 0.0,
            (false, false) => 1.0,
            (true, false) => self.opts.folder_share,
        }
    }

    /// The folder slot of item `n`, if it is a folder item: the running count of folder items.
    fn folder_slot(&self, n: u64) -> Option<u64> {
        let r = self.folder_share();
        let before = (n as f64 * r).floor() as u64;
        (((n + 1) as f64 * r).floor() as u64 > before).then_some(before)
    }

    fn folder_item(&self, slot: u64) -> &FolderItem {
        let len = self.folder.len() as u64;
        let (epoch, pos) = (slot / len, slot % len);
        let mut perm: Vec<u32> = (0..len as u32).collect();
        perm.shuffle(&mut ChaCha8Rng::seed_from_u64(derive(self.seed, TAG_EPOCH, epoch)));
        &self.folder[perm[pos as usize] as usize]
    }

    /// Item `n` of the stream with at most `limit` faces.
    pub fn item(&self, n: u64, limit: usize) -> Result<Item> {
        let from_folder = self.folder_slot(n).map(|slot| self.folder_item(slot)).filter(|f| f.faces <= limit);
        match from_folder {
            Some(f) => self.finish(f.mesh.clone(), format!("file:{}", f.name), n, limit),
            None => self.shape_item(derive(self.seed, TAG_SHAPE, n) % HELD_OUT_SEED_BASE, n, limit),
        }
    }

    /// The procedural shape of `shape_seed` as an item (augmented with the draws of stream index `n`),
    /// at the full face limit: e.g. a held-out shape of [`super::validation_seed`].
    pub fn shape_item(&self, shape_seed: u64, n: u64, limit: usize) -> Result<Item> {
        let s = try_procedural(shape_seed, &self.shape_options(limit))?;
        self.finish(s.mesh, format!("shape:{}:{shape_seed}", s.family.name()), n, limit)
    }

    /// Augment, tokenize and sample the point cloud of one item.
    fn finish(&self, mesh: Mesh, origin: String, n: u64, limit: usize) -> Result<Item> {
        let mut rng = ChaCha8Rng::seed_from_u64(derive(self.seed, TAG_AUGMENT, n));
        let augmented = augment(&mesh, &self.opts.augmentation, &mut rng)?;
        let opts = TokenizerOptions { vocab: self.vocab, up: UpAxis::Z, normalize: true };
        // Augmentation can, rarely, merge a sliver away or (never for quarter turns) change the count;
        // an augmented item that breaks the limits falls back to the mesh as it is.
        let usable =
            |m: &Mesh| tokenize(m, &opts).ok().filter(|t| !t.tokens.is_empty() && t.tokens.num_faces() <= limit);
        let (surface, t) = match usable(&augmented) {
            Some(t) => (augmented, t),
            None => match usable(&mesh) {
                Some(t) => (mesh, t),
                None => {
                    return Err(ModelError::Input(format!(
                        "{origin}: no usable tokenization at V = {}",
                        self.vocab.bins()
                    )))
                }
            },
        };
        let unit = t.frame.mesh_to_unit(&surface)?;
        let cloud = sample_points(&unit, self.points, derive(self.seed, TAG_POINTS, n))?;
        Ok(Item { tokens: t.tokens, cloud, origin })
    }

    fn build_pool(&self, p: u64) -> Result<Vec<Vec<Item>>> {
        let (b, k) = (self.opts.batch as u64, self.opts.pool_batches as u64);
        let limit = self.face_limit(p * k);
        let mut items: Vec<(u64, Item)> = (p * b * k..(p + 1) * b * k)
            .into_par_iter()
            .map(|n| Ok((n, self.item(n, limit)?)))
            .collect::<Result<_>>()?;
        items.sort_by_key(|(n, it)| (it.tokens.num_faces(), *n));
        let mut batches: Vec<Vec<Item>> = Vec::with_capacity(k as usize);
        let mut it = items.into_iter().map(|(_, item)| item);
        for _ in 0..k {
            batches.push(it.by_ref().take(b as usize).collect());
        }
        batches.shuffle(&mut ChaCha8Rng::seed_from_u64(derive(self.seed, TAG_POOL, p)));
        Ok(batches)
    }

    /// The batch of training step `step` (0-based).
    pub fn batch(&mut self, step: u64) -> Result<&[Item]> {
        let k = self.opts.pool_batches as u64;
        let p = step / k;
        if self.pool.as_ref().map(|(q, _)| *q) != Some(p) {
            self.pool = Some((p, self.build_pool(p)?));
        }
        let (_, batches) = self.pool.as_ref().expect("pool just built");
        Ok(&batches[(step % k) as usize])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ds(opts: DataOptions) -> Dataset {
        Dataset::new(opts, 7, Vocab::new(64).unwrap(), 256).unwrap().0
    }

    #[test]
    fn batches_are_a_function_of_seed_and_step() {
        let opts = DataOptions { max_faces: 60, ..Default::default() };
        let (mut a, mut b) = (ds(opts.clone()), ds(opts));
        // Out of order and across pools: the same batches.
        let steps = [0u64, 9, 3, 17, 3, 0];
        for &s in &steps {
            let x: Vec<Vec<u32>> = a.batch(s).unwrap().iter().map(|i| i.tokens.as_slice().to_vec()).collect();
            let y: Vec<Vec<u32>> = b.batch(s).unwrap().iter().map(|i| i.tokens.as_slice().to_vec()).collect();
            assert_eq!(x, y, "step {s}");
            assert_eq!(x.len(), 4);
        }
        let first = a.batch(0).unwrap()[0].tokens.clone();
        assert_ne!(first.as_slice(), a.batch(1).unwrap()[0].tokens.as_slice());
    }

    #[test]
    fn items_respect_the_face_limit_and_buckets_are_sorted_within_a_pool() {
        let mut d = ds(DataOptions { max_faces: 80, ..Default::default() });
        let mut spans = Vec::new();
        for s in 0..8 {
            let faces: Vec<usize> = d.batch(s).unwrap().iter().map(|i| i.tokens.num_faces()).collect();
            assert!(faces.iter().all(|&f| (1..=80).contains(&f)), "{faces:?}");
            spans.push((*faces.iter().min().unwrap(), *faces.iter().max().unwrap()));
        }
        spans.sort();
        // The 8 batches of one pool tile the sorted face counts: no two overlap except at the edges.
        for w in spans.windows(2) {
            assert!(w[0].1 <= w[1].0, "{spans:?}");
        }
    }

    #[test]
    fn the_curriculum_grows_the_limit() {
        let d = ds(DataOptions {
            max_faces: 100,
            curriculum: Some(Curriculum { start_faces: 30, steps: 100 }),
            ..Default::default()
        });
        assert_eq!(d.face_limit(0), 30);
        assert_eq!(d.face_limit(50), 65);
        assert_eq!(d.face_limit(100), 100);
        assert_eq!(d.face_limit(10_000), 100);
    }

    #[test]
    fn folder_items_are_interleaved_at_their_share_and_cycle_through_every_file() {
        let dir = tempfile::tempdir().unwrap();
        for s in 0..5u64 {
            let m = tssr_mesh::shapes::procedural(s, &ShapeOptions { max_faces: 40, ..Default::default() }).mesh;
            tssr_mesh::write_mesh(&dir.path().join(format!("m{s}.obj")), &m).unwrap();
        }
        let opts = DataOptions {
            sources: vec![Source::Procedural, Source::Folder(dir.path().to_path_buf())],
            up: UpAxis::Z,
            holdout_every: 0,
            folder_share: 0.5,
            max_faces: 60,
            ..Default::default()
        };
        let d = ds(opts);
        let origins: Vec<String> = (0..20).map(|n| d.item(n, 60).unwrap().origin).collect();
        let files: Vec<&String> = origins.iter().filter(|o| o.starts_with("file:")).collect();
        assert_eq!(files.len(), 10, "{origins:?}");
        // The first epoch (5 folder slots) visits each file once.
        let mut first: Vec<&String> = files[..5].to_vec();
        first.sort();
        first.dedup();
        assert_eq!(first.len(), 5, "{files:?}");
        assert!(Source::parse_list(" , ").is_err());
        assert_eq!(Source::parse_list("procedural").unwrap(), vec![Source::Procedural]);
    }
}

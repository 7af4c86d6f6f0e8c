//! Training data (method.md §4, issue 4): an endless, seeded stream of items — a GT token sequence
//! and the point cloud it is conditioned on — drawn from the procedural generator, from folders of
//! meshes, or from both mixed; augmented (yaw, per-axis scale, a fresh point cloud every time an item
//! comes round) and bucketed by face count into batches.
//!
//! Every batch is a pure function of `(seed, step)`: a resumed run sees exactly the batches the
//! uninterrupted run would have seen, with no data-loader state to save.

mod augment;
mod folder;
mod stream;

pub use augment::{augment, Augmentation};
pub use folder::{is_held_out, mesh_files, scan_folder, FolderItem, FolderScan, Split};
pub use stream::{Curriculum, DataOptions, Dataset, Item, Source};

/// SplitMix64: a well-mixed 64-bit hash of `x`, the seed derivation used throughout the data stream.
#[inline]
pub fn mix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// A seed for `what` (a stream tag) at index `n` of the run seeded with `seed`.
#[inline]
pub fn derive(seed: u64, what: u64, n: u64) -> u64 {
    mix(mix(seed ^ mix(what)) ^ n)
}

/// Stream tags of [`derive`] outside the data stream: the training noise of a step, the initial
/// weights, the validation items and their masks.
pub const TAG_NOISE: u64 = 6;
/// See [`TAG_NOISE`].
pub const TAG_INIT: u64 = 7;
/// See [`TAG_NOISE`].
pub const TAG_VALIDATION: u64 = 8;

/// `items` with each one's point cloud replaced by the next one's (the last takes the first's): the
/// input of the quality issue's "is the point cloud used?" diagnostic (`tssr validate`), on which a
/// model that reads its input scores worse and one that ignores it scores the same. Fewer than two
/// items come back as they are.
pub fn with_clouds_shifted(items: &[Item]) -> Vec<Item> {
    let n = items.len();
    (0..n)
        .map(|i| Item {
            tokens: items[i].tokens.clone(),
            cloud: items[(i + 1) % n].cloud.clone(),
            origin: items[i].origin.clone(),
        })
        .collect()
}

/// Seeds of procedural *training* shapes are below this; evaluation uses seeds at or above it, so
/// held-out shapes are never trained on.
pub const HELD_OUT_SEED_BASE: u64 = 1 << 40;

/// Seed of held-out *test* shape `i` (reported metrics, the demo).
pub fn test_seed(i: u64) -> u64 {
    HELD_OUT_SEED_BASE + i
}

/// Validation shape `i` is test shape `VALIDATION_OFFSET + i`: disjoint from the test shapes below it.
pub const VALIDATION_OFFSET: u64 = 1 << 30;

/// Seed of held-out *validation* shape `i` (validation loss, sampler tuning).
pub fn validation_seed(i: u64) -> u64 {
    test_seed(VALIDATION_OFFSET + i)
}

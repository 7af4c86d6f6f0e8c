//! Helpers shared by the unit tests.

use candle_core::Device;
pub(crate) use tssr_kernels::testing::max_abs_diff;
use tssr_mesh::pointcloud::sample_points;
use tssr_mesh::shapes::{procedural, ShapeOptions};
use tssr_mesh::tokenizer::{tokenize, TokenizerOptions, UpAxis, Vocab};

use crate::config::Config;
use crate::train::batch::Batch;

/// A batch of two procedural shapes (seeds `first`, `first + 1`) of at most `max_faces` faces, with
/// point clouds of the config's size.
pub(crate) fn shape_batch(cfg: &Config, first: u64, max_faces: usize) -> Batch {
    let vocab = Vocab::new(cfg.bins).unwrap();
    let opts = ShapeOptions { max_faces, ..Default::default() };
    let shapes: Vec<_> = (first..first + 2).map(|s| procedural(s, &opts).mesh).collect();
    let toks: Vec<_> = shapes
        .iter()
        .map(|m| tokenize(m, &TokenizerOptions { vocab, up: UpAxis::Z, normalize: true }).unwrap().tokens)
        .collect();
    let clouds: Vec<_> = shapes.iter().map(|m| sample_points(m, cfg.points, 0).unwrap()).collect();
    let items: Vec<_> = toks.iter().zip(&clouds).collect();
    Batch::new(&items, vocab, &Device::Cpu).unwrap()
}

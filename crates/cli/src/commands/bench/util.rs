//! What the benchmarks share: the median timer, peak memory, the bench mesh, batch and step inputs.

use std::time::Instant;

use anyhow::Result;
use candle_core::{Device, Tensor};
use tssr_mesh::pointcloud::sample_points;
use tssr_mesh::tokenizer::{tokenize, TokenSeq, TokenizerOptions, UpAxis, Vocab, TOKENS_PER_FACE};
use tssr_mesh::Mesh;
use tssr_model::nn::context::Task;
use tssr_model::train::batch::Batch;
use tssr_model::tssr::network::{LevelInputs, TssrNet};

/// Median wall time of `f` over `n` runs (at least one), in seconds; the first error stops it.
pub fn median_s(n: usize, mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    let t: Vec<f64> = (0..n.max(1))
        .map(|_| {
            let s = Instant::now();
            f().map(|()| s.elapsed().as_secs_f64())
        })
        .collect::<Result<_>>()?;
    Ok(middle(t))
}

/// The middle value of `v` (the upper one of the two for an even count; 0 for none): the median the
/// benches report.
pub fn middle(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// A UV sphere with `rings × segs` quads (≈ 2·rings·segs faces), radially perturbed by `bump`.
pub fn dense_sphere(rings: u32, segs: u32, bump: f32) -> Mesh {
    let mut v = vec![[0.0, 0.0, 1.0]];
    for r in 1..rings {
        let th = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..segs {
            let ph = std::f32::consts::TAU * s as f32 / segs as f32;
            let rad = 1.0 + bump * (3.0 * th).sin() * (5.0 * ph).cos();
            v.push([rad * th.sin() * ph.cos(), rad * th.sin() * ph.sin(), rad * th.cos()]);
        }
    }
    v.push([0.0, 0.0, -1.0]);
    let at = |r: u32, s: u32| 1 + (r - 1) * segs + s % segs;
    let south = v.len() as u32 - 1;
    let mut f = Vec::new();
    for s in 0..segs {
        f.push([0, at(1, s), at(1, s + 1)]);
        f.push([south, at(rings - 1, s + 1), at(rings - 1, s)]);
    }
    for r in 1..rings - 1 {
        for s in 0..segs {
            f.push([at(r, s), at(r + 1, s), at(r + 1, s + 1)]);
            f.push([at(r, s), at(r + 1, s + 1), at(r, s + 1)]);
        }
    }
    Mesh::new(v, f).expect("finite sphere")
}

/// Peak resident memory of this process (Linux `VmHWM`), in MiB.
pub fn peak_rss_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// `batch` items of exactly `faces` faces (prefixes of a dense sphere's token sequence) with points.
pub fn make_batch(cfg: &tssr_model::Config, faces: usize, batch: usize, device: &Device) -> Result<Batch> {
    let vocab = Vocab::new(cfg.bins)?;
    let rings = ((faces as f64 / 4.0).sqrt().ceil() as u32 + 2).max(4);
    let mesh = dense_sphere(rings, 2 * rings, 0.05);
    let t = tokenize(&mesh, &TokenizerOptions { vocab, up: UpAxis::Z, normalize: true })?;
    anyhow::ensure!(t.tokens.num_faces() >= faces, "bench mesh too small for {faces} faces");
    let seq = TokenSeq::new(t.tokens.as_slice()[..TOKENS_PER_FACE * faces].to_vec())?;
    let cloud = sample_points(&mesh, cfg.points, 0)?;
    let items: Vec<(&TokenSeq, &tssr_mesh::PointCloud)> = (0..batch).map(|_| (&seq, &cloud)).collect();
    Ok(Batch::new(&items, vocab, device)?)
}

/// A sampling step's shared inputs for `batch` at t = ½: every other token masked, the level inputs
/// and the point latents (computed once, used by the sculptor and the refiner pass).
pub struct StepInputs {
    /// t = ½ for each item.
    pub t: Tensor,
    /// The masked tokens `[B, S]`.
    pub masked: Tensor,
    /// Level masks and rotary tables.
    pub levels: LevelInputs,
    /// The point latents.
    pub latents: Tensor,
}

impl StepInputs {
    pub fn new(net: &TssrNet, batch: &Batch) -> Result<StepInputs> {
        let dev = net.device().clone();
        let (b, s) = (batch.b, batch.s);
        let mask = net.config().bins;
        let x: Vec<u32> = batch.x1.iter().enumerate().map(|(i, &t)| if i % 2 == 0 { mask } else { t }).collect();
        Ok(StepInputs {
            t: Tensor::full(0.5f32, b, &dev)?,
            masked: Tensor::from_vec(x, (b, s), &dev)?,
            levels: LevelInputs::new(net.config(), s, batch.valid_mask(&dev)?.as_ref(), &dev)?,
            latents: net.context.encoder.forward(&batch.points)?,
        })
    }

    /// The sculptor's logits `[B, S, V]` on the masked tokens.
    pub fn sculptor(&self, net: &TssrNet) -> Result<Tensor> {
        let ctx = net.context_tokens(&self.latents, &self.t, Task::Sculptor)?;
        Ok(net.forward(&self.masked, &self.levels, &ctx, false)?.logits)
    }
}

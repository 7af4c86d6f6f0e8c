//! The AdamW update in place (method.md §4.7): one pass per state tensor over contiguous memory,
//! instead of the fourteen candle ops (each allocating its result) of the composite. Same arithmetic,
//! in the same order and precision, as the composite in `diffusion::optim`, so the two agree bit
//! for bit.

use candle_core::{CpuStorage, InplaceOp2, InplaceOp3, Layout, Tensor};
use rayon::prelude::*;

use super::{contiguous_f32 as slice, fused_applies};

const CHUNK: usize = 1 << 14;

/// The constants of one AdamW step, as the composite's f32 affine ops see them.
#[derive(Clone, Copy, Debug)]
pub struct AdamWStep {
    /// Gradient scale from global-norm clipping.
    pub clip: f64,
    /// β₁, the first moment's decay.
    pub beta1: f64,
    /// β₂, the second moment's decay.
    pub beta2: f64,
    /// Bias correction 1 − β₁ᵗ.
    pub bias1: f64,
    /// Bias correction 1 − β₂ᵗ.
    pub bias2: f64,
    /// ε in the denominator.
    pub eps: f64,
    /// The step's learning rate.
    pub lr: f64,
    /// Decoupled weight decay.
    pub weight_decay: f64,
}

/// Whether [`update`] applies: every tensor f32, contiguous, on the CPU.
pub fn applies(tensors: &[&Tensor]) -> bool {
    tensors.iter().all(|t| fused_applies(t))
}

/// m ← β₁·m + (1 − β₁)·c·g, v ← β₂·v + (1 − β₂)·(c·g)², θ ← θ·(1 − lr·λ) − lr·m̂ / (√v̂ + ε), in
/// place, where m̂ = m / (1 − β₁ᵗ), v̂ = v / (1 − β₂ᵗ). Needs [`applies`].
pub fn update(theta: &Tensor, m: &Tensor, v: &Tensor, g: &Tensor, s: AdamWStep) -> candle_core::Result<()> {
    m.inplace_op2(g, &Moment { decay: s.beta1, clip: s.clip, square: false })?;
    v.inplace_op2(g, &Moment { decay: s.beta2, clip: s.clip, square: true })?;
    theta.inplace_op3(m, v, &Param(s))
}

/// Σ g² in f64 (the squared norm for clipping), or `None` where [`applies`] does not hold.
pub fn squared_norm(g: &Tensor) -> candle_core::Result<Option<f64>> {
    if !applies(&[g]) {
        return Ok(None);
    }
    let (storage, layout) = g.storage_and_layout();
    let candle_core::Storage::Cpu(cpu) = &*storage else { return Ok(None) };
    let values = slice(cpu, layout)?;
    Ok(Some(values.par_chunks(CHUNK).map(|c| c.iter().map(|&x| x as f64 * x as f64).sum::<f64>()).sum()))
}

fn slice_mut<'a>(s: &'a mut CpuStorage, l: &Layout) -> candle_core::Result<&'a mut [f32]> {
    let Some((a, b)) = l.contiguous_offsets() else { candle_core::bail!("adamw: state must be contiguous") };
    match s {
        CpuStorage::F32(data) => Ok(&mut data[a..b]),
        _ => candle_core::bail!("adamw: state must be f32"),
    }
}

/// A first (`square: false`) or second moment update from the gradient.
struct Moment {
    decay: f64,
    clip: f64,
    square: bool,
}

impl InplaceOp2 for Moment {
    fn name(&self) -> &'static str {
        "tssr-adamw-moment"
    }

    fn cpu_fwd(&self, s1: &mut CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> candle_core::Result<()> {
        let (m, g) = (slice_mut(s1, l1)?, slice(s2, l2)?);
        if m.len() != g.len() {
            candle_core::bail!("adamw: moment of {} values, gradient of {}", m.len(), g.len());
        }
        let (decay, rest, clip) = (self.decay as f32, (1.0 - self.decay) as f32, self.clip as f32);
        let square = self.square;
        m.par_chunks_mut(CHUNK).zip(g.par_chunks(CHUNK)).for_each(|(mc, gc)| {
            for (m, &g) in mc.iter_mut().zip(gc) {
                let g = g * clip;
                let g = if square { g * g } else { g };
                *m = *m * decay + g * rest;
            }
        });
        Ok(())
    }
}

/// The parameter update from the new moments.
struct Param(AdamWStep);

impl InplaceOp3 for Param {
    fn name(&self) -> &'static str {
        "tssr-adamw-param"
    }

    fn cpu_fwd(
        &self,
        s1: &mut CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<()> {
        let (theta, m, v) = (slice_mut(s1, l1)?, slice(s2, l2)?, slice(s3, l3)?);
        if theta.len() != m.len() || theta.len() != v.len() {
            candle_core::bail!("adamw: parameter and moments differ in size");
        }
        let s = self.0;
        let (inv_b1, inv_b2, eps) = ((1.0 / s.bias1) as f32, (1.0 / s.bias2) as f32, s.eps as f32);
        let (keep, lr) = ((1.0 - s.lr * s.weight_decay) as f32, s.lr as f32);
        theta.par_chunks_mut(CHUNK).enumerate().for_each(|(c, tc)| {
            let r = c * CHUNK..c * CHUNK + tc.len();
            for ((t, &m), &v) in tc.iter_mut().zip(&m[r.clone()]).zip(&v[r]) {
                let update = (m * inv_b1) / ((v * inv_b2).sqrt() + eps);
                *t = *t * keep - update * lr;
            }
        });
        Ok(())
    }
}

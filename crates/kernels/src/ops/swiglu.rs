//! The SwiGLU gate, fused: y = silu(g) ⊙ u = g·σ(g)·u, with
//! dg = dy·u·σ(g)·(1 + g·(1 − σ(g))) and du = dy·g·σ(g), both written by one backward pass.

use std::mem::MaybeUninit;

use candle_core::{CpuStorage, CustomOp2, Layout, Shape, Tensor};
use rayon::prelude::*;

use super::{contiguous_f32, fused_applies, uninit_f32};
use crate::simd::{exp, simd_dispatch, MulAdd};

const CHUNK: usize = 1 << 15;

/// σ(x) = 1 / (1 + e⁻ˣ), with the vectorising `exp` (finite for every finite x).
#[inline(always)]
fn sigmoid<F: MulAdd>(x: f32) -> f32 {
    1.0 / (1.0 + exp::<F>(-x))
}

simd_dispatch! {
    /// `y = g·σ(g)·u` over one chunk.
    fn forward_chunk<F>(g: &[f32], u: &[f32], y: &mut [MaybeUninit<f32>]) {
        for ((o, &gv), &uv) in y.iter_mut().zip(g).zip(u) {
            o.write(gv * sigmoid::<F>(gv) * uv);
        }
    }
}

simd_dispatch! {
    /// Both gradients over one chunk, σ(g) computed once: `dg = dy·u·σ·(1 + g·(1 − σ))`,
    /// `du = dy·g·σ`.
    fn backward_chunk<F>(g: &[f32], u: &[f32], dy: &[f32], dg: &mut [MaybeUninit<f32>], du: &mut [MaybeUninit<f32>]) {
        for ((((a, b), &gv), &uv), &dv) in dg.iter_mut().zip(du.iter_mut()).zip(g).zip(u).zip(dy) {
            let s = sigmoid::<F>(gv);
            a.write(dv * uv * s * (1.0 + gv * (1.0 - s)));
            b.write(dv * gv * s);
        }
    }
}

struct SwiGluOp;

impl CustomOp2 for SwiGluOp {
    fn name(&self) -> &'static str {
        "tssr-swiglu"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (g, u) = (contiguous_f32(s1, l1)?, contiguous_f32(s2, l2)?);
        if g.len() != u.len() {
            candle_core::bail!("swiglu: gate and up differ in size");
        }
        let y = uninit_f32(g.len(), CHUNK, |start, yc| {
            let end = start + yc.len();
            forward_chunk(&g[start..end], &u[start..end], yc)
        });
        Ok((CpuStorage::F32(y), l1.shape().clone()))
    }

    fn bwd(
        &self,
        g: &Tensor,
        u: &Tensor,
        _res: &Tensor,
        dy: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let dy = dy.contiguous()?;
        // One pass writes `[dg, du]` into one buffer; the two halves are contiguous views of it.
        let both = g.apply_op3_no_bwd(u, &dy, &SwiGluBwd)?;
        let n = g.elem_count();
        let dg = both.narrow(0, 0, n)?.reshape(g.shape())?;
        let du = both.narrow(0, n, n)?.reshape(g.shape())?;
        Ok((Some(dg), Some(du)))
    }
}

/// The backward pass: `[2·n]` values, `dg` then `du`.
struct SwiGluBwd;

impl candle_core::CustomOp3 for SwiGluBwd {
    fn name(&self) -> &'static str {
        "tssr-swiglu-bwd"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (g, u, dy) = (contiguous_f32(s1, l1)?, contiguous_f32(s2, l2)?, contiguous_f32(s3, l3)?);
        let n = g.len();
        if u.len() != n || dy.len() != n {
            candle_core::bail!("swiglu backward: gate, up and gradient differ in size");
        }
        let mut out = Vec::with_capacity(2 * n);
        let (dg, du) = out.spare_capacity_mut()[..2 * n].split_at_mut(n);
        dg.par_chunks_mut(CHUNK).zip(du.par_chunks_mut(CHUNK)).enumerate().for_each(|(c, (a, b))| {
            let (start, end) = (c * CHUNK, c * CHUNK + a.len());
            backward_chunk(&g[start..end], &u[start..end], &dy[start..end], a, b)
        });
        // SAFETY: every chunk of both halves was written above; f32 has no drop glue.
        unsafe { out.set_len(2 * n) };
        Ok((CpuStorage::F32(out), Shape::from(2 * n)))
    }
}

/// silu(g) ⊙ u: fused on the CPU for contiguous f32 of equal shapes, candle ops elsewhere.
pub fn swiglu(g: &Tensor, u: &Tensor) -> candle_core::Result<Tensor> {
    if fused_applies(g) && fused_applies(u) && g.dims() == u.dims() {
        return g.apply_op2(u, SwiGluOp);
    }
    swiglu_composite(g, u)
}

/// The composite of candle ops (the oracle).
pub fn swiglu_composite(g: &Tensor, u: &Tensor) -> candle_core::Result<Tensor> {
    candle_nn::ops::silu(g)? * u
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn fused_matches_composite_forward_and_gradients() {
        let dev = Device::Cpu;
        let g = Tensor::randn(0f32, 2.0, (4, 70_000), &dev).unwrap();
        let u = Tensor::randn(0f32, 1.0, (4, 70_000), &dev).unwrap();
        crate::testing::assert_op2_matches(&g, &u, swiglu, swiglu_composite, 1e-4);
    }
}

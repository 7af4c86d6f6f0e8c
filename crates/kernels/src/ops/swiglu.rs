//! The SwiGLU gate, fused: y = silu(g) ⊙ u = g·σ(g)·u, with
//! dg = dy·u·σ(g)·(1 + g·(1 − σ(g))) and du = dy·g·σ(g).

use candle_core::{CpuStorage, CustomOp2, Layout, Shape, Tensor};

use super::{contiguous_f32, fused_applies, uninit_f32};

const CHUNK: usize = 1 << 15;

#[inline]
fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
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
            for ((o, &gv), &uv) in yc.iter_mut().zip(&g[start..]).zip(&u[start..]) {
                o.write(gv * sigmoid(gv) * uv);
            }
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
        let dg = g.apply_op3_no_bwd(u, &dy, &SwiGluBwd { wrt_gate: true })?;
        let du = g.apply_op3_no_bwd(u, &dy, &SwiGluBwd { wrt_gate: false })?;
        Ok((Some(dg), Some(du)))
    }
}

struct SwiGluBwd {
    wrt_gate: bool,
}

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
        if u.len() != g.len() || dy.len() != g.len() {
            candle_core::bail!("swiglu backward: gate, up and gradient differ in size");
        }
        let gate = self.wrt_gate;
        let out = uninit_f32(g.len(), CHUNK, |start, oc| {
            for (((o, &gv), &uv), &dv) in oc.iter_mut().zip(&g[start..]).zip(&u[start..]).zip(&dy[start..]) {
                let s = sigmoid(gv);
                o.write(if gate { dv * uv * s * (1.0 + gv * (1.0 - s)) } else { dv * gv * s });
            }
        });
        Ok((CpuStorage::F32(out), l1.shape().clone()))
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

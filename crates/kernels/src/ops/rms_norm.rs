//! RMSNorm y = x · r · g with r = 1/√(mean(x²) + ε), fused forward and backward:
//! dx = r·(g⊙dy) − x·r³/D · Σⱼ gⱼ dyⱼ xⱼ,  dg = Σ_rows dy ⊙ x · r.

use candle_core::{CpuStorage, CustomOp2, Layout, Shape, Tensor, D};

use super::{contiguous_f32 as slice, fused_applies, par_block_sums, row_chunk, uninit_f32};

struct RmsNormOp {
    eps: f32,
}

impl CustomOp2 for RmsNormOp {
    fn name(&self) -> &'static str {
        "tssr-rms-norm"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (x, g) = (slice(s1, l1)?, slice(s2, l2)?);
        let d = g.len();
        let chunk = row_chunk("rms_norm", x.len(), d)?;
        let y = uninit_f32(x.len(), chunk, |start, yc| {
            for (yr, xr) in yc.chunks_exact_mut(d).zip(x[start..].chunks_exact(d)) {
                let ms = xr.iter().map(|v| v * v).sum::<f32>() / d as f32;
                let r = 1.0 / (ms + self.eps).sqrt();
                for ((o, &v), &w) in yr.iter_mut().zip(xr).zip(g) {
                    o.write(v * r * w);
                }
            }
        });
        Ok((CpuStorage::F32(y), l1.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        g: &Tensor,
        _res: &Tensor,
        dy: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let dy = dy.contiguous()?;
        let dx = x.apply_op3_no_bwd(g, &dy, &RmsNormBwd { eps: self.eps, wrt: Wrt::Input })?;
        let dg = x.apply_op3_no_bwd(g, &dy, &RmsNormBwd { eps: self.eps, wrt: Wrt::Gain })?;
        Ok((Some(dx), Some(dg)))
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Wrt {
    /// dx = r·(g⊙dy) − x·r³/D · Σⱼ gⱼ dyⱼ xⱼ, shaped like x.
    Input,
    /// dg = Σ_rows dy ⊙ x · r, shaped like g.
    Gain,
}

/// The backward kernels (x, g, dy) → dx or dg; each recomputes r (one pass over a row).
struct RmsNormBwd {
    eps: f32,
    wrt: Wrt,
}

impl candle_core::CustomOp3 for RmsNormBwd {
    fn name(&self) -> &'static str {
        "tssr-rms-norm-bwd"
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
        let (x, g, dy) = (slice(s1, l1)?, slice(s2, l2)?, slice(s3, l3)?);
        let d = g.len();
        let chunk = row_chunk("rms_norm backward", x.len(), d)?;
        let inv_rms = |xr: &[f32]| 1.0 / (xr.iter().map(|v| v * v).sum::<f32>() / d as f32 + self.eps).sqrt();
        match self.wrt {
            Wrt::Input => {
                if x.len() != dy.len() {
                    candle_core::bail!("rms_norm backward: {} inputs, {} gradients", x.len(), dy.len());
                }
                let dx = uninit_f32(x.len(), chunk, |start, dxc| {
                    let rows = dxc.chunks_exact_mut(d).zip(x[start..].chunks_exact(d)).zip(dy[start..].chunks_exact(d));
                    for ((dxr, xr), dyr) in rows {
                        let r = inv_rms(xr);
                        let dot: f32 = xr.iter().zip(dyr).zip(g).map(|((&xv, &dv), &gv)| xv * dv * gv).sum();
                        let k = r * r * r * dot / d as f32;
                        for (((o, &xv), &dv), &gv) in dxr.iter_mut().zip(xr).zip(dyr).zip(g) {
                            o.write(r * gv * dv - xv * k);
                        }
                    }
                });
                Ok((CpuStorage::F32(dx), l1.shape().clone()))
            }
            Wrt::Gain => {
                let dg = par_block_sums(x.len(), chunk, d, |start, end, acc| {
                    for (xr, dyr) in x[start..end].chunks_exact(d).zip(dy[start..end].chunks_exact(d)) {
                        let r = inv_rms(xr);
                        for ((a, &xv), &dv) in acc.iter_mut().zip(xr).zip(dyr) {
                            *a += dv * xv * r;
                        }
                    }
                });
                Ok((CpuStorage::F32(dg), l2.shape().clone()))
            }
        }
    }
}

/// RMSNorm over the last dimension with gain `g` `[D]`: fused on the CPU for f32, candle ops elsewhere.
pub fn rms_norm(x: &Tensor, g: &Tensor, eps: f64) -> candle_core::Result<Tensor> {
    if fused_applies(x) && fused_applies(g) && x.dim(D::Minus1)? == g.dim(0)? && x.elem_count() >= g.elem_count() {
        return x.apply_op2(g, RmsNormOp { eps: eps as f32 });
    }
    rms_norm_composite(x, g, eps)
}

/// The composite of candle ops (any device and dtype; the oracle).
pub fn rms_norm_composite(x: &Tensor, g: &Tensor, eps: f64) -> candle_core::Result<Tensor> {
    let dtype = x.dtype();
    let xf = x.to_dtype(candle_core::DType::F32)?;
    let ms = xf.sqr()?.mean_keepdim(D::Minus1)?;
    let y = xf.broadcast_div(&(ms + eps)?.sqrt()?)?;
    y.to_dtype(dtype)?.broadcast_mul(g)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn fused_matches_composite_forward_and_gradients() {
        let dev = Device::Cpu;
        let x = Tensor::randn(0f32, 1.0, (3, 5, 48), &dev).unwrap();
        let g = Tensor::randn(1f32, 0.3, 48, &dev).unwrap();
        let fused = |x: &Tensor, g: &Tensor| rms_norm(x, g, 1e-6);
        crate::testing::assert_op2_matches(&x, &g, fused, |x, g| rms_norm_composite(x, g, 1e-6), 1e-4);
    }
}

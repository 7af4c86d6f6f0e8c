//! A bias added to every row, fused: y = x + b with db = Σ_rows dy. candle's `broadcast_add`
//! backward reduces dy over its rows with a strided generic sum on one thread; this one sums row
//! blocks in parallel.

use candle_core::{CpuStorage, CustomOp2, Layout, Shape, Tensor};

use super::{contiguous_f32, fused_applies, par_block_sums, row_chunk, rows_per_task, uninit_f32};

struct BiasOp;

impl CustomOp2 for BiasOp {
    fn name(&self) -> &'static str {
        "tssr-bias"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (x, b) = (contiguous_f32(s1, l1)?, contiguous_f32(s2, l2)?);
        let n = b.len();
        let chunk = row_chunk("bias", x.len(), n)?;
        let y = uninit_f32(x.len(), chunk, |start, out| {
            for (o, (i, &v)) in out.iter_mut().zip(x[start..].iter().enumerate()) {
                o.write(v + b[i % n]);
            }
        });
        Ok((CpuStorage::F32(y), l1.shape().clone()))
    }

    fn bwd(
        &self,
        _x: &Tensor,
        b: &Tensor,
        _y: &Tensor,
        dy: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let dy = dy.contiguous()?;
        let db = column_sums(&dy, b.dim(0)?)?;
        Ok((Some(dy), Some(db)))
    }
}

/// Σ over rows of `dy` (contiguous f32, rows of `n`) → `[n]`.
fn column_sums(dy: &Tensor, n: usize) -> candle_core::Result<Tensor> {
    let sums = {
        let (storage, layout) = dy.storage_and_layout();
        let candle_core::Storage::Cpu(cpu) = &*storage else { candle_core::bail!("bias: gradient not on the CPU") };
        let g = contiguous_f32(cpu, layout)?;
        par_block_sums(g.len(), rows_per_task(n) * n, n, |start, end, acc| {
            for row in g[start..end].chunks_exact(n) {
                acc.iter_mut().zip(row).for_each(|(a, &v)| *a += v);
            }
        })
    };
    Tensor::from_vec(sums, n, dy.device())
}

/// x + b over the last dimension: fused on the CPU for contiguous f32, `broadcast_add` elsewhere.
pub fn add_bias(x: &Tensor, b: &Tensor) -> candle_core::Result<Tensor> {
    if fused_applies(x) && fused_applies(b) && b.rank() == 1 && x.dims().last() == Some(&b.dim(0)?) {
        return x.apply_op2(b, BiasOp);
    }
    x.broadcast_add(b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn fused_matches_broadcast_add_forward_and_gradients() {
        let dev = Device::Cpu;
        // Enough rows for several parallel blocks, and a row count that does not fill the last.
        let x = Tensor::randn(0f32, 1.0, (3, 701, 96), &dev).unwrap();
        let b = Tensor::randn(0f32, 1.0, 96, &dev).unwrap();
        crate::testing::assert_op2_matches(&x, &b, add_bias, |x, b| x.broadcast_add(b), 1e-3);
    }
}

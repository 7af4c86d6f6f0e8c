//! Rotary embedding in the half layout, fused: y₁ = x₁·c − x₂·s, y₂ = x₂·c + x₁·s for each pair
//! (x[m], x[m + hd/2]). Its backward is the inverse rotation (the same kernel with −s).

use std::sync::Arc;

use candle_core::{CpuStorage, CustomOp1, Layout, Shape, Tensor};

use super::{contiguous_f32, rows_per_task, uninit_f32};

/// Host copies of a `[S, hd]` cos/sin table (each angle repeated in both halves).
#[derive(Clone, Debug)]
pub struct HostTable {
    /// cos of each angle, `[len, hd]` row-major.
    pub cos: Arc<Vec<f32>>,
    /// sin of each angle, `[len, hd]` row-major.
    pub sin: Arc<Vec<f32>>,
    /// Positions in the table.
    pub len: usize,
    /// Head size.
    pub hd: usize,
}

/// The table row of each `hd`-row of `x` `[B, seq, heads, hd]`: position `first + (row / heads) mod seq`.
#[derive(Clone, Copy, Debug)]
struct Positions {
    first: usize,
    seq: usize,
    heads: usize,
}

struct RopeOp {
    table: HostTable,
    rows: Positions,
    /// Rotate by −θ (the backward pass).
    inverse: bool,
}

impl CustomOp1 for RopeOp {
    fn name(&self) -> &'static str {
        "tssr-rope"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let x = contiguous_f32(s, l)?;
        let HostTable { cos, sin, len, hd } = &self.table;
        let (len, hd, half) = (*len, *hd, *hd / 2);
        let Positions { first, seq, heads } = self.rows;
        let dims = l.dims();
        if dims.len() != 4 || dims[1] != seq || dims[2] != heads || dims[3] != hd {
            candle_core::bail!("rope: input {dims:?} is not [B, {seq}, {heads}, {hd}]");
        }
        if first + seq > len {
            candle_core::bail!("rope: positions {first}..{} are past the table's {len}", first + seq);
        }
        if hd % 2 != 0 {
            candle_core::bail!("rope: head dimension {hd} is odd");
        }
        let sign = if self.inverse { -1.0 } else { 1.0 };
        let rows = rows_per_task(hd);
        let y = uninit_f32(x.len(), rows * hd, |start, yc| {
            let row0 = start / hd;
            for (r, (yr, xr)) in yc.chunks_exact_mut(hd).zip(x[start..].chunks_exact(hd)).enumerate() {
                let pos = first + ((row0 + r) / heads) % seq;
                let (c, s) = (&cos[pos * hd..pos * hd + hd], &sin[pos * hd..pos * hd + hd]);
                for m in 0..half {
                    let (x1, x2) = (xr[m], xr[m + half]);
                    yr[m].write(x1 * c[m] - sign * x2 * s[m]);
                    yr[m + half].write(x2 * c[m + half] + sign * x1 * s[m + half]);
                }
            }
        });
        Ok((CpuStorage::F32(y), l.shape().clone()))
    }

    fn bwd(&self, _x: &Tensor, _res: &Tensor, dy: &Tensor) -> candle_core::Result<Option<Tensor>> {
        let dy = dy.contiguous()?;
        Ok(Some(dy.apply_op1_no_bwd(&RopeOp { table: self.table.clone(), rows: self.rows, inverse: !self.inverse })?))
    }
}

/// Rotate `x` `[B, S, H, hd]` (contiguous f32 on the CPU) as table positions `first..first + S`.
pub fn rope(x: &Tensor, table: &HostTable, first: usize) -> candle_core::Result<Tensor> {
    let (_, seq, heads, _) = x.dims4()?;
    x.apply_op1(RopeOp { table: table.clone(), rows: Positions { first, seq, heads }, inverse: false })
}

//! Fused CPU attention: FlashAttention-2 (Dao 2023) as a candle [`CustomOp3`].
//!
//! Forward ([`forward`]): each rayon task owns one tile of queries of one (batch, head) and walks
//! the key tiles its rows may see, keeping the running row maximum `m`, the running sum `l` and the
//! unnormalised output `acc` (online softmax); the `[Sq, Sk]` scores exist one `[Br, Bc]` tile at a
//! time. It ends with `O = acc / l` and the row logsumexp `L = m + ln l`.
//!
//! Backward ([`backward`]): each task owns a run of key tiles of one (batch, head), so `dK` and `dV`
//! have a single writer; for every key tile it walks the query tiles that see it, recomputes
//! `P = exp(scale · Q Kᵀ − L)` from the saved logsumexp and accumulates
//! `dV += Pᵀ dO`, `dP = dO Vᵀ`, `dS = P ⊙ (dP − δ)` with `δ = rowsum(dO ⊙ O)`,
//! `dK += scale · dSᵀ Q` and `dQ += scale · dS K`. `dQ` is written directly when one task covers all
//! key tiles of a (batch, head) (the usual case: B·H ≥ 2 × threads) and otherwise through per-task
//! partial sums reduced afterwards, so no two threads ever write the same element.
//!
//! # Where the logsumexp lives
//! candle calls [`CustomOp3::bwd`] with the inputs, the op's result and its gradient only. The op
//! therefore returns one flat packed buffer `[B·H·Sq·D | B·H·Sq]`, the output followed by the row
//! logsumexps `L`, and [`fused_attention`] hands out `narrow(0, 0, B·H·Sq·D)` reshaped to
//! `[B, H, Sq, D]`: a view that is contiguous (offset 0, no copy), so downstream candle ops take
//! their fast paths. Autograd stays exact and stateless: the narrow's backward pads the gradient
//! with zeros for the `L` part, which `bwd` reads as `∂loss/∂L`; it even handles a non-zero one
//! (`∂L/∂S = P`, so `dS = P ⊙ (dP − δ + ∂L)`). The alternatives were worse: recomputing `L` costs
//! another `Q Kᵀ` pass plus exps in backward, and stashing it inside the op object behind a mutex
//! would tie the gradient to hidden mutable state. Rows that see no key get `O = 0` and `L = +∞`,
//! which makes their recomputed `P` exactly 0.
//!
//! # Where the key mask lives
//! The mask has no gradient, so it is not an argument of the op: [`fused_attention`] copies it to
//! the host once (B·Sk bytes), summarises it per batch (prefix counts of real keys, first and last
//! real key) and captures that in the op object, which candle keeps in the graph for `bwd`.
//! Key tiles that hold only padding are skipped; tiles that hold no padding skip the per-key test.
//!
//! The inputs may have any strides (e.g. `q` straight out of a fused QKV projection after
//! `permute`, or `k` broadcast over heads): the tile products read them in place.

mod backward;
mod forward;
mod kernels;

use candle_core::{CpuStorage, CustomOp3, DType, Device, Layout, Result, Shape, Storage, Tensor};

use super::{check_inputs, AttnSpec, Dims, Window};
use crate::matmul::Mat;

/// Attention through the fused FlashAttention-2 CPU kernel (f32, CPU only).
///
/// `q`: `[B, H, Sq, D]`, `k`, `v`: `[B, H, Sk, D]` (any strides) → `[B, H, Sq, D]` (contiguous),
/// equal to [`super::plain_attention`] up to rounding, including its gradients. Memory is
/// O(B·H·(Sq + Sk)·D): the scores only ever exist one tile at a time. Key tiles outside the window
/// or made only of padding are skipped. The result is a view of the op's packed output
/// `[output | row logsumexps]`, which carries the logsumexp to the backward pass.
pub fn fused_attention(q: &Tensor, k: &Tensor, v: &Tensor, spec: &AttnSpec) -> Result<Tensor> {
    let dims = check_inputs(q, k, v, spec)?;
    if !matches!(q.device(), Device::Cpu) {
        candle_core::bail!("fused attention runs on the CPU only (got {:?}); use plain_attention", q.device());
    }
    if q.dtype() != DType::F32 {
        candle_core::bail!("fused attention needs f32 tensors, got {:?}", q.dtype());
    }
    let key_mask = match spec.key_mask {
        Some(mask) => Some(KeyMask::new(mask, dims.b, dims.sk)?),
        None => None,
    };
    let op = FlashAttention { scale: spec.scale as f32, window: spec.window, key_mask };
    let Dims { b, h, sq, d, .. } = dims;
    let packed = q.apply_op3(k, v, op)?; // [B·H·Sq·D | B·H·Sq]: output, then row logsumexps
    packed.narrow(0, 0, b * h * sq * d)?.reshape((b, h, sq, d)) // [B, H, Sq, D]
}

/// The custom op. Its result is the flat `[B·H·Sq·D | B·H·Sq]`: the attention output
/// `[B, H, Sq, D]`, then the row logsumexps `[B, H, Sq]`.
#[derive(Debug)]
struct FlashAttention {
    scale: f32,
    window: Option<Window>,
    key_mask: Option<KeyMask>,
}

/// Host copy of the key-padding mask with per-batch summaries for skipping tiles.
#[derive(Debug)]
struct KeyMask {
    /// `[B, Sk]`: true = real key.
    real: Vec<bool>,
    /// `[B, Sk + 1]`: `prefix[b][j]` = number of real keys among the first `j`.
    prefix: Vec<u32>,
    /// Per batch: first real key and one past the last (`lo ≥ hi` when all padding).
    bounds: Vec<(usize, usize)>,
    sk: usize,
}

impl KeyMask {
    /// `mask`: `[B, Sk]` u8 with `Sk > 0` (checked by the caller).
    fn new(mask: &Tensor, b: usize, sk: usize) -> Result<Self> {
        let values = mask.flatten_all()?.to_vec1::<u8>()?; // [B · Sk]
        let real: Vec<bool> = values.iter().map(|&m| m != 0).collect();
        let mut prefix = Vec::with_capacity(b * (sk + 1));
        let mut bounds = Vec::with_capacity(b);
        for row in real.chunks_exact(sk).take(b) {
            let mut count = 0u32;
            prefix.push(0);
            for &r in row {
                count += u32::from(r);
                prefix.push(count);
            }
            let lo = row.iter().position(|&r| r).unwrap_or(sk);
            let hi = row.iter().rposition(|&r| r).map_or(0, |j| j + 1);
            bounds.push((lo, hi));
        }
        Ok(Self { real, prefix, bounds, sk })
    }

    /// Number of real keys in `[lo, hi)` of batch `b`.
    fn count(&self, b: usize, lo: usize, hi: usize) -> usize {
        let p = &self.prefix[b * (self.sk + 1)..];
        (p[hi] - p[lo]) as usize
    }

    /// `[Sk]` real-key flags of batch `b`.
    fn row(&self, b: usize) -> &[bool] {
        &self.real[b * self.sk..][..self.sk]
    }
}

/// Per-tile visibility of keys `[c0, c1)` for one batch row.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum TileKeys {
    /// No real key: skip the tile.
    Empty,
    /// Only real keys: no per-key test.
    Full,
    /// Some padding: test each key.
    Mixed,
}

/// Everything a kernel needs to know about one call, shared by forward and backward.
#[derive(Clone, Copy, Debug)]
struct Problem<'a> {
    dims: Dims,
    scale: f32,
    window: Option<Window>,
    key_mask: Option<&'a KeyMask>,
}

impl Problem<'_> {
    /// Keys `[lo, hi)` that query rows `[r0, r1)` of batch `b` may see, trimmed to real keys.
    /// Window ranges are monotone in the row, so the union is spanned by the first and last row.
    fn key_span(&self, b: usize, r0: usize, r1: usize) -> (usize, usize) {
        let sk = self.dims.sk;
        let (mut lo, mut hi) = match self.window {
            Some(w) if r0 < r1 => (w.key_range(r0, sk).0, w.key_range(r1 - 1, sk).1),
            _ => (0, sk),
        };
        if let Some(mask) = self.key_mask {
            let (first, last) = mask.bounds[b];
            lo = lo.max(first);
            hi = hi.min(last);
        }
        (lo, hi.max(lo))
    }

    /// Query rows `[lo, hi)` that may see some key in `[c0, c1)`.
    fn query_span(&self, c0: usize, c1: usize) -> (usize, usize) {
        let sq = self.dims.sq;
        match self.window {
            Some(w) if c0 < c1 => {
                let (lo, _) = w.query_range(c0, sq);
                let (_, hi) = w.query_range(c1 - 1, sq);
                (lo, hi.max(lo))
            }
            _ => (0, sq),
        }
    }

    /// Classifies keys `[c0, c1)` of batch `b`.
    fn tile_keys(&self, b: usize, c0: usize, c1: usize) -> TileKeys {
        match self.key_mask {
            None => TileKeys::Full,
            Some(mask) => match mask.count(b, c0, c1) {
                0 => TileKeys::Empty,
                n if n == c1 - c0 => TileKeys::Full,
                _ => TileKeys::Mixed,
            },
        }
    }

    /// Sets the scores of invisible keys to −∞ in a `[r1 − r0, c1 − c0]` tile (row stride `rs`)
    /// of query rows `[r0, r1)` × keys `[c0, c1)`, batch `b`.
    fn mask_tile(&self, s: &mut [f32], rs: usize, b: usize, (r0, r1): (usize, usize), (c0, c1): (usize, usize)) {
        let keys = match self.tile_keys(b, c0, c1) {
            TileKeys::Mixed => self.key_mask.map(|m| &m.row(b)[c0..c1]),
            _ => None,
        };
        for (r, row) in s.chunks_mut(rs).take(r1 - r0).enumerate() {
            let row = &mut row[..c1 - c0];
            if let Some(w) = self.window {
                let (lo, hi) = w.key_range(r0 + r, self.dims.sk);
                let lo = lo.clamp(c0, c1) - c0;
                let hi = hi.clamp(c0, c1) - c0;
                if lo >= hi {
                    row.fill(f32::NEG_INFINITY);
                    continue;
                }
                row[..lo].fill(f32::NEG_INFINITY);
                row[hi..].fill(f32::NEG_INFINITY);
            }
            if let Some(keys) = keys {
                for (x, &real) in row.iter_mut().zip(keys) {
                    if !real {
                        *x = f32::NEG_INFINITY;
                    }
                }
            }
        }
    }

    /// Whether a tile may contain invisible keys (so [`Problem::mask_tile`] must run).
    fn tile_needs_mask(&self, b: usize, (r0, r1): (usize, usize), (c0, c1): (usize, usize)) -> bool {
        if self.tile_keys(b, c0, c1) == TileKeys::Mixed {
            return true;
        }
        match self.window {
            None => false,
            Some(w) => {
                let sk = self.dims.sk;
                // Ranges are monotone in the row: the tile is inside every row's window iff it is
                // inside the last row's lower bound and the first row's upper bound.
                w.key_range(r1 - 1, sk).0 > c0 || w.key_range(r0, sk).1 < c1
            }
        }
    }
}

/// Tile edge along the axis with `per_face` positions per face under window `w`: a quarter of the
/// band width `(2w + 1) · per_face`, a multiple of 16 in `[16, 128]`. A tile of `t` positions spans
/// `t / per_face` faces, so its scores are mostly (≥ 80% where the clamp allows) inside the band,
/// while staying large enough for efficient tile products.
fn band_tile(per_face: usize, w: Window) -> usize {
    (w.faces.saturating_mul(2).saturating_add(1).saturating_mul(per_face) / 4 / 16 * 16).clamp(16, 128)
}

/// A tile edge `≤ max` that covers `len` positions with as few tiles as `max` does, all of nearly
/// equal size: 258 keys become two tiles of 129 rather than 256 + 2.
fn balanced(len: usize, max: usize) -> usize {
    if len == 0 {
        max
    } else {
        len.div_ceil(len.div_ceil(max))
    }
}

/// A rank-4 strided f32 tensor `[B, H, S, D]` in a CPU buffer.
#[derive(Clone, Copy, Debug)]
struct Strided4<'a> {
    data: &'a [f32],
    offset: usize,
    stride: [usize; 4],
}

impl<'a> Strided4<'a> {
    fn new(storage: &'a CpuStorage, layout: &Layout, what: &str) -> Result<Self> {
        let data = storage.as_slice::<f32>().map_err(|e| e.context(format!("fused attention: {what}")))?;
        let stride: [usize; 4] = layout.stride().try_into().map_err(|_| {
            candle_core::Error::Msg(format!("fused attention: {what} must have rank 4, got {:?}", layout.dims()))
        })?;
        Ok(Self { data, offset: layout.start_offset(), stride })
    }

    /// Rows `[r0, r0 + rows)` × all `d` columns of (batch `b`, head `h`), as a matrix view.
    fn rows(&self, b: usize, h: usize, r0: usize, rows: usize, d: usize) -> Mat<'a> {
        let [sb, sh, sr, sc] = self.stride;
        Mat { data: self.data, offset: self.offset + b * sb + h * sh + r0 * sr, rows, cols: d, rs: sr, cs: sc }
    }
}

fn cpu_storage<'a>(storage: &'a Storage, what: &str) -> Result<&'a CpuStorage> {
    match storage {
        Storage::Cpu(s) => Ok(s),
        _ => candle_core::bail!("fused attention: {what} must be on the CPU"),
    }
}

impl FlashAttention {
    fn problem(&self, dims: Dims) -> Problem<'_> {
        Problem { dims, scale: self.scale, window: self.window, key_mask: self.key_mask.as_ref() }
    }
}

/// Reads `[B, H, Sq, D]`, `[B, H, Sk, D]`, `[B, H, Sk, D]` from the layouts.
fn dims_of(lq: &Layout, lk: &Layout, lv: &Layout) -> Result<Dims> {
    let (b, h, sq, d) = lq.shape().dims4()?;
    let (_, _, sk, _) = lk.shape().dims4()?;
    if lk.dims() != [b, h, sk, d] || lv.dims() != lk.dims() {
        candle_core::bail!("fused attention: shapes q {:?}, k {:?}, v {:?}", lq.dims(), lk.dims(), lv.dims());
    }
    Ok(Dims { b, h, sq, sk, d })
}

impl CustomOp3 for FlashAttention {
    fn name(&self) -> &'static str {
        "flash-attention-2"
    }

    fn cpu_fwd(
        &self,
        sq: &CpuStorage,
        lq: &Layout,
        sk: &CpuStorage,
        lk: &Layout,
        sv: &CpuStorage,
        lv: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let dims = dims_of(lq, lk, lv)?;
        let q = Strided4::new(sq, lq, "q")?;
        let k = Strided4::new(sk, lk, "k")?;
        let v = Strided4::new(sv, lv, "v")?;
        let packed = forward::forward(&self.problem(dims), q, k, v); // [B·H·Sq·D | B·H·Sq]
        let len = packed.len();
        Ok((CpuStorage::F32(packed), Shape::from(len)))
    }

    fn bwd(
        &self,
        q: &Tensor,
        k: &Tensor,
        v: &Tensor,
        res: &Tensor,
        grad_res: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let dims = dims_of(q.layout(), k.layout(), v.layout())?;
        let packed_len = dims.b * dims.h * dims.sq * (dims.d + 1);
        if res.dims() != [packed_len] || grad_res.dims() != [packed_len] {
            candle_core::bail!("fused attention backward: result {:?}, gradient {:?}", res.dims(), grad_res.dims());
        }
        let res = res.contiguous()?; // [B·H·Sq·D | B·H·Sq]
        let grad_res = grad_res.contiguous()?; // [B·H·Sq·D | B·H·Sq]
        let (dq, dk, dv) = {
            let (sq, lq) = q.storage_and_layout();
            let (sk, lk) = k.storage_and_layout();
            let (sv, lv) = v.storage_and_layout();
            let (so, _) = res.storage_and_layout();
            let (sg, _) = grad_res.storage_and_layout();
            let q = Strided4::new(cpu_storage(&sq, "q")?, lq, "q")?;
            let k = Strided4::new(cpu_storage(&sk, "k")?, lk, "k")?;
            let v = Strided4::new(cpu_storage(&sv, "v")?, lv, "v")?;
            let packed = &cpu_storage(&so, "result")?.as_slice::<f32>()?[res.layout().start_offset()..];
            let grad = &cpu_storage(&sg, "gradient")?.as_slice::<f32>()?[grad_res.layout().start_offset()..];
            backward::backward(&self.problem(dims), q, k, v, packed, grad)
        };
        let Dims { b, h, sq, sk, d } = dims;
        let dq = Tensor::from_vec(dq, (b, h, sq, d), &Device::Cpu)?;
        let dk = Tensor::from_vec(dk, (b, h, sk, d), &Device::Cpu)?;
        let dv = Tensor::from_vec(dv, (b, h, sk, d), &Device::Cpu)?;
        Ok((Some(dq), Some(dk), Some(dv)))
    }
}

#[cfg(test)]
mod tests {
    use candle_core::{Tensor, Var, D};

    use super::FlashAttention;
    use crate::attention::tests::tensor;
    use crate::testing::max_abs_diff;

    /// The packed logsumexp column equals `log Σ exp(scale · Q Kᵀ)`, and a loss that uses it gets
    /// the right gradients (`∂L/∂S = P`).
    #[test]
    fn logsumexp_column_and_its_gradient() {
        let (b, h, sq, sk, d) = (2, 2, 70, 150, 32);
        let scale = 1.0 / (d as f64).sqrt();
        let vars = [tensor(&[b, h, sq, d], 1), tensor(&[b, h, sk, d], 2), tensor(&[b, h, sk, d], 3)]
            .map(|t| Var::from_tensor(&t).unwrap());
        let [q, k, v] = [0, 1, 2].map(|i| vars[i].as_tensor());
        let weights = tensor(&[b * h * sq * (d + 1)], 4);

        let op = FlashAttention { scale: scale as f32, window: None, key_mask: None };
        let packed = q.apply_op3(k, v, op).unwrap(); // [B·H·Sq·D | B·H·Sq]
        let fused_grads = (&packed * &weights).unwrap().sum_all().unwrap().backward().unwrap();

        let scores = (q.matmul(&k.t().unwrap()).unwrap() * scale).unwrap(); // [B, H, Sq, Sk]
        let probs = candle_nn::ops::softmax(&scores, D::Minus1).unwrap();
        let out = probs.matmul(v).unwrap(); // [B, H, Sq, D]
        let lse = scores.exp().unwrap().sum_keepdim(D::Minus1).unwrap().log().unwrap(); // [B, H, Sq, 1]
        let reference = Tensor::cat(&[out.flatten_all().unwrap(), lse.flatten_all().unwrap()], 0).unwrap();
        let plain_grads = (&reference * &weights).unwrap().sum_all().unwrap().backward().unwrap();

        assert!(max_abs_diff(&packed, &reference) < 1e-4);
        for t in [q, k, v] {
            let g = max_abs_diff(fused_grads.get(t).unwrap(), plain_grads.get(t).unwrap());
            assert!(g < 1e-4, "gradient differs by {g}");
        }
    }
}

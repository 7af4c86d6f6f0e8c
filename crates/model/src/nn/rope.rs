//! Multi-level rotary position embedding (method.md §3).
//!
//! "Half" layout: pair m of a head is (x[m], x[m + hd/2]). The hd/2 pairs are split into chunks, one
//! per position axis: at the token level (a, a, rest) with a = ⌊hd/3⌋ rounded down to even, rotated by
//! the face index i/9, the vertex index (i/3) mod 3 and the coordinate index i mod 3; at the vertex level
//! by (j/3, j mod 3, 0); at the face level one chunk, the face index (1-D RoPE over the whole head).
//! Up to a fixed permutation of head dims this is "split head_dim into chunks, rotate each by its index".

use std::sync::Arc;

use candle_core::{DType, Device, Tensor, D};
use tssr_mesh::tokenizer::TOKENS_PER_FACE;

use crate::config::{Config, RopeDispatch, RopeKind, RopeSemantics};
use crate::error::Result;
use tssr_kernels::ops::rope::HostTable;

/// The three hourglass levels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Level {
    /// Length S = 9N, one position per token.
    Token,
    /// Length S/3, one position per face corner.
    Vertex,
    /// Length S/9, one position per face.
    Face,
}

impl Level {
    /// Positions of this level per face (9, 3, 1).
    pub fn per_face(self) -> usize {
        match self {
            Level::Token => TOKENS_PER_FACE,
            Level::Vertex => 3,
            Level::Face => 1,
        }
    }
}

/// Head-dim chunk sizes (each even, summing to `hd`) and the position of each axis, for a level.
fn layout(kind: RopeKind, level: Level, hd: usize) -> Vec<usize> {
    match (kind, level) {
        (RopeKind::MultiLevel, Level::Token | Level::Vertex) => {
            let a = (hd / 3) / 2 * 2;
            vec![a, a, hd - 2 * a]
        }
        _ => vec![hd],
    }
}

/// Integer positions of element `i` of a level, one per chunk of [`layout`].
fn positions(kind: RopeKind, level: Level, i: usize) -> Vec<i64> {
    let i = i as i64;
    match (kind, level) {
        (RopeKind::MultiLevel, Level::Token) => vec![i / TOKENS_PER_FACE as i64, (i / 3) % 3, i % 3],
        (RopeKind::MultiLevel, Level::Vertex) => vec![i / 3, i % 3, 0],
        _ => vec![i],
    }
}

/// Rotation angles (hd/2 of them) for one element with per-chunk positions `pos`.
pub fn angles(pos: &[i64], chunks: &[usize], theta: f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(chunks.iter().sum::<usize>() / 2);
    for (&p, &c) in pos.iter().zip(chunks) {
        for m in 0..c / 2 {
            let inv = theta.powf(-((2 * m) as f64) / c as f64);
            out.push(p as f64 * inv);
        }
    }
    out
}

/// Rotation angles of one element as the released code computes them (official-format.md §3.4): in
/// f32, frequency 1/10000^(2j/w) per chunk of width w (the exponent first, then the power, then 1/x),
/// times the position.
fn released_angles(pos: &[i64], chunks: &[usize]) -> Vec<f64> {
    let mut out = Vec::with_capacity(chunks.iter().sum::<usize>() / 2);
    for (&p, &c) in pos.iter().zip(chunks) {
        for j in 0..c / 2 {
            let f = 1.0 / 10_000f32.powf((2 * j) as f32 / c as f32);
            out.push((p as f32 * f) as f64);
        }
    }
    out
}

/// x·cos + rotate_half(x)·sin for tables `[S, hd]` broadcast over `x` `[B, S, H, hd]`.
fn rotate(x: &Tensor, cos: &Tensor, sin: &Tensor) -> Result<Tensor> {
    let hd = x.dim(D::Minus1)?;
    let x1 = x.narrow(D::Minus1, 0, hd / 2)?;
    let x2 = x.narrow(D::Minus1, hd / 2, hd / 2)?;
    let rot = Tensor::cat(&[&x2.neg()?, &x1], D::Minus1)?;
    let (cos, sin) = (cos.unsqueeze(1)?.to_dtype(x.dtype())?, sin.unsqueeze(1)?.to_dtype(x.dtype())?); // [S, 1, hd]
    Ok((x.broadcast_mul(&cos)? + rot.broadcast_mul(&sin)?)?)
}

/// cos and sin tables `[len, hd]` for one level (each angle repeated for both halves).
#[derive(Clone, Debug)]
pub struct RopeTable {
    /// cos of the angles, `[len, hd]`.
    pub cos: Tensor,
    /// sin of the angles, `[len, hd]`.
    pub sin: Tensor,
    /// The same tables on the host, for the fused CPU kernel.
    host: HostTable,
}

impl RopeTable {
    /// Tables for positions `0..len` of `level` with head size `hd` and base `theta`.
    pub fn new(kind: RopeKind, level: Level, len: usize, hd: usize, theta: f64, device: &Device) -> Result<RopeTable> {
        let chunks = layout(kind, level, hd);
        let rows = (0..len).map(|i| angles(&positions(kind, level, i), &chunks, theta));
        RopeTable::from_angles(rows, len, hd, RopeSemantics::Rotation, device)
    }

    /// The table of `level` (length `len`) for `cfg`: its kind, dispatch and semantics.
    pub fn for_level(cfg: &Config, level: Level, len: usize, device: &Device) -> Result<RopeTable> {
        let hd = cfg.head_dim();
        match cfg.wiring.rope_dispatch {
            RopeDispatch::PerLevel => {
                let chunks = layout(cfg.rope, level, hd);
                let rows = (0..len).map(|i| angles(&positions(cfg.rope, level, i), &chunks, cfg.rope_theta));
                RopeTable::from_angles(rows, len, hd, cfg.wiring.rope_semantics, device)
            }
            RopeDispatch::Released => {
                // official-format.md §3.5: the table is picked by the sequence length alone. A length of
                // hd/2 gets the face table, which has only S/9 rows: the released code fails with a
                // shape error unless this is the face level.
                let table = if len == hd / 2 { Level::Face } else { Level::Token };
                if table == Level::Face && level != Level::Face {
                    return Err(crate::error::ModelError::Input(format!(
                        "{len} positions at the {level:?} level equal hd/2 = {}: the released RoPE dispatch \
                         picks the face table, which is too short (the released code fails here too)",
                        hd / 2
                    )));
                }
                let chunks = layout(RopeKind::MultiLevel, table, hd);
                let rows = (0..len).map(|i| released_angles(&positions(RopeKind::MultiLevel, table, i), &chunks));
                RopeTable::from_angles(rows, len, hd, cfg.wiring.rope_semantics, device)
            }
        }
    }

    /// Tables of `len` rows of hd/2 angles each, in the half layout (each angle for both halves);
    /// [`RopeSemantics::ReleasedEval`] keeps cos and zeroes sin.
    fn from_angles(
        rows: impl Iterator<Item = Vec<f64>>,
        len: usize,
        hd: usize,
        semantics: RopeSemantics,
        device: &Device,
    ) -> Result<RopeTable> {
        let mut cos = Vec::with_capacity(len * hd);
        let mut sin = Vec::with_capacity(len * hd);
        for a in rows {
            for _ in 0..2 {
                cos.extend(a.iter().map(|x| x.cos() as f32));
                match semantics {
                    RopeSemantics::Rotation => sin.extend(a.iter().map(|x| x.sin() as f32)),
                    RopeSemantics::ReleasedEval => sin.extend(std::iter::repeat_n(0f32, a.len())),
                }
            }
        }
        let host = HostTable { cos: Arc::new(cos), sin: Arc::new(sin), len, hd };
        Ok(RopeTable {
            cos: Tensor::from_slice(&host.cos, (len, hd), device)?,
            sin: Tensor::from_slice(&host.sin, (len, hd), device)?,
            host,
        })
    }

    /// Rotate `x` `[B, S, H, hd]` as positions `first..first + S` of the table (a decoding step
    /// with a KV cache rotates one position at a time): x·cos + rotate_half(x)·sin,
    /// rotate_half(x) = (−x₂, x₁). Fused on the CPU for contiguous f32, candle ops elsewhere. The
    /// layout is the projections' own (`[B, S, H·hd]` viewed per head), so no transpose is copied first.
    pub fn apply(&self, x: &Tensor, first: usize) -> Result<Tensor> {
        let s = x.dim(1)?;
        if first + s > self.len() {
            return Err(crate::error::ModelError::Input(format!(
                "rotary positions {first}..{} are past the table's {}",
                first + s,
                self.len()
            )));
        }
        if matches!(x.device(), Device::Cpu) && x.dtype() == DType::F32 && x.is_contiguous() {
            return Ok(tssr_kernels::ops::rope::rope(x, &self.host, first)?);
        }
        self.apply_composite(x, first)
    }

    /// The composite of candle ops (any device; the oracle of the fused kernel).
    pub fn apply_composite(&self, x: &Tensor, first: usize) -> Result<Tensor> {
        let s = x.dim(1)?;
        rotate(x, &self.cos.narrow(0, first, s)?, &self.sin.narrow(0, first, s)?)
    }

    /// Positions in the table.
    pub fn len(&self) -> usize {
        self.cos.dims()[0]
    }

    /// Whether the table has no positions.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Score of q rotated at `pq` against k rotated at `pk` (pure Rust, half layout).
    fn score(q: &[f64], k: &[f64], pq: &[i64], pk: &[i64], chunks: &[usize]) -> f64 {
        let hd = q.len();
        let rot = |x: &[f64], p: &[i64]| {
            let a = angles(p, chunks, 10_000.0);
            let mut y = vec![0.0; hd];
            for m in 0..hd / 2 {
                let (c, s) = (a[m].cos(), a[m].sin());
                y[m] = x[m] * c - x[m + hd / 2] * s;
                y[m + hd / 2] = x[m + hd / 2] * c + x[m] * s;
            }
            y
        };
        rot(q, pq).iter().zip(rot(k, pk)).map(|(a, b)| a * b).sum()
    }

    fn vecs(hd: usize) -> (Vec<f64>, Vec<f64>) {
        let q = (0..hd).map(|i| ((i * 7 + 3) % 11) as f64 / 11.0 - 0.4).collect();
        let k = (0..hd).map(|i| ((i * 5 + 1) % 13) as f64 / 13.0 - 0.5).collect();
        (q, k)
    }

    #[test]
    fn scores_depend_only_on_differences_per_axis() {
        let hd = 64;
        let chunks = layout(RopeKind::MultiLevel, Level::Token, hd);
        assert_eq!(chunks, vec![20, 20, 24]);
        let (q, k) = vecs(hd);
        let base = score(&q, &k, &[5, 1, 2], &[3, 0, 1], &chunks);
        for axis in 0..3 {
            let mut pq = [5, 1, 2];
            let mut pk = [3, 0, 1];
            pq[axis] += 7;
            pk[axis] += 7;
            assert!((score(&q, &k, &pq, &pk, &chunks) - base).abs() < 1e-9, "axis {axis}");
        }
    }

    #[test]
    fn the_three_axes_are_distinct() {
        let hd = 64;
        let chunks = layout(RopeKind::MultiLevel, Level::Token, hd);
        let (q, k) = vecs(hd);
        let s = |d: [i64; 3]| score(&q, &k, &d, &[0, 0, 0], &chunks);
        let (f, v, c) = (s([1, 0, 0]), s([0, 1, 0]), s([0, 0, 1]));
        assert!((f - v).abs() > 1e-3 && (v - c).abs() > 1e-3 && (f - c).abs() > 1e-3, "{f} {v} {c}");
    }

    /// official-format.md §3.5: the released dispatch gives every level the token table (rows 0..L−1),
    /// except that a length of hd/2 gets the face table, which only the face level can hold.
    #[test]
    fn the_released_dispatch_picks_tables_by_length() {
        let mut cfg = crate::config::Config { d_model: 40, heads: 4, ..crate::config::Config::tiny() }; // hd 10
        let dev = Device::Cpu;
        let per_level = cfg.clone();
        cfg.wiring.rope_dispatch = RopeDispatch::Released;
        let host = |t: &RopeTable| t.sin.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let close = |a: &[f32], b: &[f32]| a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-4);
        let token = host(&RopeTable::for_level(&per_level, Level::Token, 60, &dev).unwrap());
        // The face level with F ≠ 5: token-table rows 0..F−1 (face index p read as token position p).
        let f20 = host(&RopeTable::for_level(&cfg, Level::Face, 20, &dev).unwrap());
        assert!(close(&f20, &token[..20 * 10]));
        let v60 = host(&RopeTable::for_level(&cfg, Level::Vertex, 60, &dev).unwrap());
        assert!(close(&v60, &token));
        // F = hd/2 = 5: the 1-D face table.
        let f5 = host(&RopeTable::for_level(&cfg, Level::Face, 5, &dev).unwrap());
        assert!(close(&f5, &host(&RopeTable::for_level(&per_level, Level::Face, 5, &dev).unwrap())));
        assert!(!close(&f5, &token[..5 * 10]));
        // A vertex or token level of hd/2 positions: the released code fails, so do we.
        cfg.d_model = 48; // hd 12, hd/2 = 6 = 3F for F = 2
        let e = RopeTable::for_level(&cfg, Level::Vertex, 6, &dev).unwrap_err().to_string();
        assert!(e.contains("too short"), "{e}");
        // released-eval semantics: cos kept, sin zero.
        cfg.wiring.rope_semantics = RopeSemantics::ReleasedEval;
        assert!(host(&RopeTable::for_level(&cfg, Level::Token, 18, &dev).unwrap()).iter().all(|&s| s == 0.0));
    }

    #[test]
    fn level_positions() {
        assert_eq!(positions(RopeKind::MultiLevel, Level::Token, 22), vec![2, 1, 1]);
        assert_eq!(positions(RopeKind::MultiLevel, Level::Vertex, 7), vec![2, 1, 0]);
        assert_eq!(positions(RopeKind::MultiLevel, Level::Face, 7), vec![7]);
        assert_eq!(positions(RopeKind::OneD, Level::Token, 22), vec![22]);
    }

    #[test]
    fn fused_matches_composite_forward_and_gradient() {
        use candle_core::Var;
        let (hd, len) = (20, 27);
        let t = RopeTable::new(RopeKind::MultiLevel, Level::Token, len, hd, 10_000.0, &Device::Cpu).unwrap();
        // The whole table, and a window of it starting past 0 (a KV-cache step rotates from `pos`).
        for (first, s) in [(0, len), (5, 11)] {
            let x = Var::from_tensor(&Tensor::randn(0f32, 1.0, (2, s, 3, hd), &Device::Cpu).unwrap()).unwrap();
            let w = Tensor::randn(0f32, 1.0, (2, s, 3, hd), &Device::Cpu).unwrap();
            let run = |fused: bool| {
                let y = if fused { t.apply(x.as_tensor(), first) } else { t.apply_composite(x.as_tensor(), first) };
                let y = y.unwrap();
                let g = (&y * &w).unwrap().sum_all().unwrap().backward().unwrap();
                (y, g.get(x.as_tensor()).unwrap().clone())
            };
            let ((y1, g1), (y2, g2)) = (run(true), run(false));
            for (a, b) in [(y1, y2), (g1, g2)] {
                let diff = crate::test_util::max_abs_diff(&a, &b);
                assert!(diff < 1e-5, "first {first}: {diff}");
            }
        }
        assert!(t.apply(&Tensor::zeros((1, 3, 3, hd), DType::F32, &Device::Cpu).unwrap(), len - 2).is_err());
    }

    #[test]
    fn table_matches_pure_rotation() {
        let (hd, len) = (12, 18);
        let t = RopeTable::new(RopeKind::MultiLevel, Level::Token, len, hd, 10_000.0, &Device::Cpu).unwrap();
        let x = Tensor::arange(0f32, (len * hd) as f32, &Device::Cpu).unwrap().reshape((1, len, 1, hd)).unwrap();
        let x = (x / 100.0).unwrap();
        let y: Vec<f32> = t.apply(&x, 0).unwrap().flatten_all().unwrap().to_vec1().unwrap();
        let xs: Vec<f32> = x.flatten_all().unwrap().to_vec1().unwrap();
        let chunks = layout(RopeKind::MultiLevel, Level::Token, hd);
        for i in 0..len {
            let a = angles(&positions(RopeKind::MultiLevel, Level::Token, i), &chunks, 10_000.0);
            for m in 0..hd / 2 {
                let (x1, x2) = (xs[i * hd + m] as f64, xs[i * hd + m + hd / 2] as f64);
                let want = x1 * a[m].cos() - x2 * a[m].sin();
                assert!((y[i * hd + m] as f64 - want).abs() < 1e-5);
            }
        }
    }
}

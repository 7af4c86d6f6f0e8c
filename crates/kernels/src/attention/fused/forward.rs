//! FlashAttention-2 forward pass (Dao 2023, Algorithm 1) on the CPU.

use rayon::prelude::*;

use super::kernels::{exp_sub_sum, row_max, scale};
use super::{balanced, band_tile, Problem, Strided4, TileKeys};
use crate::attention::Dims;
use crate::matmul::{matmul, Mat, MatMut};

/// Query rows × keys per tile for full attention (measured on AVX-512, D = 64: larger tiles amortise
/// the per-call cost of the tile products and of the row reductions).
const FULL_TILE: Tile = Tile { rows: 128, keys: 256 };
/// Keys per tile with a window; the rows come from [`band_tile`].
const BAND_KEYS: usize = 256;

/// Tile sizes: one rayon task per `rows` queries, scores computed `keys` at a time.
#[derive(Clone, Copy, Debug)]
struct Tile {
    rows: usize,
    keys: usize,
}

fn tile(p: &Problem) -> Tile {
    match p.window {
        None => FULL_TILE,
        Some(w) => Tile { rows: band_tile(w.q_per_face, w), keys: BAND_KEYS },
    }
}

/// Runs the forward pass: `q` `[B, H, Sq, D]`, `k`, `v` `[B, H, Sk, D]` → the packed result
/// `[B·H·Sq·D | B·H·Sq]`: the output `[B, H, Sq, D]`, then the row logsumexps `[B, H, Sq]`
/// (`+∞` for a row that sees no key).
pub(super) fn forward(p: &Problem, q: Strided4, k: Strided4, v: Strided4) -> Vec<f32> {
    let Dims { b, h, sq, d, .. } = p.dims;
    let tile = tile(p);
    let tile = Tile { rows: balanced(sq, tile.rows), ..tile };
    let mut packed = vec![0.0f32; b * h * sq * (d + 1)];
    if packed.is_empty() {
        return packed;
    }
    let (out, lse) = packed.split_at_mut(b * h * sq * d); // [B, H, Sq, D], [B, H, Sq]
    out.par_chunks_mut(sq * d).zip(lse.par_chunks_mut(sq)).enumerate().for_each(|(bh, (out, lse))| {
        // out: [Sq, D], lse: [Sq] of (batch, head) = (bh / H, bh % H)
        let tiles = out.par_chunks_mut(tile.rows * d).zip(lse.par_chunks_mut(tile.rows));
        tiles.enumerate().for_each_init(Scratch::default, |scratch, (t, (out, lse))| {
            let rows = Rows { b: bh / h, h: bh % h, r0: t * tile.rows };
            query_tile(p, (q, k, v), rows, (out, lse), tile.keys, scratch);
        });
    });
    packed
}

/// Per-thread buffers, reused across tiles.
#[derive(Default)]
struct Scratch {
    /// `[Br, Bc]` scores, then probabilities.
    scores: Vec<f32>,
    /// `[Br]` running row maxima.
    max: Vec<f32>,
    /// `[Br]` running row sums of `exp(s − max)`.
    sum: Vec<f32>,
}

/// The query rows `r0..` of (batch `b`, head `h`) that one task owns.
#[derive(Clone, Copy)]
struct Rows {
    b: usize,
    h: usize,
    r0: usize,
}

/// One query tile: `out` (`[nr, D]`, zero on entry, first the unnormalised accumulator) and `lse`
/// (`[nr]`) are its slices of the packed result.
fn query_tile(
    p: &Problem,
    (q, k, v): (Strided4, Strided4, Strided4),
    Rows { b, h, r0 }: Rows,
    (out, lse): (&mut [f32], &mut [f32]),
    tile_keys: usize,
    scratch: &mut Scratch,
) {
    let d = p.dims.d;
    let nr = lse.len();
    let r1 = r0 + nr;
    let Scratch { scores, max, sum } = scratch;
    scores.resize(nr * tile_keys, 0.0);
    max.clear();
    max.resize(nr, f32::NEG_INFINITY);
    sum.clear();
    sum.resize(nr, 0.0);

    let q_tile = q.rows(b, h, r0, nr, d); // [nr, D]
    let (lo, hi) = p.key_span(b, r0, r1);
    let step = balanced(hi - lo, tile_keys);
    let mut c0 = lo;
    while c0 < hi {
        let c1 = (c0 + step).min(hi);
        let nc = c1 - c0;
        if p.tile_keys(b, c0, c1) == TileKeys::Empty {
            c0 = c1;
            continue;
        }
        // S = scale · Q Kᵀ: [nr, nc], row stride nc.
        let s = &mut scores[..nr * nc];
        let k_tile = k.rows(b, h, c0, nc, d); // [nc, D]
        matmul(MatMut { data: s, offset: 0, rows: nr, cols: nc, rs: nc }, q_tile, k_tile.t(), p.scale, false);
        if p.tile_needs_mask(b, (r0, r1), (c0, c1)) {
            p.mask_tile(s, nc, b, (r0, r1), (c0, c1));
        }
        // Online softmax: P = exp(S − m_new), l ← l · e^(m_old − m_new) + rowsum(P), acc ← acc · e^(m_old − m_new).
        for (r, row) in s.chunks_exact_mut(nc).enumerate() {
            let m_old = max[r];
            let m_new = m_old.max(row_max(row));
            if m_new == f32::NEG_INFINITY {
                row.fill(0.0); // no visible key yet: contributes nothing
                continue;
            }
            let row_sum = exp_sub_sum(row, m_new);
            if m_old == m_new {
                sum[r] += row_sum;
            } else {
                let correction = (m_old - m_new).exp();
                sum[r] = sum[r] * correction + row_sum;
                if m_old != f32::NEG_INFINITY {
                    scale(&mut out[r * d..][..d], correction);
                }
                max[r] = m_new;
            }
        }
        // acc += P V: [nr, D].
        let probs = Mat { data: s, offset: 0, rows: nr, cols: nc, rs: nc, cs: 1 };
        matmul(MatMut { data: out, offset: 0, rows: nr, cols: d, rs: d }, probs, v.rows(b, h, c0, nc, d), 1.0, true);
        c0 = c1;
    }
    // O = acc / l, L = m + ln l.
    for (r, (row, lse)) in out.chunks_exact_mut(d).zip(lse).enumerate() {
        if sum[r] > 0.0 {
            scale(row, 1.0 / sum[r]);
            *lse = max[r] + sum[r].ln();
        } else {
            row.fill(0.0);
            *lse = f32::INFINITY;
        }
    }
}

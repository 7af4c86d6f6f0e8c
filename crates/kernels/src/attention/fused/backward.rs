//! FlashAttention-2 backward pass (Dao 2023, Algorithm 2) on the CPU.

use rayon::prelude::*;

use super::kernels::{dot, exp_sub, softmax_grad};
use super::{balanced, band_tile, Problem, Strided4, TileKeys};
use crate::attention::Dims;
use crate::matmul::{matmul, Mat, MatMut};

/// Keys × query rows per tile for full attention (measured on AVX-512, D = 64).
const FULL_TILE: Tile = Tile { keys: 128, rows: 128 };
/// Query rows per tile with a window (about the rows that see one key tile); the keys come from
/// [`band_tile`].
const BAND_ROWS: usize = 256;

/// Tile sizes: one key tile of `keys` keys has one owner; its query rows are visited `rows` at a time.
#[derive(Clone, Copy, Debug)]
struct Tile {
    keys: usize,
    rows: usize,
}

fn tile(p: &Problem) -> Tile {
    match p.window {
        None => FULL_TILE,
        Some(w) => Tile { keys: band_tile(w.k_per_face, w), rows: BAND_ROWS },
    }
}

/// Runs the backward pass. `packed` and `grad` are the packed result of the forward pass
/// (`[B, H, Sq, D]` output, then `[B, H, Sq]` logsumexps) and its gradient (`dO`, then
/// `∂loss/∂L`). Returns contiguous `dQ` `[B, H, Sq, D]`, `dK` `[B, H, Sk, D]` and `dV` `[B, H, Sk, D]`.
pub(super) fn backward(
    p: &Problem,
    q: Strided4,
    k: Strided4,
    v: Strided4,
    packed: &[f32],
    grad: &[f32],
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let Dims { b, h, sq, sk, d } = p.dims;
    let mut dq = vec![0.0f32; b * h * sq * d]; // [B, H, Sq, D]
    let mut dk = vec![0.0f32; b * h * sk * d]; // [B, H, Sk, D]
    let mut dv = vec![0.0f32; b * h * sk * d]; // [B, H, Sk, D]
    if dq.is_empty() || dk.is_empty() {
        return (dq, dk, dv);
    }

    let (out, lse) = packed.split_at(b * h * sq * d); // [B, H, Sq, D], [B, H, Sq]
    let (d_out, d_lse) = grad.split_at(b * h * sq * d); // [B, H, Sq, D], [B, H, Sq]

    // Per query row: L and δ = rowsum(dO ⊙ O) − ∂loss/∂L, [B · H · Sq].
    let mut stats = vec![RowStats::default(); b * h * sq];
    stats.par_chunks_mut(1024).enumerate().for_each(|(c, chunk)| {
        for (i, st) in chunk.iter_mut().enumerate() {
            let r = c * 1024 + i;
            let delta = dot(&out[r * d..][..d], &d_out[r * d..][..d]) - d_lse[r];
            *st = RowStats { lse: lse[r], delta };
        }
    });

    // Split each (batch, head) into `chunks` runs of key tiles so that there are enough tasks.
    let tile = tile(p);
    let tile = Tile { keys: balanced(sk, tile.keys), ..tile };
    let n_tiles = sk.div_ceil(tile.keys);
    let chunks = (2 * rayon::current_num_threads()).div_ceil(b * h).clamp(1, n_tiles);
    let chunk_keys = n_tiles.div_ceil(chunks) * tile.keys;

    let per_bh = dq.par_chunks_mut(sq * d).zip(dk.par_chunks_mut(sk * d)).zip(dv.par_chunks_mut(sk * d));
    per_bh.enumerate().for_each(|(bh, ((dq, dk), dv))| {
        let head = Head {
            p,
            b: bh / h,
            h: bh % h,
            q,
            k,
            v,
            d_out: &d_out[bh * sq * d..][..sq * d],
            stats: &stats[bh * sq..][..sq],
        };
        if chunks == 1 {
            head.key_run(tile, 0, dk, dv, dq, 0);
            return;
        }
        // Several tasks share this head's dQ: each sums into its own buffer covering the query rows
        // its keys are visible to; the buffers are added up afterwards.
        let partials: Vec<(usize, Vec<f32>)> = dk
            .par_chunks_mut(chunk_keys * d)
            .zip(dv.par_chunks_mut(chunk_keys * d))
            .enumerate()
            .map(|(c, (dk, dv))| {
                let c0 = c * chunk_keys;
                let (lo, hi) = p.query_span(c0, c0 + dk.len() / d);
                let mut part = vec![0.0f32; (hi - lo) * d]; // [hi − lo, D]
                head.key_run(tile, c0, dk, dv, &mut part, lo);
                (lo, part)
            })
            .collect();
        for (lo, part) in partials {
            for (x, y) in dq[lo * d..].iter_mut().zip(&part) {
                *x += y;
            }
        }
    });
    (dq, dk, dv)
}

/// Logsumexp and `δ` of one query row.
#[derive(Clone, Copy, Debug, Default)]
struct RowStats {
    lse: f32,
    delta: f32,
}

/// The inputs of one (batch, head).
#[derive(Clone, Copy)]
struct Head<'a> {
    p: &'a Problem<'a>,
    b: usize,
    h: usize,
    q: Strided4<'a>,
    k: Strided4<'a>,
    v: Strided4<'a>,
    /// `[Sq, D]`: `dO`.
    d_out: &'a [f32],
    /// `[Sq]`.
    stats: &'a [RowStats],
}

impl Head<'_> {
    /// Gradients for keys `c_start..c_start + dk.len() / D`: `dk`, `dv` are their `[n, D]` rows
    /// (zero on entry); `dq` accumulates query rows from `dq_row0` on (`[rows, D]`).
    fn key_run(&self, tile: Tile, c_start: usize, dk: &mut [f32], dv: &mut [f32], dq: &mut [f32], dq_row0: usize) {
        let p = self.p;
        let (b, h, d) = (self.b, self.h, p.dims.d);
        let n_keys = dk.len() / d;
        let mut probs = vec![0.0f32; tile.rows * tile.keys]; // [rows, keys]
        let mut dscores = vec![0.0f32; tile.rows * tile.keys]; // [rows, keys]
        for t in 0..n_keys.div_ceil(tile.keys) {
            let c0 = c_start + t * tile.keys;
            let c1 = (c0 + tile.keys).min(c_start + n_keys);
            let nc = c1 - c0;
            if p.tile_keys(b, c0, c1) == TileKeys::Empty {
                continue;
            }
            let k_tile = self.k.rows(b, h, c0, nc, d); // [nc, D]
            let v_tile = self.v.rows(b, h, c0, nc, d); // [nc, D]
            let dk_tile = &mut dk[t * tile.keys * d..][..nc * d]; // [nc, D]
            let dv_tile = &mut dv[t * tile.keys * d..][..nc * d]; // [nc, D]
            let (lo, hi) = p.query_span(c0, c1);
            let step = balanced(hi - lo, tile.rows);
            let mut r0 = lo;
            while r0 < hi {
                let r1 = (r0 + step).min(hi);
                let nr = r1 - r0;
                let q_tile = self.q.rows(b, h, r0, nr, d); // [nr, D]
                let do_tile = Mat { data: self.d_out, offset: r0 * d, rows: nr, cols: d, rs: d, cs: 1 }; // [nr, D]
                let stats = &self.stats[r0..r1];

                // P = exp(scale · Q Kᵀ − L): [nr, nc], row stride nc; invisible keys → 0.
                let pt = &mut probs[..nr * nc];
                matmul(MatMut { data: pt, offset: 0, rows: nr, cols: nc, rs: nc }, q_tile, k_tile.t(), p.scale, false);
                if p.tile_needs_mask(b, (r0, r1), (c0, c1)) {
                    p.mask_tile(pt, nc, b, (r0, r1), (c0, c1));
                }
                for (row, st) in pt.chunks_exact_mut(nc).zip(stats) {
                    exp_sub(row, st.lse);
                }
                let p_mat = Mat { data: pt, offset: 0, rows: nr, cols: nc, rs: nc, cs: 1 }; // [nr, nc]

                // dV += Pᵀ dO: [nc, D].
                matmul(MatMut { data: dv_tile, offset: 0, rows: nc, cols: d, rs: d }, p_mat.t(), do_tile, 1.0, true);

                // dP = dO Vᵀ, then dS = P ⊙ (dP − δ): [nr, nc].
                let ds = &mut dscores[..nr * nc];
                matmul(MatMut { data: ds, offset: 0, rows: nr, cols: nc, rs: nc }, do_tile, v_tile.t(), 1.0, false);
                for ((ds_row, p_row), st) in ds.chunks_exact_mut(nc).zip(pt.chunks_exact(nc)).zip(stats) {
                    softmax_grad(ds_row, p_row, st.delta);
                }
                let ds_mat = Mat { data: ds, offset: 0, rows: nr, cols: nc, rs: nc, cs: 1 }; // [nr, nc]

                // dK += scale · dSᵀ Q: [nc, D].
                matmul(
                    MatMut { data: dk_tile, offset: 0, rows: nc, cols: d, rs: d },
                    ds_mat.t(),
                    q_tile,
                    p.scale,
                    true,
                );

                // dQ += scale · dS K: [nr, D].
                let dq_tile = MatMut { data: dq, offset: (r0 - dq_row0) * d, rows: nr, cols: d, rs: d };
                matmul(dq_tile, ds_mat, k_tile, p.scale, true);
                r0 = r1;
            }
        }
    }
}

//! Matmul FLOP counts of the network (multiply-adds × 2), for the achieved-GFLOP/s figures of the
//! benchmarks. Element-wise ops are not counted.

use crate::config::Config;

/// Effective keys per query of an attention over `keys` positions with an optional window of
/// `w` faces at `k_per_face` keys per face.
fn keys_seen(keys: usize, window: Option<usize>, k_per_face: usize) -> usize {
    match window {
        Some(w) => ((2 * w + 1) * k_per_face).min(keys),
        None => keys,
    }
}

/// Attention with `q` queries of width `d` over `k` keys from memory of width `dm` with `km` rows
/// (projections q, kv, out + the two score products).
fn attention(q: usize, km: usize, k_seen: usize, d: usize, dm: usize) -> f64 {
    let (q, km, k_seen, d, dm) = (q as f64, km as f64, k_seen as f64, d as f64, dm as f64);
    2.0 * q * d * d + 2.0 * km * dm * 2.0 * d + 2.0 * q * d * d + 4.0 * q * k_seen * d
}

/// FLOPs of one pass of the hourglass (batch 1, S tokens), without the point encoder.
pub fn hourglass_forward(cfg: &Config, s: usize) -> f64 {
    let d = cfg.d_model;
    let h = cfg.ffn_hidden() as f64;
    let ctx = cfg.latents + 2;
    let lens = [s, s / 3, s / 9, s / 3, s];
    let per_face = [9, 3, 1, 3, 9];
    let windows = [cfg.windows.token, cfg.windows.vertex, cfg.windows.face, cfg.windows.vertex, cfg.windows.token];
    // The level each stack's level cross-attention reads: tokens (embeddings), tokens, vertices, faces, vertices.
    let mem = [(s, 9), (s, 9), (s / 3, 3), (s / 9, 1), (s / 3, 3)];
    let mut total = 0.0;
    let mut first = 0;
    for (stage, &n) in cfg.stack_sizes().iter().enumerate() {
        let l = lens[stage];
        for local in 0..n {
            total += attention(l, l, keys_seen(l, windows[stage], per_face[stage]), d, d);
            if cfg.level_cross_attention {
                let (ml, mpf) = mem[stage];
                total += attention(l, ml, keys_seen(ml, windows[stage], mpf), d, d);
            }
            if cfg.has_condition(first, local) {
                total += attention(l, ctx, ctx, d, cfg.ctx_dim);
            }
            total += 6.0 * l as f64 * d as f64 * h;
        }
        first += n;
    }
    let (sf, df) = (s as f64, d as f64);
    // down1, down2, up2, up1 and the head.
    total += 2.0 * (sf / 3.0) * 3.0 * df * df + 2.0 * (sf / 9.0) * 3.0 * df * df;
    total += 2.0 * (sf / 9.0) * df * 3.0 * df + 2.0 * (sf / 3.0) * df * 3.0 * df;
    total += 2.0 * sf * df * cfg.bins as f64;
    total
}

/// FLOPs of the point encoder (batch 1).
pub fn encoder_forward(cfg: &Config) -> f64 {
    let (p, l, dc) = (cfg.points, cfg.latents, cfg.ctx_dim);
    let h = cfg.ctx_ffn_hidden() as f64;
    let n_in = 6 + 6 * cfg.fourier_octaves;
    let mut total = 2.0 * (p * n_in * dc) as f64;
    total += attention(l, p, p, dc, dc) + 6.0 * l as f64 * dc as f64 * h;
    total += cfg.encoder_layers as f64 * (attention(l, l, l, dc, dc) + 6.0 * l as f64 * dc as f64 * h);
    total
}

/// The benchmark's forward: the encoder once plus the sculptor and refiner passes.
pub fn sampling_step(cfg: &Config, s: usize, batch: usize) -> f64 {
    batch as f64 * (encoder_forward(cfg) + 2.0 * hourglass_forward(cfg, s))
}

/// A training step: forward and backward (≈ 2× forward) of the encoder and both passes.
pub fn train_step(cfg: &Config, s: usize, batch: usize) -> f64 {
    3.0 * sampling_step(cfg, s, batch)
}

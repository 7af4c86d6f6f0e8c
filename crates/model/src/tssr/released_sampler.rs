//! The authors' released sampler (official-format.md §6.1), for any TSSR network: from 9N [MASK],
//! T steps (200 in the release) of
//!
//! 1. sculptor: x_sculpt = argmax softmax f(x, t_k, flag 1) at **every** position;
//! 2. refiner: x_refine = argmax softmax f(x_sculpt, t_k, flag 0);
//! 3. classifier: p = sigmoid(φ(x_refine, t_k, flag 0)), a third pass;
//! 4. m = clamp((1 − p)·s_k, 10⁻⁶, 1 − 10⁻⁶) with s = linspace(0.2, 0.9, T);
//! 5. re-mask each token with probability m: x ← [MASK] there, x_refine elsewhere;
//!
//! and the output is the last step's x_refine (its re-mask draw is discarded). Step k uses the
//! integer time index floor(k/T·1000) (0, 5, …, 995 for T = 200).

use rand::Rng;

use crate::error::{ModelError, Result};
use crate::nn::context::Task;

/// The time indices of the released schedule for `steps` steps (`generate_sampling_noise_scheduler`):
/// floor(k/T·1000) for k = 0..=T, deduplicated; step k uses entry k. Errors when T is 0 or over 1000.
pub fn time_grid(steps: usize) -> Result<Vec<u32>> {
    if steps == 0 || steps > 1000 {
        return Err(ModelError::Input(format!("the released sampler takes 1 to 1000 steps, got {steps}")));
    }
    let mut grid: Vec<u32> = (0..=steps).map(|k| (k as f64 / steps as f64 * 1000.0).floor() as u32).collect();
    grid.dedup();
    Ok(grid)
}

/// s_k = torch.linspace(0.2, 0.9, T) in f32: 0.2 + step·k before the midpoint, 0.9 − step·(T − 1 − k)
/// from it, with step = (0.9 − 0.2)/(T − 1) (§6.1 step 5).
pub fn remask_scale(steps: usize) -> Vec<f32> {
    let (start, end) = (0.2f32, 0.9f32);
    if steps == 1 {
        return vec![start];
    }
    let step = (end - start) / (steps - 1) as f32;
    let half = steps / 2;
    (0..steps).map(|k| if k < half { start + step * k as f32 } else { end - step * (steps - 1 - k) as f32 }).collect()
}

/// Argmax of softmax(row) per row of `logits` (`[S, V]` row-major), the lowest index on ties, as
/// torch's argmax of the softmax probabilities.
pub fn argmax_softmax(logits: &[f32], v: usize) -> Vec<u32> {
    logits
        .chunks_exact(v)
        .map(|row| {
            let m = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let z: f32 = row.iter().map(|&l| (l - m).exp()).sum();
            let mut best = (f32::NEG_INFINITY, 0u32);
            for (c, &l) in row.iter().enumerate() {
                let p = (l - m).exp() / z;
                if p > best.0 {
                    best = (p, c as u32);
                }
            }
            best.1
        })
        .collect()
}

/// The top-1 − top-2 logit gap per row of `logits` (`[S, V]` row-major): how far each argmax is from
/// a tie (the fixtures compare argmax outputs only where this is ≥ 10⁻³, official-format.md §8).
pub fn top_gap(logits: &[f32], v: usize) -> Vec<f32> {
    logits
        .chunks_exact(v)
        .map(|row| {
            let (mut a, mut b) = (f32::NEG_INFINITY, f32::NEG_INFINITY);
            for &l in row {
                if l > a {
                    (a, b) = (l, a);
                } else if l > b {
                    b = l;
                }
            }
            a - b
        })
        .collect()
}

/// The network passes the sampler makes: logits `[S·V]` and, when asked, φ logits `[S]` of tokens
/// `x` at time index `t` (an integer of the 1000-step grid) for `task`.
pub type Pass<'a> = dyn FnMut(&[u32], u32, Task, bool) -> Result<(Vec<f32>, Option<Vec<f32>>)> + 'a;

/// What one released step computed (the fields the fixtures record).
pub struct ReleasedStep {
    /// The sculptor's argmax.
    pub x_sculpt: Vec<u32>,
    /// The refiner's argmax on `x_sculpt`.
    pub x_refine: Vec<u32>,
    /// sigmoid(φ) of `x_refine`.
    pub acc_prob: Vec<f32>,
    /// The re-mask probability m.
    pub mask_prob: Vec<f32>,
}

/// Steps 1–4 of one released step on `x` at time index `t` with re-mask scale `scale`, `v` classes.
pub fn step(pass: &mut Pass<'_>, x: &[u32], t: u32, scale: f32, v: usize) -> Result<ReleasedStep> {
    let (ls, _) = pass(x, t, Task::Sculptor, false)?;
    let x_sculpt = argmax_softmax(&ls, v);
    let (x_refine, acc_prob, mask_prob) = refine_and_classify(pass, &x_sculpt, t, scale, v)?;
    Ok(ReleasedStep { x_sculpt, x_refine, acc_prob, mask_prob })
}

/// Steps 2–4 on a given `x_sculpt` (the fixtures' teacher forcing feeds the recorded one).
pub fn refine_and_classify(
    pass: &mut Pass<'_>,
    x_sculpt: &[u32],
    t: u32,
    scale: f32,
    v: usize,
) -> Result<(Vec<u32>, Vec<f32>, Vec<f32>)> {
    let (lr, _) = pass(x_sculpt, t, Task::Refiner, false)?;
    let x_refine = argmax_softmax(&lr, v);
    let (acc_prob, mask_prob) = classify(pass, &x_refine, t, scale)?;
    Ok((x_refine, acc_prob, mask_prob))
}

/// Steps 3–4 on `x_refine`: p = sigmoid(φ(x_refine, t, flag 0)) and m = clamp((1 − p)·s_k, 10⁻⁶, 1 − 10⁻⁶).
pub fn classify(pass: &mut Pass<'_>, x_refine: &[u32], t: u32, scale: f32) -> Result<(Vec<f32>, Vec<f32>)> {
    let (_, phi) = pass(x_refine, t, Task::Refiner, true)?;
    let phi = phi.ok_or_else(|| ModelError::Input("the classifier pass returned no φ".into()))?;
    let acc_prob: Vec<f32> = phi.iter().map(|&l| 1.0 / (1.0 + (-l).exp())).collect();
    let mask_prob = acc_prob.iter().map(|&p| ((1.0 - p) * scale).clamp(1e-6, 1.0 - 1e-6)).collect();
    Ok((acc_prob, mask_prob))
}

/// The whole released loop on `s` tokens with mask id `mask`: `steps` steps, re-mask draws from
/// `rng`; `on_step(k, x_refine, remasked)` after each step. Returns the last x_refine.
pub fn run(
    pass: &mut Pass<'_>,
    s: usize,
    v: usize,
    mask: u32,
    steps: usize,
    rng: &mut impl Rng,
    mut on_step: impl FnMut(usize, &[u32], usize),
) -> Result<Vec<u32>> {
    let grid = time_grid(steps)?;
    let scale = remask_scale(steps);
    let mut x = vec![mask; s];
    let mut last = Vec::new();
    for k in 0..steps {
        let out = step(pass, &x, grid[k.min(grid.len() - 1)], scale[k], v)?;
        // Step 5: x ← [MASK] with probability m, else x_refine (drawn at the last step too, as the
        // release does, and discarded).
        let mut remasked = 0;
        x = out.x_refine.clone();
        for (xi, &m) in x.iter_mut().zip(&out.mask_prob) {
            if rng.random::<f32>() < m {
                *xi = mask;
                remasked += 1;
            }
        }
        on_step(k, &out.x_refine, remasked);
        last = out.x_refine;
    }
    Ok(last)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_release_grid_and_scale() {
        let g = time_grid(200).unwrap();
        assert_eq!(g.len(), 201);
        assert!(g.iter().enumerate().all(|(k, &t)| t == 5 * k as u32));
        let s = remask_scale(200);
        assert_eq!((s[0], s[199]), (0.2, 0.9));
        assert!(s.windows(2).all(|w| w[1] > w[0]));
        assert!(time_grid(0).is_err() && time_grid(1001).is_err());
        assert_eq!(time_grid(3).unwrap(), [0, 333, 666, 1000]);
    }

    #[test]
    fn argmax_takes_the_lowest_index_on_ties() {
        assert_eq!(argmax_softmax(&[1.0, 3.0, 3.0, 0.0, 5.0, 5.0], 3), [1, 1]);
    }

    #[test]
    fn the_gap_is_top1_minus_top2() {
        assert_eq!(top_gap(&[1.0, 3.0, 2.5, 4.0, 0.0, 4.0, 7.0, -1.0, 2.0], 3), [0.5, 0.0, 5.0]);
    }
}

//! The forward process (method.md §2): κ(t) = t²; each token stays clean with probability κ(t),
//! else it becomes the noise token. Training draws t = k/1000, k uniform in {1..1000}.

use rand::Rng;

/// κ(t) = t², the probability that a token is still clean at time t (t = 1 clean, t = 0 noise).
#[inline]
pub fn kappa(t: f64) -> f64 {
    t * t
}

/// A training time t = k/1000 with k uniform in {1..1000}.
pub fn draw_t(rng: &mut impl Rng) -> f64 {
    rng.random_range(1..=1000u32) as f64 / 1000.0
}

/// Mask noise: replace each real token by `mask` with probability 1 − κ(t).
/// Returns the noised ids and which positions were masked. `valid[i] = false` marks padding, never masked.
pub fn mask_noise(x1: &[u32], valid: &[bool], t: f64, mask: u32, rng: &mut impl Rng) -> (Vec<u32>, Vec<bool>) {
    let keep = kappa(t);
    let mut x = x1.to_vec();
    let mut masked = vec![false; x1.len()];
    for i in 0..x1.len() {
        if valid[i] && rng.random::<f64>() >= keep {
            x[i] = mask;
            masked[i] = true;
        }
    }
    (x, masked)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn mask_rate_follows_kappa() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let x1 = vec![3u32; 100_000];
        let valid = vec![true; x1.len()];
        for t in [0.1, 0.5, 0.9] {
            let (x, m) = mask_noise(&x1, &valid, t, 99, &mut rng);
            let rate = m.iter().filter(|&&b| b).count() as f64 / x1.len() as f64;
            assert!((rate - (1.0 - kappa(t))).abs() < 0.01, "t {t}: {rate}");
            assert!(x.iter().zip(&m).all(|(&v, &b)| (v == 99) == b));
        }
        let (_, m) = mask_noise(&x1[..10], &[false; 10], 0.0, 99, &mut rng);
        assert!(m.iter().all(|&b| !b), "padding is never masked");
        for _ in 0..1000 {
            let t = draw_t(&mut rng);
            assert!(t > 0.0 && t <= 1.0);
        }
    }
}

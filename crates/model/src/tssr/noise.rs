//! The forward process (method.md §2): κ(t) = t²; each token stays clean with probability κ(t),
//! else it becomes the noise token. Training draws t = k/1000, k uniform in {1..1000}.
//!
//! tssr adds region mask noise (docs/method.md §2, not in the paper): whole faces around a random
//! point, for training the in-painting of a hole bounded by kept faces.

use rand::Rng;
use tssr_mesh::tokenizer::TOKENS_PER_FACE;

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

/// Region mask noise (tssr's addition, docs/method.md §2): replace every token of the m real faces
/// whose centroids lie nearest to the centroid of a random real face (squared distance in bin units,
/// ties by face index), m = round((1 − κ(t))·F) clamped to [1, F] for F real faces: the masked share
/// follows κ as [`mask_noise`]'s does, but masked tokens form whole faces of one spatially coherent
/// hole. `x1` holds whole faces (9 tokens each, z, y, x per vertex); a face is real where `valid`
/// is, and padding is never masked. Returns what [`mask_noise`] does; draws nothing without a real face.
pub fn region_mask_noise(x1: &[u32], valid: &[bool], t: f64, mask: u32, rng: &mut impl Rng) -> (Vec<u32>, Vec<bool>) {
    debug_assert_eq!(x1.len() % TOKENS_PER_FACE, 0, "whole faces");
    let real: Vec<usize> = (0..x1.len() / TOKENS_PER_FACE).filter(|&f| valid[f * TOKENS_PER_FACE]).collect();
    let mut x = x1.to_vec();
    let mut masked = vec![false; x1.len()];
    if real.is_empty() {
        return (x, masked);
    }
    let centroid = |f: usize| face_centroid3(&x1[f * TOKENS_PER_FACE..(f + 1) * TOKENS_PER_FACE]);
    let centre = centroid(real[rng.random_range(0..real.len())]);
    let mut by_distance: Vec<(i64, usize)> = real.iter().map(|&f| (sq_dist(centroid(f), centre), f)).collect();
    by_distance.sort_unstable(); // (distance, face index): ties by index, and no two entries equal
    let m = region_faces(real.len(), t);
    for &(_, f) in &by_distance[..m] {
        let r = f * TOKENS_PER_FACE..(f + 1) * TOKENS_PER_FACE;
        x[r.clone()].fill(mask);
        masked[r].fill(true);
    }
    (x, masked)
}

/// How many of `faces` real faces [`region_mask_noise`] masks at time `t`: round((1 − κ(t))·F),
/// at least one and at most all.
fn region_faces(faces: usize, t: f64) -> usize {
    (((1.0 - kappa(t)) * faces as f64).round() as usize).clamp(1, faces)
}

/// Three times a face's centroid, from its 9 tokens (z, y, x of each vertex, in bins): the sum of its
/// vertices, exact in integers and ordered by distance as the centroids themselves are.
fn face_centroid3(face: &[u32]) -> [i64; 3] {
    let mut sum = [0i64; 3];
    for vertex in face.chunks_exact(3) {
        for (s, &c) in sum.iter_mut().zip(vertex) {
            *s += i64::from(c);
        }
    }
    sum
}

fn sq_dist(a: [i64; 3], b: [i64; 3]) -> i64 {
    a.iter().zip(&b).map(|(p, q)| (p - q) * (p - q)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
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

    #[test]
    fn region_size_follows_kappa() {
        assert_eq!(region_faces(100, 0.5), 75);
        assert_eq!(region_faces(10, 1.0), 1, "at least one face");
        assert_eq!(region_faces(10, 0.001), 10);
        assert_eq!(region_faces(1, 0.7), 1);
    }

    #[test]
    fn region_noise_of_padding_alone_masks_and_draws_nothing() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let before = rng.clone();
        let (x, m) = region_mask_noise(&[5; 18], &[false; 18], 0.3, 99, &mut rng);
        assert_eq!((x, m), (vec![5; 18], vec![false; 18]));
        assert_eq!(rng, before);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        /// Region noise masks exactly m whole real faces, never padding, and they are the m nearest
        /// to some real face's centroid (ties by index); the same seed gives the same mask.
        #[test]
        fn region_noise_masks_the_nearest_whole_faces(
            // Few bins, so that equal distances (the tie rule) are common.
            faces in prop::collection::vec(prop::array::uniform9(0u32..6), 1..40),
            padding in 0usize..4,
            k in 1u32..=1000,
            seed in any::<u64>(),
        ) {
            let t = k as f64 / 1000.0;
            let f = faces.len();
            let mut x1: Vec<u32> = faces.concat();
            x1.resize((f + padding) * TOKENS_PER_FACE, 7); // [PAD] of V = 6 bins
            let valid: Vec<bool> = (0..x1.len()).map(|i| i < f * TOKENS_PER_FACE).collect();
            let noise = || region_mask_noise(&x1, &valid, t, 6, &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
            let first = noise();
            prop_assert_eq!(&first, &noise(), "seeded");
            let (x, masked) = first;
            for (i, (&v, &m)) in x.iter().zip(&masked).enumerate() {
                prop_assert_eq!(v, if m { 6 } else { x1[i] });
            }
            let face_masked: Vec<bool> = masked.chunks_exact(TOKENS_PER_FACE).map(|c| c[0]).collect();
            for (c, &m) in masked.chunks_exact(TOKENS_PER_FACE).zip(&face_masked) {
                prop_assert!(c.iter().all(|&b| b == m), "whole faces");
            }
            prop_assert!(face_masked[f..].iter().all(|&m| !m), "padding is never masked");
            prop_assert_eq!(face_masked.iter().filter(|&&m| m).count(), region_faces(f, t));
            // Some real face's centroid is the centre: no kept face is nearer to it than a masked
            // one, nor as near with a smaller index.
            let key = |c: [i64; 3], g: usize| (sq_dist(face_centroid3(&faces[g]), c), g);
            let nearest_to = |c: [i64; 3]| {
                let far_masked = (0..f).filter(|&g| face_masked[g]).map(|g| key(c, g)).max();
                let near_kept = (0..f).filter(|&g| !face_masked[g]).map(|g| key(c, g)).min();
                near_kept.is_none_or(|k| far_masked < Some(k))
            };
            prop_assert!((0..f).any(|c| nearest_to(face_centroid3(&faces[c]))), "{face_masked:?}");
        }
    }
}

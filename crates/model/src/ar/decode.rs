//! AR sampling with a KV cache: one token per step, each step's keys and values appended to
//! per-layer buffers allocated once, the point latents' keys and values computed once per mesh.
//! Stops at [EOS] (only accepted at a face boundary) or at the face limit. With the face grammar
//! (an addition, as in the TSSR sampler), each step's logits are masked to the bins that
//! [`SequenceGrammar`] allows, and a face that reaches a dead end is sampled again from its start.

use candle_core::{DType, Device, Module, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tssr_mesh::tokenizer::{FaceGrammar, SequenceGrammar, TokenSeq, Vocab, TOKENS_PER_FACE};

use super::network::{ArBlock, ArNet};
use crate::error::{ModelError, Result};
use crate::nn::rope::RopeTable;

/// AR sampling settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArOptions {
    /// Stop after this many faces if [EOS] has not come (≤ the config's max_faces).
    pub max_faces: usize,
    /// Never stop before this many faces ([EOS] masked out until then): with `max_faces` equal, the
    /// decoder writes exactly that many (the speed benchmark).
    pub min_faces: usize,
    /// 0 is greedy; above 0 samples from softmax(ℓ/τ).
    pub temperature: f64,
    /// Sample among the k most likely classes only (0: all).
    pub top_k: usize,
    /// Seed of the sampler's draws.
    pub seed: u64,
    /// Mask the logits to the tokens that keep the sequence valid (faces that obey the grammar, in
    /// sorted order, no vertex set twice, at most two faces per edge); `None`: the logits as they are.
    pub grammar: Option<FaceGrammar>,
}

/// Times one face may be sampled again from its start after a dead end before decoding stops
/// there (with fewer faces than asked).
pub const MAX_RESTARTS: usize = 16;

/// One layer's cache: self-attention keys and values `[1, H, capacity, hd]` (the first `len`
/// positions filled) and the point latents' keys and values.
struct LayerCache {
    k: Tensor,
    v: Tensor,
    cross_k: Tensor,
    cross_v: Tensor,
}

impl ArBlock {
    /// One decoding step at position `pos`: x `[1, 1, d]` → `[1, 1, d]`, appending to `cache`.
    fn step(&self, x: &Tensor, pos: usize, rope: &RopeTable, cache: &LayerCache) -> Result<Tensor> {
        let h = self.n1.forward(x)?;
        let q = self.attn.queries(&h, Some(rope), pos)?;
        let (k, v) = self.attn.keys_values(&h, Some(rope), pos)?;
        cache.k.slice_set(&k, 2, pos)?;
        cache.v.slice_set(&v, 2, pos)?;
        let (keys, values) = (cache.k.narrow(2, 0, pos + 1)?, cache.v.narrow(2, 0, pos + 1)?);
        // Every cached key is at or before `pos`: plain full attention over them.
        let x = (x + self.attn.attend(&q, &keys, &values, None, None)?)?;
        let q = self.cross.queries(&self.n2.forward(&x)?, None, 0)?;
        let x = (&x + self.cross.attend(&q, &cache.cross_k, &cache.cross_v, None, None)?)?;
        Ok((&x + self.ffn.forward(&self.n3.forward(&x)?)?)?)
    }
}

/// Pick a class from one row of logits: greedy, or a sample of softmax(ℓ/τ) over the top k.
fn pick(row: &[f32], temperature: f64, top_k: usize, rng: &mut ChaCha8Rng) -> u32 {
    use rand::Rng;
    let argmax =
        || row.iter().enumerate().fold((0, f32::NEG_INFINITY), |b, (i, &l)| if l > b.1 { (i, l) } else { b }).0;
    if temperature <= 0.0 {
        return argmax() as u32;
    }
    let mut order: Vec<usize> = (0..row.len()).filter(|&i| row[i].is_finite()).collect();
    if top_k > 0 && top_k < order.len() {
        order.select_nth_unstable_by(top_k - 1, |&a, &b| row[b].total_cmp(&row[a]));
        order.truncate(top_k);
    }
    let m = order.iter().map(|&i| row[i]).fold(f32::NEG_INFINITY, f32::max);
    let w: Vec<f64> = order.iter().map(|&i| (((row[i] - m) as f64) / temperature).exp()).collect();
    let mut u = rng.random::<f64>() * w.iter().sum::<f64>();
    for (&i, &wi) in order.iter().zip(&w) {
        if u < wi {
            return i as u32;
        }
        u -= wi;
    }
    order.last().map_or(argmax(), |&i| i) as u32
}

/// Sample a mesh for the point cloud `points` `[1, P, 6]`: coordinate tokens, a whole number of
/// faces (a face cut off by the limit, or one still at a dead end after [`MAX_RESTARTS`] restarts,
/// is never returned; greedy decoding samples a face's restarts). `on_face` sees the face count as
/// it grows.
pub fn decode(net: &ArNet, points: &Tensor, opts: &ArOptions, mut on_face: impl FnMut(usize)) -> Result<TokenSeq> {
    let cfg = net.config();
    if opts.max_faces == 0 || opts.max_faces > cfg.max_faces || opts.min_faces > opts.max_faces {
        return Err(ModelError::Input(format!(
            "AR face limits {}..={} (the model allows 1..={})",
            opts.min_faces, opts.max_faces, cfg.max_faces
        )));
    }
    if !opts.temperature.is_finite() || opts.temperature < 0.0 {
        return Err(ModelError::Input(format!("bad temperature {}", opts.temperature)));
    }
    let device: Device = net.device().clone();
    let vocab = Vocab::new(cfg.bins)?;
    let eos = cfg.bins;
    let capacity = TOKENS_PER_FACE * opts.max_faces + 1;
    let rope = net.rope(capacity)?;
    let latents = net.encoder.forward(points)?; // [1, L, d_ctx]
    let (h, hd) = (cfg.heads, cfg.head_dim());
    let caches = net
        .blocks
        .iter()
        .map(|b| {
            let (cross_k, cross_v) = b.cross.keys_values(&latents, None, 0)?;
            Ok(LayerCache {
                k: Tensor::zeros((1, h, capacity, hd), DType::F32, &device)?,
                v: Tensor::zeros((1, h, capacity, hd), DType::F32, &device)?,
                cross_k,
                cross_v,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mut tokens: Vec<u32> = Vec::with_capacity(capacity - 1);
    let mut grammar = opts.grammar.map(|g| SequenceGrammar::new(g, cfg.bins));
    let mut allowed = vec![false; cfg.bins as usize];
    let mut restarts = 0;
    let mut input = vocab.bos();
    let mut pos = 0;
    while pos < capacity - 1 {
        let mut x = net.embed(&Tensor::new(&[[input]], &device)?, pos)?; // [1, 1, d]
        for (b, cache) in net.blocks.iter().zip(&caches) {
            x = b.step(&x, pos, &rope, cache)?;
        }
        let logits = net.head.forward(&net.norm.forward(&x)?)?; // [1, 1, V + 1]
        let mut row: Vec<f32> = logits.flatten_all()?.to_vec1()?;
        let faces = pos / TOKENS_PER_FACE;
        // [EOS] only between faces, and not before `min_faces`.
        if pos % TOKENS_PER_FACE != 0 || faces < opts.min_faces.max(1) {
            row[eos as usize] = f32::NEG_INFINITY;
        }
        if let Some(g) = &mut grammar {
            if g.allowed(&mut allowed) == 0 && !row[eos as usize].is_finite() {
                // A dead end: sample the face again from its start (the cache past it is
                // rewritten), unless no face fits after the last one at all.
                restarts += 1;
                if restarts > MAX_RESTARTS || g.face_tokens() == 0 {
                    break;
                }
                g.restart_face();
                pos = g.faces() * TOKENS_PER_FACE;
                tokens.truncate(pos);
                input = tokens.last().copied().unwrap_or(vocab.bos());
                continue;
            }
            for (l, &ok) in row.iter_mut().zip(&allowed) {
                if !ok {
                    *l = f32::NEG_INFINITY;
                }
            }
        }
        // Greedy decoding would retrace a face that hit a dead end on every restart: its retries
        // sample instead (temperature 1), so that `min_faces` is still reached.
        let temperature = if restarts > 0 && opts.temperature == 0.0 { 1.0 } else { opts.temperature };
        let next = pick(&row, temperature, opts.top_k, &mut rng);
        if next == eos {
            break;
        }
        if let Some(g) = &mut grammar {
            let pushed = g.push(next);
            debug_assert!(pushed, "a masked bin was picked");
            if g.face_tokens() == 0 {
                restarts = 0;
            }
        }
        tokens.push(next);
        if tokens.len().is_multiple_of(TOKENS_PER_FACE) {
            on_face(tokens.len() / TOKENS_PER_FACE);
        }
        input = next;
        pos += 1;
    }
    tokens.truncate(tokens.len() / TOKENS_PER_FACE * TOKENS_PER_FACE);
    Ok(TokenSeq::new(tokens)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Arch, Config};
    use crate::nn::init::seeded;

    fn net() -> ArNet {
        let cfg = Config { arch: Arch::Ar { layers: 2 }, max_faces: 6, ..Config::micro() };
        seeded(&cfg, 4, &Device::Cpu, ArNet::new).unwrap().1
    }

    /// The cached step-by-step logits equal the teacher-forced pass over the same tokens.
    #[test]
    fn cached_decoding_matches_the_full_pass() {
        let net = net();
        let cfg = net.config().clone();
        let points = Tensor::randn(0f32, 1.0, (1, cfg.points, 6), &Device::Cpu).unwrap();
        let opts = ArOptions { max_faces: 4, min_faces: 4, temperature: 1.0, top_k: 0, seed: 3, grammar: None };
        let toks = decode(&net, &points, &opts, |_| {}).unwrap();
        assert_eq!(toks.len(), 36, "min = max faces: exactly 4 faces");
        // Recompute the logits of every step with the full causal pass; each sampled token must be
        // possible (finite) and the greedy variant must reproduce the full pass's argmax.
        let greedy = decode(&net, &points, &ArOptions { temperature: 0.0, ..opts }, |_| {}).unwrap();
        let vocab = Vocab::new(cfg.bins).unwrap();
        let ids: Vec<u32> = std::iter::once(vocab.bos()).chain(greedy.as_slice().iter().copied()).collect();
        let lat = net.encoder.forward(&points).unwrap();
        let full =
            net.forward(&Tensor::new(ids.as_slice(), &Device::Cpu).unwrap().unsqueeze(0).unwrap(), &lat).unwrap();
        let full: Vec<Vec<f32>> = full.squeeze(0).unwrap().to_vec2().unwrap();
        for (pos, &t) in greedy.as_slice().iter().enumerate() {
            let mut row = full[pos].clone();
            if pos % 9 != 0 || pos / 9 < 4 {
                row[cfg.bins as usize] = f32::NEG_INFINITY;
            }
            let best =
                row.iter().enumerate().fold((0, f32::NEG_INFINITY), |b, (i, &l)| if l > b.1 { (i, l) } else { b });
            assert_eq!(best.0 as u32, t, "position {pos}: the cached step disagrees with the full pass");
        }
    }

    #[test]
    fn eos_and_limits() {
        let net = net();
        let points = Tensor::randn(0f32, 1.0, (1, net.config().points, 6), &Device::Cpu).unwrap();
        let mut faces = Vec::new();
        let opts = ArOptions { max_faces: 3, min_faces: 0, temperature: 1.0, top_k: 5, seed: 1, grammar: None };
        let t = decode(&net, &points, &opts, |f| faces.push(f)).unwrap();
        assert!(t.len() % 9 == 0 && t.len() <= 27);
        assert_eq!(faces, (1..=t.len() / 9).collect::<Vec<_>>());
        assert_eq!(t, decode(&net, &points, &opts, |_| {}).unwrap(), "seeded");
        for bad in [
            ArOptions { max_faces: 0, ..opts },
            ArOptions { max_faces: 7, ..opts },
            ArOptions { min_faces: 4, ..opts },
            ArOptions { temperature: f64::NAN, ..opts },
        ] {
            assert!(decode(&net, &points, &bad, |_| {}).is_err(), "{bad:?}");
        }
    }

    /// With the grammar every face is valid and in order, and min = max faces gives exactly that
    /// many, sampled or greedy; the untrained network alone breaks the rules.
    #[test]
    fn the_grammar_gives_valid_faces_in_order() {
        let net = net();
        let bins = net.config().bins;
        let points = Tensor::randn(0f32, 1.0, (1, net.config().points, 6), &Device::Cpu).unwrap();
        let grammar = FaceGrammar::new(1);
        let valid = |t: &TokenSeq| {
            let mut g = SequenceGrammar::new(grammar, bins);
            t.as_slice().iter().all(|&x| g.push(x))
        };
        let mut broken = 0;
        for seed in 0..4 {
            let opts =
                ArOptions { max_faces: 6, min_faces: 6, temperature: 1.0, top_k: 0, seed, grammar: Some(grammar) };
            for opts in [opts, ArOptions { temperature: 0.0, ..opts }] {
                let t = decode(&net, &points, &opts, |_| {}).unwrap();
                assert_eq!(t.len(), 6 * TOKENS_PER_FACE, "{opts:?}");
                assert!(valid(&t), "{opts:?}: {:?}", t.as_slice());
                broken +=
                    !valid(&decode(&net, &points, &ArOptions { grammar: None, ..opts }, |_| {}).unwrap()) as usize;
            }
        }
        assert!(broken > 0, "without the grammar the random network should break a rule somewhere");
    }

    #[test]
    fn top_k_one_is_greedy() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let row = [0.1f32, 2.0, -1.0, 1.9];
        for _ in 0..20 {
            assert_eq!(pick(&row, 1.0, 1, &mut rng), 1);
        }
        assert_eq!(pick(&row, 0.0, 0, &mut rng), 1);
        let mut seen = [0usize; 4];
        for _ in 0..400 {
            seen[pick(&row, 1.0, 2, &mut rng) as usize] += 1;
        }
        assert!(seen[0] == 0 && seen[2] == 0 && seen[1] > 100 && seen[3] > 100, "{seen:?}");
    }
}

//! Fused kernel versus the plain oracle: outputs and gradients, masks, windows, odd sizes, errors.

use candle_core::{DType, Device, Tensor, Var};

use super::*;
use crate::testing::max_abs_diff;

const TOL: f32 = 1e-4;

/// Deterministic values in `[−√3, √3]` (unit variance) from a SplitMix64 stream.
pub(super) fn tensor(shape: &[usize], seed: u64) -> Tensor {
    let n: usize = shape.iter().product();
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(1);
    let values: Vec<f32> = (0..n)
        .map(|_| {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            ((z >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0) * 3f32.sqrt()
        })
        .collect();
    Tensor::from_vec(values, shape, &Device::Cpu).unwrap()
}

/// `[B, Sk]` u8 mask with the first `lens[b]` keys real.
fn length_mask(lens: &[usize], sk: usize) -> Tensor {
    let values: Vec<u8> = lens.iter().flat_map(|&n| (0..sk).map(move |j| u8::from(j < n))).collect();
    Tensor::from_vec(values, (lens.len(), sk), &Device::Cpu).unwrap()
}

fn assert_finite(t: &Tensor, what: &str) {
    let values = t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    assert!(values.iter().all(|x| x.is_finite()), "{what} has non-finite values");
}

/// Output and gradients of `q`, `k`, `v` for the loss `Σ out ⊙ weights`.
struct Run {
    out: Tensor,
    grads: [Tensor; 3],
}

fn run(f: fn(&Tensor, &Tensor, &Tensor, &AttnSpec) -> Result<Tensor>, inputs: &[Tensor; 3], spec: &AttnSpec) -> Run {
    let vars = inputs.clone().map(|t| Var::from_tensor(&t).unwrap());
    let out = f(vars[0].as_tensor(), vars[1].as_tensor(), vars[2].as_tensor(), spec).unwrap();
    let weights = tensor(out.dims(), 99);
    let grads = (&out * &weights).unwrap().sum_all().unwrap().backward().unwrap();
    let grads = vars.map(|v| grads.get(v.as_tensor()).expect("missing gradient").clone());
    Run { out, grads }
}

/// Compares fused with plain for `[B, H, Sq, D]` queries and `[B, H, Sk, D]` keys.
fn compare(b: usize, h: usize, sq: usize, sk: usize, d: usize, mask: Option<&Tensor>, window: Option<Window>) -> Run {
    let inputs = [tensor(&[b, h, sq, d], 1), tensor(&[b, h, sk, d], 2), tensor(&[b, h, sk, d], 3)];
    let spec = AttnSpec::new(d).with_key_mask(mask).with_window(window);
    let plain = run(plain_attention, &inputs, &spec);
    let fused = run(fused_attention, &inputs, &spec);
    assert_eq!(fused.out.dims(), [b, h, sq, d]);
    assert!(fused.out.is_contiguous());
    for (name, p, f) in [("out", &plain.out, &fused.out)]
        .into_iter()
        .chain(["dq", "dk", "dv"].into_iter().zip(&plain.grads).zip(&fused.grads).map(|((n, p), f)| (n, p, f)))
    {
        assert_finite(f, name);
        assert_finite(p, name);
        let diff = max_abs_diff(p, f);
        assert!(
            diff < TOL,
            "{name}: max |plain − fused| = {diff} (b={b} h={h} sq={sq} sk={sk} d={d} window={window:?})"
        );
    }
    fused
}

#[test]
fn full_attention_small_odd_sizes() {
    compare(2, 3, 7, 5, 32, None, None);
    compare(1, 2, 70, 70, 48, None, None);
}

#[test]
fn full_attention_several_tiles() {
    compare(2, 2, 300, 300, 64, None, None);
    compare(1, 1, 129, 257, 128, None, None);
}

#[test]
fn cross_attention_sq_ne_sk() {
    compare(2, 2, 150, 77, 64, None, None); // many queries, few keys (point-cloud latents)
    compare(2, 2, 37, 260, 64, None, None); // few queries, many keys
}

#[test]
fn key_padding() {
    let mask = length_mask(&[300, 171], 300);
    compare(2, 2, 300, 300, 64, Some(&mask), None);
    // Holes everywhere: every key tile is mixed.
    let holes: Vec<u8> = (0..2 * 203).map(|j| u8::from(j % 3 != 1)).collect();
    let holes = Tensor::from_vec(holes, (2, 203), &Device::Cpu).unwrap();
    compare(2, 2, 90, 203, 32, Some(&holes), None);
}

#[test]
fn token_level_window() {
    let w = Window::new(2, 9, 9);
    compare(2, 2, 9 * 40, 9 * 40, 64, None, Some(w));
    let mask = length_mask(&[9 * 40, 9 * 23], 9 * 40);
    compare(2, 2, 9 * 40, 9 * 40, 64, Some(&mask), Some(w));
    // Lengths that are not multiples of a face or of a tile.
    compare(1, 2, 100, 100, 32, None, Some(Window::new(1, 9, 9)));
}

#[test]
fn causal_windows() {
    // Unbounded and local causal self-attention, with and without padding, over several tiles (the
    // autoregressive baseline's training pass: forward and backward against the oracle).
    for w in [Window::causal(usize::MAX), Window::causal(40)] {
        compare(2, 2, 300, 300, 32, None, Some(w));
        compare(2, 2, 300, 300, 32, Some(&length_mask(&[300, 173], 300)), Some(w));
    }
    compare(1, 2, 7, 7, 16, None, Some(Window::causal(usize::MAX)));
}

#[test]
fn cross_level_windows() {
    // Token queries over vertex keys (9 / 3), vertex queries over face keys (3 / 1).
    compare(2, 2, 9 * 30, 3 * 30, 64, None, Some(Window::new(3, 9, 3)));
    compare(2, 2, 3 * 50, 50, 32, Some(&length_mask(&[50, 31], 50)), Some(Window::new(1, 3, 1)));
    // And the way up: face queries over vertex keys (1 / 3).
    compare(1, 3, 70, 3 * 70, 64, None, Some(Window::new(4, 1, 3)));
}

#[test]
fn backward_with_shared_query_gradients() {
    // B · H < 2 × threads splits each head's keys over several tasks, whose dQ partial sums overlap.
    compare(1, 1, 500, 500, 64, None, None);
    compare(1, 1, 9 * 60, 9 * 60, 64, Some(&length_mask(&[9 * 41], 9 * 60)), Some(Window::new(3, 9, 9)));
}

#[test]
fn rows_without_visible_keys_are_zero() {
    // Batch 1 has no real key at all; in batch 0, token queries past face 12 see only padding
    // within their 2-face window.
    let (sq, d) = (9 * 30, 32);
    let mask = length_mask(&[9 * 10, 0], sq);
    let fused = compare(2, 2, sq, sq, d, Some(&mask), Some(Window::new(2, 9, 9)));
    let dead_rows = fused.out.narrow(2, 9 * 13, sq - 9 * 13).unwrap();
    assert_eq!(max_abs_diff(&dead_rows, &dead_rows.zeros_like().unwrap()), 0.0);
    let dq_dead = fused.grads[0].narrow(2, 9 * 13, sq - 9 * 13).unwrap();
    assert_eq!(max_abs_diff(&dq_dead, &dq_dead.zeros_like().unwrap()), 0.0);
    let batch1 = fused.out.get(1).unwrap();
    assert_eq!(max_abs_diff(&batch1, &batch1.zeros_like().unwrap()), 0.0);
    for g in &fused.grads {
        let g1 = g.get(1).unwrap();
        assert_eq!(max_abs_diff(&g1, &g1.zeros_like().unwrap()), 0.0);
    }
}

#[test]
fn strided_and_broadcast_inputs() {
    // q, k, v straight out of a fused projection [B, S, 3, H, D] permuted to [3, B, H, S, D]; k also
    // shared by all heads through a stride-0 broadcast.
    let (b, s, h, d) = (2, 75, 3, 32);
    let qkv = Var::from_tensor(&tensor(&[b, s, 3, h, d], 5)).unwrap();
    let k_shared = Var::from_tensor(&tensor(&[b, 1, s, d], 6)).unwrap();
    let mask = length_mask(&[75, 40], s);
    let spec = AttnSpec::new(d).with_key_mask(Some(&mask)).with_window(Some(Window::new(1, 9, 9)));
    let mut results = Vec::new();
    for f in [plain_attention as fn(&Tensor, &Tensor, &Tensor, &AttnSpec) -> Result<Tensor>, fused_attention] {
        let parts = qkv.as_tensor().permute((2, 0, 3, 1, 4)).unwrap(); // [3, B, H, S, D]
                                                                       // narrow + squeeze keeps the strides (`get` would copy): [B, H, S, D], strides (S·3·H·D, D, 3·H·D, 1).
        let q = parts.narrow(0, 0, 1).unwrap().squeeze(0).unwrap();
        let v = parts.narrow(0, 2, 1).unwrap().squeeze(0).unwrap();
        let k = k_shared.as_tensor().broadcast_as((b, h, s, d)).unwrap(); // stride 0 over heads
        assert!(!q.is_contiguous() && !k.is_contiguous());
        let out = f(&q, &k, &v, &spec).unwrap();
        let grads = (&out * tensor(out.dims(), 7)).unwrap().sum_all().unwrap().backward().unwrap();
        results.push((
            out,
            grads.get(qkv.as_tensor()).unwrap().clone(),
            grads.get(k_shared.as_tensor()).unwrap().clone(),
        ));
    }
    let (p, f) = (&results[0], &results[1]);
    assert!(max_abs_diff(&p.0, &f.0) < TOL);
    assert!(max_abs_diff(&p.1, &f.1) < TOL);
    assert!(max_abs_diff(&p.2, &f.2) < TOL);
}

#[test]
fn dispatch() {
    let (q, k, v) = (tensor(&[1, 2, 20, 16], 1), tensor(&[1, 2, 30, 16], 2), tensor(&[1, 2, 30, 16], 3));
    let spec = AttnSpec::new(16);
    let plain = plain_attention(&q, &k, &v, &spec).unwrap();
    for backend in [Backend::Auto, Backend::Fused, Backend::Plain] {
        let out = attention_with(backend, &q, &k, &v, &spec).unwrap();
        assert!(max_abs_diff(&out, &plain) < TOL, "{backend:?}");
    }
    // f64 takes the plain path under Auto; the fused kernel refuses it.
    let [q64, k64, v64] = [&q, &k, &v].map(|t| t.to_dtype(DType::F64).unwrap());
    let out = attention_with(Backend::Auto, &q64, &k64, &v64, &spec).unwrap();
    assert!(max_abs_diff(&out.to_dtype(DType::F32).unwrap(), &plain) < TOL);
    assert!(attention_with(Backend::Fused, &q64, &k64, &v64, &spec).is_err());
}

#[test]
fn bad_inputs_are_errors() {
    let (q, k, v) = (tensor(&[2, 2, 20, 16], 1), tensor(&[2, 2, 30, 16], 2), tensor(&[2, 2, 30, 16], 3));
    let spec = AttnSpec::new(16);
    for f in [plain_attention as fn(&Tensor, &Tensor, &Tensor, &AttnSpec) -> Result<Tensor>, fused_attention] {
        let q3 = q.flatten(0, 1).unwrap(); // rank 3
        assert!(f(&q3, &k, &v, &spec).is_err());
        let k_wrong_d = tensor(&[2, 2, 30, 8], 2);
        assert!(f(&q, &k_wrong_d, &v, &spec).is_err());
        let v_wrong_len = tensor(&[2, 2, 31, 16], 3);
        assert!(f(&q, &k, &v_wrong_len, &spec).is_err());
        let k_wrong_heads = tensor(&[2, 3, 30, 16], 2);
        assert!(f(&q, &k_wrong_heads, &v, &spec).is_err());
        assert!(f(&q, &k.to_dtype(DType::F64).unwrap(), &v, &spec).is_err());
        let mask_shape = length_mask(&[30, 30], 29);
        assert!(f(&q, &k, &v, &spec.with_key_mask(Some(&mask_shape))).is_err());
        let mask_f32 = length_mask(&[30, 30], 30).to_dtype(DType::F32).unwrap();
        assert!(f(&q, &k, &v, &spec.with_key_mask(Some(&mask_f32))).is_err());
        assert!(f(&q, &k, &v, &spec.with_window(Some(Window::new(2, 0, 9)))).is_err());
        let no_keys = Tensor::zeros((2, 2, 0, 16), DType::F32, &Device::Cpu).unwrap();
        assert!(f(&q, &no_keys, &no_keys, &spec).is_err());
    }
}

#[test]
fn window_ranges() {
    let w = Window::new(1, 9, 3);
    assert_eq!(w.key_range(0, 100), (0, 6)); // face 0: key faces 0..=1
    assert_eq!(w.key_range(9 * 5 + 4, 100), (12, 21)); // face 5: key faces 4..=6
    assert_eq!(w.key_range(9 * 40, 100), (100, 100)); // past the keys
    assert_eq!(w.query_range(3 * 5, 1000), (9 * 4, 9 * 7)); // key face 5 is seen by query faces 4..=6
    let c = Window::causal(2);
    assert_eq!(c.key_range(0, 10), (0, 1));
    assert_eq!(c.key_range(5, 10), (3, 6));
    assert_eq!(c.query_range(5, 10), (5, 8)); // key 5 is seen by queries 5..=7
    assert_eq!(Window::causal(usize::MAX).key_range(9, 100), (0, 10));
    assert_eq!(Window::causal(usize::MAX).query_range(9, 100), (9, 100));
}

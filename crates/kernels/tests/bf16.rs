//! The process-wide bf16 precision (its own test binary: setting it would change every other
//! kernel test's numerics): the attention kernel's tile products and the linear layers' product
//! against the f32 oracles, within bf16's rounding. Skipped, with a message, on CPUs without
//! AVX512-BF16.

use candle_core::{Device, Tensor, Var};
use tssr_kernels::attention::{attention_with, plain_attention, AttnSpec, Backend, Window};
use tssr_kernels::matmul::{bf16_supported, linear, precision, set_precision, Precision};
use tssr_kernels::testing::{max_abs, max_abs_diff};

fn bf16_or_skip() -> bool {
    if !bf16_supported() {
        eprintln!("SKIPPED: this CPU has no AVX512-BF16");
        return false;
    }
    set_precision(Precision::Bf16).expect("supported");
    assert_eq!(precision(), Precision::Bf16);
    true
}

/// Output and the three input gradients of `Σ attention(q, k, v) ⊙ w`.
fn attention_and_grads(fused: bool, inputs: &[Tensor; 3], w: &Tensor, spec: &AttnSpec) -> Vec<Tensor> {
    let vars = inputs.clone().map(|t| Var::from_tensor(&t).unwrap());
    let (q, k, v) = (vars[0].as_tensor(), vars[1].as_tensor(), vars[2].as_tensor());
    let out =
        if fused { attention_with(Backend::Fused, q, k, v, spec) } else { plain_attention(q, k, v, spec) }.unwrap();
    let grads = (&out * w).unwrap().sum_all().unwrap().backward().unwrap();
    std::iter::once(out).chain(vars.iter().map(|v| grads.get(v.as_tensor()).unwrap().clone())).collect()
}

#[test]
fn bf16_attention_and_linear_match_f32_within_rounding() {
    if !bf16_or_skip() {
        return;
    }
    let dev = Device::Cpu;
    // Full attention over several tiles (128 × 256) and a token-level window, head dim 32.
    for (s, window) in [(300, None), (9 * 40, Some(Window::new(2, 9, 9)))] {
        let inputs = [1, 2, 3].map(|seed| {
            Tensor::randn(0f32, 1.0, (2, 2, s, 32), &dev).unwrap().affine(1.0, 0.01 * seed as f64).unwrap()
        });
        let w = Tensor::randn(0f32, 1.0, (2, 2, s, 32), &dev).unwrap();
        let spec = AttnSpec::new(32).with_window(window);
        let fused = attention_and_grads(true, &inputs, &w, &spec);
        let plain = attention_and_grads(false, &inputs, &w, &spec);
        for ((f, p), what) in fused.iter().zip(&plain).zip(["out", "dq", "dk", "dv"]) {
            let (diff, scale) = (max_abs_diff(f, p), max_abs(p));
            // bf16 keeps 8 significant bits: a relative error of 2⁻⁹ per operand.
            assert!(diff < 2e-2 * scale, "{what} (s = {s}, window {window:?}): {diff}, largest {scale}");
            // ... and the kernel does use bf16: f32 would agree to ~1e-6.
            if what == "out" {
                assert!(diff > 1e-5 * scale, "{what}: {diff} — bf16 not in use?");
            }
        }
    }
    // The linear layers' product takes the bf16 op under this precision.
    let x = Tensor::randn(0f32, 1.0, (500, 128), &dev).unwrap();
    let wt = Tensor::randn(0f32, 1.0, (64, 128), &dev).unwrap();
    let (y, y32) = (linear(&x, &wt).unwrap(), x.matmul(&wt.t().unwrap()).unwrap());
    let diff = max_abs_diff(&y, &y32);
    assert!(diff < 2e-2 * max_abs(&y32) && diff > 1e-5 * max_abs(&y32), "linear: {diff}");
}

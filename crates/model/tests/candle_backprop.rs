//! The vendored candle's backward pass (vendor/README.md: gradients accumulate without a zero tensor
//! per node) against central finite differences in f64, on a graph where inputs and intermediates
//! feed several ops, through the accumulation forms the network uses: add, sub, neg, mul, div,
//! broadcast, transpose, narrow, reshape, matmul, sum, mean, sqrt, exp, dtype casts. (The custom
//! ops' accumulation is covered by their fused-vs-composite gradient tests.)

use candle_core::{DType, Device, Tensor, Var, D};

fn loss(x: &Tensor, w: &Tensor) -> candle_core::Result<Tensor> {
    let h = x.matmul(&w.t()?)?; // [4, 3]
    let a = (&h + &h)?; // both inputs of an add are the same node
    let b = (&a - h.exp()?)?.neg()?; // sub, exp, neg, `h` read a third time
    let c = b.broadcast_mul(&w.narrow(1, 0, 1)?.t()?)?; // broadcast + narrow + transpose of `w`
    let d = c.transpose(0, 1)?.reshape((3, 4))?; // transpose, then reshape of a strided view
    let e = d.broadcast_div(&((d.sqr()?.mean_keepdim(1)? + 1.0)?.sqrt()?))?; // broadcast_div, mean, sqrt
    (e.sqr()?.sum(D::Minus1)? + d.sum_keepdim(1)?.squeeze(1)?)?.sum_all()
}

/// Gradients of `loss` with respect to x `[4, 5]` and w `[3, 5]`, computed in `dtype`, returned in f64.
fn backward(x0: &[f64], w0: &[f64], dtype: DType) -> [Vec<f64>; 2] {
    let dev = Device::Cpu;
    let x = Var::from_tensor(&Tensor::from_vec(x0.to_vec(), (4, 5), &dev).unwrap()).unwrap();
    let w = Var::from_tensor(&Tensor::from_vec(w0.to_vec(), (3, 5), &dev).unwrap()).unwrap();
    // The cast is part of the graph (its backward casts the gradient back to f64).
    let grads = loss(&x.to_dtype(dtype).unwrap(), &w.to_dtype(dtype).unwrap()).unwrap().backward().unwrap();
    [&x, &w].map(|v| grads.get(v.as_tensor()).expect("a gradient").flatten_all().unwrap().to_vec1().unwrap())
}

fn value(x0: &[f64], w0: &[f64]) -> f64 {
    let dev = Device::Cpu;
    let x = Tensor::from_vec(x0.to_vec(), (4, 5), &dev).unwrap();
    let w = Tensor::from_vec(w0.to_vec(), (3, 5), &dev).unwrap();
    loss(&x, &w).unwrap().to_scalar::<f64>().unwrap()
}

#[test]
fn gradients_match_finite_differences() {
    let x0: Vec<f64> = (0..4 * 5).map(|i| ((i * 37 % 11) as f64 - 5.0) / 10.0).collect();
    let w0: Vec<f64> = (0..3 * 5).map(|i| ((i * 23 % 7) as f64 - 3.0) / 8.0).collect();
    let [gx, gw] = backward(&x0, &w0, DType::F64);
    let [fx, fw] = backward(&x0, &w0, DType::F32);
    let h = 1e-5;
    for (which, got) in [(0, &gx), (1, &gw)] {
        for i in 0..got.len() {
            let at = |delta: f64| {
                let (mut x, mut w) = (x0.clone(), w0.clone());
                if which == 0 {
                    x[i] += delta
                } else {
                    w[i] += delta
                }
                value(&x, &w)
            };
            let want = (at(h) - at(-h)) / (2.0 * h);
            assert!(
                (got[i] - want).abs() <= 1e-6 * (1.0 + want.abs()),
                "input {which}, element {i}: {} vs {want}",
                got[i]
            );
        }
    }
    // The same graph in f32 (the cast's backward returns f64 gradients).
    for (a, b) in fx.iter().chain(&fw).zip(gx.iter().chain(&gw)) {
        assert!((a - b).abs() <= 1e-4 * (1.0 + b.abs()), "f32 {a} vs f64 {b}");
    }
}

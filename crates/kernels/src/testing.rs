//! Helpers for tests of these kernels and of the layers built on them.

use candle_core::{Tensor, Var};

/// max |t| over all elements (an f32 tensor).
pub fn max_abs(t: &Tensor) -> f32 {
    t.abs().unwrap().flatten_all().unwrap().max(0).unwrap().to_scalar::<f32>().unwrap()
}

/// max |a − b| over all elements (f32 tensors of one shape).
pub fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
    max_abs(&(a - b).unwrap())
}

/// A fused two-input op against its composite oracle on inputs `a`, `b`: the outputs and both inputs'
/// gradients (of Σ y ⊙ w, w random) have the same shapes and agree within `tol`. Panics otherwise.
pub fn assert_op2_matches(
    a: &Tensor,
    b: &Tensor,
    fused: impl Fn(&Tensor, &Tensor) -> candle_core::Result<Tensor>,
    composite: impl Fn(&Tensor, &Tensor) -> candle_core::Result<Tensor>,
    tol: f32,
) {
    let (a, b) = (Var::from_tensor(a).unwrap(), Var::from_tensor(b).unwrap());
    let shape = fused(a.as_tensor(), b.as_tensor()).unwrap().shape().clone();
    let w = Tensor::randn(0f32, 1.0, shape, a.device()).unwrap();
    let run = |op: &dyn Fn(&Tensor, &Tensor) -> candle_core::Result<Tensor>| {
        let y = op(a.as_tensor(), b.as_tensor()).unwrap();
        let grads = (&y * &w).unwrap().sum_all().unwrap().backward().unwrap();
        [y, grads.get(a.as_tensor()).unwrap().clone(), grads.get(b.as_tensor()).unwrap().clone()]
    };
    let names = ["output", "first input's gradient", "second input's gradient"];
    for ((x, y), what) in run(&fused).into_iter().zip(run(&composite)).zip(names) {
        assert_eq!(x.dims(), y.dims(), "{what}");
        let diff = max_abs_diff(&x, &y);
        assert!(diff < tol, "{what}: {diff}");
    }
}

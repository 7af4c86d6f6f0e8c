//! Small layers: RMSNorm and SwiGLU (method.md §3), with gradients through every op.
//!
//! candle-nn's `RmsNorm` runs a fused kernel that has no backward pass (`apply_op2_no_bwd`), so a
//! model trained with it silently gets no gradient through its norms; this RMSNorm is differentiable.

use candle_core::{Module, Tensor};
use candle_nn::VarBuilder;

use crate::error::Result;

/// RMSNorm over the last dimension with a learned gain: x / √(mean(x²) + ε) · g.
#[derive(Clone, Debug)]
pub struct RmsNorm {
    weight: Tensor,
    eps: f64,
}

impl RmsNorm {
    /// A gain of `size` ones under `vb` (`weight`).
    pub fn new(size: usize, eps: f64, vb: VarBuilder) -> Result<RmsNorm> {
        let weight = vb.get_with_hints(size, "weight", candle_nn::Init::Const(1.0))?;
        Ok(RmsNorm { weight, eps })
    }
}

impl Module for RmsNorm {
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        tssr_kernels::ops::rms_norm::rms_norm(x, &self.weight, self.eps)
    }
}

/// A linear layer y = x Wᵀ (+ b) over the last dimension. Inputs of any rank are flattened to one
/// 2-D matmul (candle's `Linear` broadcasts the weight over the batch instead, which is slower).
#[derive(Clone, Debug)]
pub struct Linear {
    weight: Tensor,
    bias: Option<Tensor>,
}

impl Linear {
    /// With a bias (PyTorch's default initialisation, as candle-nn's `linear`).
    pub fn new(d_in: usize, d_out: usize, vb: VarBuilder) -> Result<Linear> {
        let l = candle_nn::linear(d_in, d_out, vb)?;
        Ok(Linear { weight: l.weight().clone(), bias: l.bias().cloned() })
    }
    /// Without a bias.
    pub fn no_bias(d_in: usize, d_out: usize, vb: VarBuilder) -> Result<Linear> {
        let l = candle_nn::linear_no_bias(d_in, d_out, vb)?;
        Ok(Linear { weight: l.weight().clone(), bias: None })
    }
    /// Without a bias, all weights zero (a layer that adds nothing until trained).
    pub fn zeros(d_in: usize, d_out: usize, vb: VarBuilder) -> Result<Linear> {
        let weight = vb.get_with_hints((d_out, d_in), "weight", candle_nn::Init::Const(0.0))?;
        Ok(Linear { weight, bias: None })
    }
    /// `[d_out, d_in]`.
    pub fn weight(&self) -> &Tensor {
        &self.weight
    }
}

impl Module for Linear {
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let dims = x.dims();
        let d_in = dims[dims.len() - 1];
        let rows = x.elem_count() / d_in.max(1);
        let y = tssr_kernels::matmul::linear(&x.reshape((rows, d_in))?, &self.weight)?; // [rows, d_out]
        let y = match &self.bias {
            Some(b) => tssr_kernels::ops::bias::add_bias(&y, b)?,
            None => y,
        };
        let mut out = dims.to_vec();
        *out.last_mut().expect("rank ≥ 1") = self.weight.dim(0)?;
        y.reshape(out)
    }
}

/// SwiGLU feed-forward: down(silu(gate(x)) ⊙ up(x)).
#[derive(Clone, Debug)]
pub struct SwiGlu {
    gate: Linear,
    up: Linear,
    down: Linear,
}

impl SwiGlu {
    /// Width `d`, hidden width `hidden`, no biases.
    pub fn new(d: usize, hidden: usize, vb: VarBuilder) -> Result<SwiGlu> {
        Ok(SwiGlu {
            gate: Linear::no_bias(d, hidden, vb.pp("gate"))?,
            up: Linear::no_bias(d, hidden, vb.pp("up"))?,
            down: Linear::no_bias(hidden, d, vb.pp("down"))?,
        })
    }
}

impl Module for SwiGlu {
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        // Two projections rather than one fused [gate | up] split by `narrow`: candle's backward of
        // `narrow` pads each gradient back to the full width, which costs more than the second matmul saves.
        let g = self.gate.forward(x)?;
        let u = self.up.forward(x)?;
        self.down.forward(&tssr_kernels::ops::swiglu::swiglu(&g, &u)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device, Var};
    use candle_nn::VarMap;

    #[test]
    fn rms_norm_values_and_gradient() {
        let vm = VarMap::new();
        let vb = VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu);
        let n = RmsNorm::new(4, 1e-6, vb.pp("n")).unwrap();
        let x = Var::new(&[[1f32, 2., 3., 4.]], &Device::Cpu).unwrap();
        let y = n.forward(x.as_tensor()).unwrap();
        let rms = (30f32 / 4.0).sqrt();
        let got: Vec<f32> = y.flatten_all().unwrap().to_vec1().unwrap();
        for (g, w) in got.iter().zip([1., 2., 3., 4.]) {
            assert!((g - w / rms).abs() < 1e-5);
        }
        let grads = y.sqr().unwrap().sum_all().unwrap().backward().unwrap();
        assert!(grads.get(x.as_tensor()).is_some(), "RMSNorm must pass gradients to its input");
        assert!(grads.get(&vm.all_vars()[0]).is_some(), "and to its gain");
    }
}

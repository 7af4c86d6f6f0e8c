//! Small layers: RMSNorm and SwiGLU (method.md §3), with gradients through every op.
//!
//! candle-nn's `RmsNorm` runs a fused kernel that has no backward pass (`apply_op2_no_bwd`), so a
//! model trained with it silently gets no gradient through its norms; this RMSNorm is differentiable.

use candle_core::{DType, Module, Tensor, D};
use candle_nn::{Linear, VarBuilder};

use crate::error::Result;

/// RMSNorm over the last dimension with a learned gain: x / √(mean(x²) + ε) · g.
#[derive(Clone, Debug)]
pub struct RmsNorm {
    weight: Tensor,
    eps: f64,
}

impl RmsNorm {
    pub fn new(size: usize, eps: f64, vb: VarBuilder) -> Result<RmsNorm> {
        let weight = vb.get_with_hints(size, "weight", candle_nn::Init::Const(1.0))?;
        Ok(RmsNorm { weight, eps })
    }
}

impl Module for RmsNorm {
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let dtype = x.dtype();
        let x = if dtype == DType::F32 { x.clone() } else { x.to_dtype(DType::F32)? };
        let ms = x.sqr()?.mean_keepdim(D::Minus1)?;
        let y = x.broadcast_div(&(ms + self.eps)?.sqrt()?)?;
        y.to_dtype(dtype)?.broadcast_mul(&self.weight)
    }
}

/// SwiGLU feed-forward: down(silu(gate(x)) ⊙ up(x)), gate and up fused in one projection.
#[derive(Clone, Debug)]
pub struct SwiGlu {
    gate_up: Linear,
    down: Linear,
    hidden: usize,
}

impl SwiGlu {
    pub fn new(d: usize, hidden: usize, vb: VarBuilder) -> Result<SwiGlu> {
        Ok(SwiGlu {
            gate_up: candle_nn::linear_no_bias(d, 2 * hidden, vb.pp("gate_up"))?,
            down: candle_nn::linear_no_bias(hidden, d, vb.pp("down"))?,
            hidden,
        })
    }
}

impl Module for SwiGlu {
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let gu = self.gate_up.forward(x)?; // [.., 2·hidden]
        let g = gu.narrow(D::Minus1, 0, self.hidden)?;
        let u = gu.narrow(D::Minus1, self.hidden, self.hidden)?;
        self.down.forward(&(candle_nn::ops::silu(&g)? * u)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};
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

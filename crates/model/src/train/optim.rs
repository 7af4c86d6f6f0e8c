//! AdamW with a linear warm-up and global-norm gradient clipping (method.md §4.7), with state that a
//! checkpoint can hold, so a resumed run continues exactly.

use std::collections::BTreeMap;

use candle_core::backprop::GradStore;
use candle_core::{Tensor, Var};
use candle_nn::VarMap;

use crate::error::{ModelError, Result};
use tssr_kernels::ops::adamw::{self, AdamWStep};

/// Optimiser settings.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AdamWConfig {
    /// Peak learning rate (after the warm-up).
    pub lr: f64,
    /// β₁: decay of the first-moment (mean) estimate.
    pub beta1: f64,
    /// β₂: decay of the second-moment estimate.
    pub beta2: f64,
    /// ε added to the root of the second moment.
    pub eps: f64,
    /// Decoupled weight decay: each step scales the weights by 1 − lr · weight_decay.
    pub weight_decay: f64,
    /// Linear warm-up steps: lr · min(1, (step + 1) / warmup).
    pub warmup: u64,
    /// Global gradient-norm clip.
    pub clip: f64,
    /// An optional linear decay of the learning rate at the end of a run.
    #[serde(default)]
    pub cooldown: Option<Cooldown>,
}

/// The learning rate falls linearly from `lr` at step `start` to `lr · final_fraction` at step `end`
/// and stays there.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Cooldown {
    /// Last step at the full learning rate.
    pub start: u64,
    /// Step from which the learning rate stays at its final value.
    pub end: u64,
    /// Final learning rate as a fraction of `lr`.
    pub final_fraction: f64,
}

impl Cooldown {
    /// The factor on the learning rate at `step`.
    pub fn factor(&self, step: u64) -> f64 {
        if step <= self.start || self.end <= self.start {
            return if step > self.start { self.final_fraction } else { 1.0 };
        }
        let x = ((step - self.start) as f64 / (self.end - self.start) as f64).min(1.0);
        1.0 + (self.final_fraction - 1.0) * x
    }
}

impl Default for AdamWConfig {
    fn default() -> Self {
        AdamWConfig {
            lr: 1e-4,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.01,
            warmup: 1000,
            clip: 1.0,
            cooldown: None,
        }
    }
}

/// AdamW over the variables of a [`VarMap`] (in name order, so runs are reproducible).
pub struct AdamW {
    cfg: AdamWConfig,
    names: Vec<String>,
    vars: Vec<Var>,
    m: Vec<Var>,
    v: Vec<Var>,
    step: u64,
}

impl AdamW {
    /// An optimiser over every variable of `varmap`, moments zero, at step 0.
    pub fn new(varmap: &VarMap, cfg: AdamWConfig) -> Result<AdamW> {
        let data = varmap.data().lock().expect("varmap lock");
        let mut named: Vec<(String, Var)> = data.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
        named.sort_by(|a, b| a.0.cmp(&b.0));
        let zeros = |v: &Var| -> Result<Var> { Ok(Var::zeros(v.shape(), v.dtype(), v.device())?) };
        let m = named.iter().map(|(_, v)| zeros(v)).collect::<Result<_>>()?;
        let vv = named.iter().map(|(_, v)| zeros(v)).collect::<Result<_>>()?;
        let (names, vars) = named.into_iter().unzip();
        Ok(AdamW { cfg, names, vars, m, v: vv, step: 0 })
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// The learning rate of the next step: warm-up, then the optional cool-down.
    pub fn lr(&self) -> f64 {
        let w = self.cfg.warmup.max(1) as f64;
        let cool = self.cfg.cooldown.map_or(1.0, |c| c.factor(self.step));
        self.cfg.lr * ((self.step + 1) as f64 / w).min(1.0) * cool
    }

    /// Change the cool-down (e.g. when a resumed run is extended); nothing else may change.
    pub fn set_cooldown(&mut self, cooldown: Option<Cooldown>) {
        self.cfg.cooldown = cooldown;
    }

    /// One update from `grads`; returns the gradient norm before clipping.
    pub fn step(&mut self, grads: &GradStore) -> Result<f64> {
        let mut sq = 0.0f64;
        for var in &self.vars {
            if let Some(g) = grads.get(var.as_tensor()) {
                sq += match adamw::squared_norm(g)? {
                    Some(s) => s,
                    None => g.sqr()?.sum_all()?.to_dtype(candle_core::DType::F64)?.to_scalar::<f64>()?,
                };
            }
        }
        let norm = sq.sqrt();
        let clip = if norm > self.cfg.clip && norm > 0.0 { self.cfg.clip / norm } else { 1.0 };
        let lr = self.lr();
        self.step += 1;
        let c = self.cfg;
        let constants = AdamWStep {
            clip,
            beta1: c.beta1,
            beta2: c.beta2,
            bias1: 1.0 - c.beta1.powi(self.step as i32),
            bias2: 1.0 - c.beta2.powi(self.step as i32),
            eps: c.eps,
            lr,
            weight_decay: c.weight_decay,
        };
        for ((var, m), v) in self.vars.iter().zip(&self.m).zip(&self.v) {
            let Some(g) = grads.get(var.as_tensor()) else { continue };
            if adamw::applies(&[var.as_tensor(), m.as_tensor(), v.as_tensor(), g]) {
                adamw::update(var.as_tensor(), m.as_tensor(), v.as_tensor(), g, constants)?;
            } else {
                update_composite(var, m, v, g, constants)?;
            }
        }
        Ok(norm)
    }

    /// The moments as named tensors (`optim.m.<name>`, `optim.v.<name>`) for a checkpoint.
    pub fn state_tensors(&self) -> BTreeMap<String, Tensor> {
        let mut out = BTreeMap::new();
        for ((name, m), v) in self.names.iter().zip(&self.m).zip(&self.v) {
            out.insert(format!("{}m.{name}", Self::PREFIX), m.as_tensor().clone());
            out.insert(format!("{}v.{name}", Self::PREFIX), v.as_tensor().clone());
        }
        out
    }

    /// Name prefix of the optimiser state in a checkpoint.
    pub const PREFIX: &'static str = crate::checkpoint::OPTIMIZER_PREFIX;

    /// Restore moments and the step count saved by [`AdamW::state_tensors`].
    pub fn load_state(&mut self, tensors: &BTreeMap<String, Tensor>, step: u64) -> Result<()> {
        for ((name, m), v) in self.names.iter().zip(&self.m).zip(&self.v) {
            for (kind, var) in [("m", m), ("v", v)] {
                let key = format!("{}{kind}.{name}", Self::PREFIX);
                let t = tensors.get(&key).ok_or_else(|| {
                    ModelError::Input(format!("optimizer state {key} is missing from the checkpoint"))
                })?;
                var.set(t)?;
            }
        }
        self.step = step;
        Ok(())
    }
}

/// The AdamW update as candle ops, for devices and dtypes the fused kernel does not cover (and as its
/// test oracle): the same arithmetic as [`adamw::update`], op by op.
fn update_composite(theta: &Var, m: &Var, v: &Var, g: &Tensor, s: AdamWStep) -> Result<()> {
    let g = (g * s.clip)?;
    let m_new = ((m.as_tensor() * s.beta1)? + (&g * (1.0 - s.beta1))?)?;
    let v_new = ((v.as_tensor() * s.beta2)? + (g.sqr()? * (1.0 - s.beta2))?)?;
    let update = ((&m_new / s.bias1)? / ((&v_new / s.bias2)?.sqrt()? + s.eps)?)?;
    let theta_new = ((theta.as_tensor() * (1.0 - s.lr * s.weight_decay))? - (update * s.lr)?)?;
    m.set(&m_new)?;
    v.set(&v_new)?;
    theta.set(&theta_new)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The in-place kernel and the composite of candle ops give the same state, bit for bit, over
    /// several steps (sizes that do and do not fill the kernel's chunks).
    #[test]
    fn fused_update_equals_the_composite() {
        let dev = candle_core::Device::Cpu;
        for n in [1usize, 1000, 40_000] {
            let init = || Tensor::randn(0f32, 1f32, n, &dev).unwrap();
            let (t0, m0, v0) = (init(), (init() * 0.1).unwrap(), init().sqr().unwrap());
            let fused: Vec<Var> =
                [&t0, &m0, &v0].iter().map(|t| Var::from_tensor(&t.copy().unwrap()).unwrap()).collect();
            let oracle: Vec<Var> =
                [&t0, &m0, &v0].iter().map(|t| Var::from_tensor(&t.copy().unwrap()).unwrap()).collect();
            for step in 1..=3 {
                let g = (Tensor::randn(0f32, 1.0, n, &dev).unwrap() * 3.0).unwrap();
                let s = AdamWStep {
                    clip: 0.7,
                    beta1: 0.9,
                    beta2: 0.999,
                    bias1: 1.0 - 0.9f64.powi(step),
                    bias2: 1.0 - 0.999f64.powi(step),
                    eps: 1e-8,
                    lr: 1e-3,
                    weight_decay: 0.01,
                };
                assert!(adamw::applies(&[fused[0].as_tensor(), &g]));
                adamw::update(fused[0].as_tensor(), fused[1].as_tensor(), fused[2].as_tensor(), &g, s).unwrap();
                update_composite(&oracle[0], &oracle[1], &oracle[2], &g, s).unwrap();
                for (a, b) in fused.iter().zip(&oracle) {
                    let (a, b): (Vec<f32>, Vec<f32>) = (a.to_vec1().unwrap(), b.to_vec1().unwrap());
                    assert_eq!(a, b, "n = {n}, step {step}");
                }
            }
            let g = init();
            let want = g.sqr().unwrap().sum_all().unwrap().to_scalar::<f32>().unwrap() as f64;
            let got = adamw::squared_norm(&g).unwrap().unwrap();
            assert!((got - want).abs() <= 1e-5 * want, "{got} vs {want}");
        }
    }

    #[test]
    fn warm_up_then_cool_down() {
        let vm = VarMap::new();
        let cfg = AdamWConfig {
            lr: 1.0,
            warmup: 10,
            cooldown: Some(Cooldown { start: 100, end: 200, final_fraction: 0.1 }),
            ..Default::default()
        };
        let mut opt = AdamW::new(&vm, cfg).unwrap();
        let mut at = |step: u64| {
            opt.step = step;
            opt.lr()
        };
        assert!((at(0) - 0.1).abs() < 1e-12);
        assert_eq!(at(50), 1.0);
        assert_eq!(at(100), 1.0);
        assert!((at(150) - 0.55).abs() < 1e-12);
        assert!((at(200) - 0.1).abs() < 1e-12);
        assert!((at(10_000) - 0.1).abs() < 1e-12);
        // Settings saved before the field existed still load.
        let old = r#"{"lr":1e-4,"beta1":0.9,"beta2":0.999,"eps":1e-8,"weight_decay":0.01,"warmup":500,"clip":1.0}"#;
        assert_eq!(serde_json::from_str::<AdamWConfig>(old).unwrap().cooldown, None);
    }
}

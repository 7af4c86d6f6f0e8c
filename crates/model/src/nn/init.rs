//! Seeded weight initialisation. candle draws initial weights from an unseeded thread RNG on CPU; a
//! run here is reproducible, so each weight is drawn from a ChaCha8 stream keyed by the run's seed and
//! the weight's name (independent of construction order), with the distribution the layer asks for.

use std::sync::Mutex;

use candle_core::{DType, Device, Shape, Tensor, Var};
use candle_nn::init::{FanInOut, NormalOrUniform};
use candle_nn::var_builder::SimpleBackend;
use candle_nn::{Init, VarBuilder, VarMap};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::Config;
use crate::error::Result;
use crate::tssr::network::TssrNet;

struct Seeded<'a> {
    varmap: &'a VarMap,
    seed: u64,
    lock: Mutex<()>,
}

fn name_hash(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

/// `n` draws of the distribution `init` asks for over a tensor of `shape`.
fn draw(init: Init, shape: &Shape, rng: &mut ChaCha8Rng) -> Vec<f32> {
    let n = shape.elem_count();
    let normal = |rng: &mut ChaCha8Rng, mean: f64, std: f64| -> f32 {
        // Box–Muller.
        let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
        let u2: f64 = rng.random();
        (mean + std * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
    };
    match init {
        Init::Const(c) => vec![c as f32; n],
        Init::Uniform { lo, up } => (0..n).map(|_| rng.random_range(lo..up) as f32).collect(),
        Init::Randn { mean, stdev } => (0..n).map(|_| normal(rng, mean, stdev)).collect(),
        Init::Kaiming { dist, fan, non_linearity } => {
            let fan = match fan {
                FanInOut::FanIn | FanInOut::FanOut => fan.for_shape(shape),
            };
            let std = non_linearity.gain() / (fan.max(1) as f64).sqrt();
            match dist {
                NormalOrUniform::Uniform => {
                    let bound = 3f64.sqrt() * std;
                    (0..n).map(|_| rng.random_range(-bound..bound) as f32).collect()
                }
                NormalOrUniform::Normal => (0..n).map(|_| normal(rng, 0.0, std)).collect(),
            }
        }
    }
}

impl SimpleBackend for Seeded<'_> {
    fn get(&self, s: Shape, name: &str, h: Init, dtype: DType, dev: &Device) -> candle_core::Result<Tensor> {
        let _guard = self.lock.lock().expect("init lock");
        let mut data = self.varmap.data().lock().expect("varmap lock");
        if let Some(v) = data.get(name) {
            if v.shape() != &s {
                candle_core::bail!("{name}: asked with shape {s:?}, exists with {:?}", v.shape());
            }
            return Ok(v.as_tensor().clone());
        }
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ name_hash(name));
        let values = draw(h, &s, &mut rng);
        let var = Var::from_tensor(&Tensor::from_vec(values, s, dev)?.to_dtype(dtype)?)?;
        let t = var.as_tensor().clone();
        data.insert(name.to_string(), var);
        Ok(t)
    }
    fn get_unchecked(&self, name: &str, _dtype: DType, _dev: &Device) -> candle_core::Result<Tensor> {
        let data = self.varmap.data().lock().expect("varmap lock");
        match data.get(name) {
            Some(v) => Ok(v.as_tensor().clone()),
            None => candle_core::bail!("{name}: no such weight"),
        }
    }
    fn contains_tensor(&self, name: &str) -> bool {
        self.varmap.data().lock().expect("varmap lock").contains_key(name)
    }
}

/// A freshly initialised network for `cfg`, its weights drawn from `seed`: the same seed gives the
/// same weights on every machine.
pub fn seeded_network(cfg: &Config, seed: u64, device: &Device) -> Result<(VarMap, TssrNet)> {
    seeded(cfg, seed, device, TssrNet::new)
}

/// [`seeded_network`] for any network `build` makes from a config (e.g. [`crate::arch::Network::new`]).
pub fn seeded<N>(
    cfg: &Config,
    seed: u64,
    device: &Device,
    build: impl FnOnce(&Config, VarBuilder) -> Result<N>,
) -> Result<(VarMap, N)> {
    seeded_onto(VarMap::new(), cfg, seed, device, build)
}

/// [`seeded`] onto a varmap that may hold some weights already (fine-tuning): those are kept (their
/// shapes checked), the rest are drawn from `seed` as in a fresh network.
pub fn seeded_onto<N>(
    varmap: VarMap,
    cfg: &Config,
    seed: u64,
    device: &Device,
    build: impl FnOnce(&Config, VarBuilder) -> Result<N>,
) -> Result<(VarMap, N)> {
    let net = {
        let backend = Seeded { varmap: &varmap, seed, lock: Mutex::new(()) };
        let vb = VarBuilder::from_backend(Box::new(backend), DType::F32, device.clone());
        build(cfg, vb)?
    };
    Ok((varmap, net))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::checkpoint::varmap_tensors;
    use crate::test_util::max_abs_diff;

    #[test]
    fn the_same_seed_gives_the_same_weights_and_another_seed_does_not() {
        let cfg = Config::micro();
        let (a, _) = seeded_network(&cfg, 1, &Device::Cpu).unwrap();
        let (b, _) = seeded_network(&cfg, 1, &Device::Cpu).unwrap();
        let (c, _) = seeded_network(&cfg, 2, &Device::Cpu).unwrap();
        let (ta, tb, tc) = (varmap_tensors(&a), varmap_tensors(&b), varmap_tensors(&c));
        assert_eq!(ta.len(), crate::params::parameter_shapes(&cfg).unwrap().len());
        let mut differs = false;
        for (k, t) in &ta {
            assert_eq!(max_abs_diff(t, &tb[k]), 0.0, "{k}");
            differs |= max_abs_diff(t, &tc[k]) > 0.0;
        }
        assert!(differs);
        // Scale sanity: a Linear weight's spread is about 1/sqrt(fan_in).
        let (name, w) =
            ta.iter().find(|(k, t)| k.ends_with("weight") && t.rank() == 2 && t.dim(1).unwrap() >= 16).unwrap();
        let v: Vec<f32> = w.flatten_all().unwrap().to_vec1().unwrap();
        let std = (v.iter().map(|x| x * x).sum::<f32>() / v.len() as f32).sqrt();
        let fan_in = w.dim(1).unwrap() as f32;
        assert!(std > 0.2 / fan_in.sqrt() && std < 2.0 / fan_in.sqrt(), "{name}: std {std}, fan_in {fan_in}");
    }
}

//! Parameter shapes and counts of a config, computed by building the real network on a backend that
//! records shapes and allocates nothing (each weight is a broadcast scalar), so the count can never
//! drift from the model code.

use std::collections::BTreeMap;
use std::sync::Mutex;

use candle_core::{DType, Device, Shape, Tensor};
use candle_nn::var_builder::SimpleBackend;
use candle_nn::VarBuilder;

use crate::arch::Network;
use crate::config::Config;
use crate::error::Result;

#[derive(Default)]
struct ShapeRecorder {
    shapes: Mutex<BTreeMap<String, Vec<usize>>>,
}

impl SimpleBackend for &ShapeRecorder {
    fn get(
        &self,
        s: Shape,
        name: &str,
        _h: candle_nn::Init,
        dtype: DType,
        dev: &Device,
    ) -> candle_core::Result<Tensor> {
        self.shapes.lock().expect("recorder lock").insert(name.to_string(), s.dims().to_vec());
        Tensor::zeros((), dtype, dev)?.broadcast_as(s)
    }
    fn get_unchecked(&self, name: &str, _dtype: DType, _dev: &Device) -> candle_core::Result<Tensor> {
        candle_core::bail!("shape recorder: {name} has no known shape")
    }
    fn contains_tensor(&self, _name: &str) -> bool {
        false
    }
}

/// Every parameter of the network for `cfg`: name → shape (sorted by name).
pub fn parameter_shapes(cfg: &Config) -> Result<BTreeMap<String, Vec<usize>>> {
    let rec = ShapeRecorder::default();
    let vb = VarBuilder::from_backend(Box::new(&rec), DType::F32, Device::Cpu);
    Network::new(cfg, vb)?;
    Ok(rec.shapes.into_inner().expect("recorder lock"))
}

/// Parameter counts: the total and per part (the keys of `tssr info --json`'s `"params"`).
pub fn parameter_counts(cfg: &Config) -> Result<BTreeMap<String, usize>> {
    let mut parts: BTreeMap<String, usize> = BTreeMap::new();
    let mut total = 0;
    for (name, shape) in parameter_shapes(cfg)? {
        let n: usize = shape.iter().product();
        total += n;
        *parts.entry(part_of(&name).to_string()).or_default() += n;
    }
    parts.insert("total".into(), total);
    Ok(parts)
}

/// The part a parameter belongs to.
fn part_of(name: &str) -> &'static str {
    if name.starts_with("context.encoder") || name.starts_with("context.point_encoder") || name.starts_with("encoder.")
    {
        "encoder"
    } else if name.starts_with("blocks.") || name.starts_with("slot") || name.starts_with("norm") {
        "decoder" // the AR baseline
    } else if name.starts_with("context.") {
        "context_tokens"
    } else if name.starts_with("classifier") {
        "classifier"
    } else if name.starts_with("head") {
        "head"
    } else if name.starts_with("embed") || name.starts_with("signals") {
        "embed"
    } else {
        "hourglass"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tssr::network::TssrNet;
    use candle_nn::VarMap;

    #[test]
    fn recorded_counts_match_a_real_model() {
        let cfg = Config::tiny();
        let vm = VarMap::new();
        TssrNet::new(&cfg, VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu)).unwrap();
        let real: usize = vm.all_vars().iter().map(|v| v.elem_count()).sum();
        let counts = parameter_counts(&cfg).unwrap();
        assert_eq!(counts["total"], real);
        let parts: usize = counts.iter().filter(|(k, _)| *k != "total").map(|(_, v)| v).sum();
        assert_eq!(parts, real);
    }

    #[test]
    fn paper_preset_is_about_two_billion_without_allocating() {
        let total = parameter_counts(&Config::paper()).unwrap()["total"];
        assert!((1.7e9..2.4e9).contains(&(total as f64)), "{total}");
    }

    #[test]
    fn ablation_switches_change_the_parameters() {
        let full = parameter_counts(&Config::tiny()).unwrap()["total"];
        let no_level = parameter_counts(&Config { level_cross_attention: false, ..Config::tiny() }).unwrap()["total"];
        assert!(no_level < full);
    }
}

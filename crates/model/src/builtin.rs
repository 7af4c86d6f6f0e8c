//! The built-in model: `weights/tssr-tiny-v64.safetensors` (weights/README.md) embedded in the
//! library, so every artefact built from it (the `tssr` binary, the Python wheel, the Blender add-on's
//! binary) carries its model wherever it is copied or installed.

use std::path::Path;

use candle_core::{DType, Device};
use candle_nn::VarBuilder;

use crate::arch::Network;
use crate::checkpoint;
use crate::error::Result;
use crate::infer::Model;

/// The checkpoint's bytes (f32, 18 MB).
pub const WEIGHTS: &[u8] = include_bytes!("../../../weights/tssr-tiny-v64.safetensors");

/// How errors and logs name it.
pub const NAME: &str = "the built-in model (weights/tssr-tiny-v64.safetensors, embedded)";

impl Model {
    /// The built-in model, from the bytes embedded in the library.
    pub fn builtin(device: &Device) -> Result<Model> {
        let loaded = checkpoint::load_bytes(Path::new(NAME), WEIGHTS, device, &[checkpoint::OPTIMIZER_PREFIX])?;
        let net = Network::new(&loaded.config, VarBuilder::from_varmap(&loaded.varmap, DType::F32, device))?;
        Ok(Model::from_parts(net, loaded.metadata))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_model_is_the_committed_file() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../weights/tssr-tiny-v64.safetensors");
        assert_eq!(std::fs::read(path).unwrap(), WEIGHTS);
        let m = Model::builtin(&Device::Cpu).unwrap();
        assert_eq!(m.config().name, "tiny-v64");
        assert!(m.trained_steps().is_some());
    }
}

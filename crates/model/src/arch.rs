//! The network a config's [`Arch`] builds: the TSSR denoiser or the AR baseline. Training,
//! checkpoints and inference take either; each model-specific step dispatches here.

use candle_core::Device;
use candle_nn::VarBuilder;

use crate::ar::ArNet;
use crate::config::{Arch, Config};
use crate::error::Result;
use crate::tssr::network::TssrNet;

/// A network of either kind.
// One per loaded model, never in a collection: boxing the larger variant would buy nothing.
#[allow(clippy::large_enum_variant)]
pub enum Network {
    Tssr(TssrNet),
    Ar(ArNet),
}

impl Network {
    pub fn new(cfg: &Config, vb: VarBuilder) -> Result<Network> {
        Ok(match cfg.arch {
            Arch::Tssr => Network::Tssr(TssrNet::new(cfg, vb)?),
            Arch::Ar { .. } => Network::Ar(ArNet::new(cfg, vb)?),
        })
    }

    pub fn config(&self) -> &Config {
        match self {
            Network::Tssr(n) => n.config(),
            Network::Ar(n) => n.config(),
        }
    }

    pub fn device(&self) -> &Device {
        match self {
            Network::Tssr(n) => n.device(),
            Network::Ar(n) => n.device(),
        }
    }
}

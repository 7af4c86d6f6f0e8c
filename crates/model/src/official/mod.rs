//! The authors' released checkpoint (issue 14; official-format.md): its config files, its folder of
//! safetensors mapped onto tssr's network (the same code under the released [`crate::Wiring`]), and
//! the released sampler.

pub mod compare;
pub mod config;
pub mod fixture;
pub mod folder;
pub mod random;
pub mod replay;

pub use folder::{is_official_folder, read, Official};

use std::collections::BTreeMap;
use std::path::Path;

use candle_core::{DType, Device};

use crate::config::RopeSemantics;
use crate::error::Result;

/// What [`import`] wrote.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Imported {
    /// Weights written.
    pub tensors: usize,
    /// Their elements.
    pub parameters: usize,
    /// The network weights' dtype on disk in the released folder.
    pub source_dtype: String,
    /// The dtype written.
    pub dtype: String,
    /// Bytes written.
    pub bytes: u64,
}

/// `tssr import`: the released folder `dir` as a tssr checkpoint at `out` (atomically), with the
/// released config carried over and RoPE `semantics`, in `dtype` (`None`: the dtype the released
/// network was stored in, so nothing is lost or inflated).
pub fn import(dir: &Path, out: &Path, semantics: RopeSemantics, dtype: Option<DType>) -> Result<Imported> {
    let off = read(dir, semantics, &Device::Cpu)?;
    let dtype = dtype.unwrap_or(off.stored_dtype);
    let parameters = off.tensors.values().map(|t| t.elem_count()).sum();
    let tensors =
        off.tensors.into_iter().map(|(k, t)| Ok((k, t.to_dtype(dtype)?))).collect::<Result<BTreeMap<_, _>>>()?;
    let metadata = BTreeMap::from([
        ("imported_from".to_string(), dir.display().to_string()),
        ("imported_dtype".to_string(), format!("{:?}", off.stored_dtype).to_lowercase()),
    ]);
    crate::checkpoint::save(out, &off.config, &tensors, &metadata)?;
    Ok(Imported {
        tensors: tensors.len(),
        parameters,
        source_dtype: format!("{:?}", off.stored_dtype).to_lowercase(),
        dtype: format!("{dtype:?}").to_lowercase(),
        bytes: std::fs::metadata(out).map(|m| m.len()).unwrap_or(0),
    })
}

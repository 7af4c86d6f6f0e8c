//! A fixture folder in the layout of official-format.md §8: `official/` (the released checkpoint),
//! `inputs.safetensors`, `outputs.safetensors` (optional: what the official code computed) and
//! `manifest.json` (every tensor's file, shape and dtype). Tensors are read as typed values of any of
//! the dtypes the fixtures use, and written back in the dtype the manifest names.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use safetensors::{Dtype, SafeTensors};

use crate::error::{ModelError, Result};

/// A tensor's elements, widened to one of three element types (every fixture dtype fits one losslessly).
#[derive(Clone, Debug, PartialEq)]
pub enum Values {
    /// float32.
    F32(Vec<f32>),
    /// float64.
    F64(Vec<f64>),
    /// int64, int32, uint8 and bool.
    Int(Vec<i64>),
}

impl Values {
    /// The number of elements.
    pub fn len(&self) -> usize {
        match self {
            Values::F32(v) => v.len(),
            Values::F64(v) => v.len(),
            Values::Int(v) => v.len(),
        }
    }

    /// Whether there are no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The elements as f64 (exact for every variant's values in the fixtures' ranges).
    pub fn to_f64(&self) -> Vec<f64> {
        match self {
            Values::F32(v) => v.iter().map(|&x| x as f64).collect(),
            Values::F64(v) => v.clone(),
            Values::Int(v) => v.iter().map(|&x| x as f64).collect(),
        }
    }

    /// The integer elements, or an error naming `name` for a float tensor.
    pub fn ints(&self, name: &str) -> Result<&[i64]> {
        match self {
            Values::Int(v) => Ok(v),
            _ => Err(ModelError::Input(format!("{name}: expected an integer tensor"))),
        }
    }

    /// The elements in `dtype`'s little-endian bytes; an error names `name` where a value does not fit.
    pub fn to_bytes(&self, dtype: Dtype, name: &str) -> Result<Vec<u8>> {
        let wrong = || ModelError::Input(format!("{name}: cannot write {} values as {dtype:?}", self.kind()));
        let range = |lo: i64, hi: i64, v: &[i64]| -> Result<()> {
            match v.iter().find(|&&x| x < lo || x > hi) {
                Some(x) => Err(ModelError::Input(format!("{name}: {x} does not fit {dtype:?}"))),
                None => Ok(()),
            }
        };
        Ok(match (self, dtype) {
            (Values::F32(v), Dtype::F32) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            (Values::F32(v), Dtype::F64) => v.iter().flat_map(|&x| (x as f64).to_le_bytes()).collect(),
            (Values::F64(v), Dtype::F64) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            (Values::Int(v), Dtype::I64) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            (Values::Int(v), Dtype::I32) => {
                range(i32::MIN as i64, i32::MAX as i64, v)?;
                v.iter().flat_map(|&x| (x as i32).to_le_bytes()).collect()
            }
            (Values::Int(v), Dtype::U8 | Dtype::BOOL) => {
                range(0, if dtype == Dtype::BOOL { 1 } else { 255 }, v)?;
                v.iter().map(|&x| x as u8).collect()
            }
            _ => return Err(wrong()),
        })
    }

    fn kind(&self) -> &'static str {
        match self {
            Values::F32(_) => "float32",
            Values::F64(_) => "float64",
            Values::Int(_) => "integer",
        }
    }
}

/// The manifest's dtype names (numpy/torch spelling) → safetensors dtypes.
pub fn parse_dtype(name: &str) -> Option<Dtype> {
    Some(match name {
        "float32" => Dtype::F32,
        "float64" => Dtype::F64,
        "int64" => Dtype::I64,
        "int32" => Dtype::I32,
        "uint8" => Dtype::U8,
        "bool" => Dtype::BOOL,
        _ => return None,
    })
}

/// One manifest entry.
#[derive(Clone, Debug)]
pub struct Entry {
    /// The file that holds it (`inputs.safetensors` or `outputs.safetensors`).
    pub file: String,
    /// Its shape.
    pub shape: Vec<usize>,
    /// Its dtype.
    pub dtype: Dtype,
}

impl Entry {
    /// Whether the entry is one of the fixture's outputs (not an input).
    pub fn is_output(&self) -> bool {
        self.file != INPUTS
    }
}

/// The inputs' file name.
pub const INPUTS: &str = "inputs.safetensors";
/// The recorded outputs' file name.
pub const OUTPUTS: &str = "outputs.safetensors";

/// A safetensors file held in memory, read tensor by tensor.
pub struct Store {
    path: PathBuf,
    bytes: Vec<u8>,
}

impl Store {
    /// Read `path` (the whole file: fixtures are small) and check its header.
    pub fn open(path: &Path) -> Result<Store> {
        let bytes = std::fs::read(path).map_err(|error| ModelError::Io { path: path.display().to_string(), error })?;
        SafeTensors::deserialize(&bytes).map_err(|e| bad(path, e.to_string()))?;
        Ok(Store { path: path.to_path_buf(), bytes })
    }

    fn tensors(&self) -> SafeTensors<'_> {
        SafeTensors::deserialize(&self.bytes).expect("checked in open")
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether the file holds `name`.
    pub fn contains(&self, name: &str) -> bool {
        self.tensors().tensor(name).is_ok()
    }

    /// The tensor names.
    pub fn names(&self) -> Vec<String> {
        self.tensors().names().into_iter().map(str::to_owned).collect()
    }

    /// Tensor `name`: its shape, dtype and values.
    pub fn get(&self, name: &str) -> Result<(Vec<usize>, Dtype, Values)> {
        let st = self.tensors();
        let view = st.tensor(name).map_err(|_| bad(&self.path, format!("no tensor {name}")))?;
        let data = view.data();
        let values = match view.dtype() {
            Dtype::F32 => {
                Values::F32(data.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect())
            }
            Dtype::F64 => {
                Values::F64(data.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect())
            }
            Dtype::I64 => {
                Values::Int(data.chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().unwrap())).collect())
            }
            Dtype::I32 => {
                Values::Int(data.chunks_exact(4).map(|c| i32::from_le_bytes(c.try_into().unwrap()) as i64).collect())
            }
            Dtype::U8 | Dtype::BOOL => Values::Int(data.iter().map(|&b| b as i64).collect()),
            other => return Err(bad(&self.path, format!("{name}: dtype {other:?} is not one the fixtures use"))),
        };
        Ok((view.shape().to_vec(), view.dtype(), values))
    }
}

/// An open fixture folder.
pub struct Fixture {
    /// The folder.
    pub dir: PathBuf,
    /// Every tensor the manifest lists, by name.
    pub manifest: BTreeMap<String, Entry>,
    /// The manifest's `configs` (the released config files as the fixture saved them), if any.
    pub configs: serde_json::Value,
    /// `inputs.safetensors`.
    pub inputs: Store,
    /// `outputs.safetensors`, where present.
    pub outputs: Option<Store>,
}

impl Fixture {
    /// Open `dir`: `manifest.json` and `inputs.safetensors` must be there; `outputs.safetensors` may.
    pub fn open(dir: &Path) -> Result<Fixture> {
        let manifest_path = dir.join("manifest.json");
        let text = std::fs::read_to_string(&manifest_path)
            .map_err(|error| ModelError::Io { path: manifest_path.display().to_string(), error })?;
        let json: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(&manifest_path, e.to_string()))?;
        let tensors = json
            .get("tensors")
            .and_then(|t| t.as_object())
            .ok_or_else(|| bad(&manifest_path, "no \"tensors\" object"))?;
        let mut manifest = BTreeMap::new();
        for (name, e) in tensors {
            let field = |k: &str| e.get(k).ok_or_else(|| bad(&manifest_path, format!("tensors.{name}: no \"{k}\"")));
            let file = field("file")?.as_str().unwrap_or_default().to_string();
            if file != INPUTS && file != OUTPUTS {
                return Err(bad(
                    &manifest_path,
                    format!("tensors.{name}: file {file:?} is neither {INPUTS} nor {OUTPUTS}"),
                ));
            }
            let shape = field("shape")?
                .as_array()
                .and_then(|a| a.iter().map(|d| d.as_u64().map(|d| d as usize)).collect::<Option<Vec<_>>>())
                .ok_or_else(|| bad(&manifest_path, format!("tensors.{name}: shape is not a list of sizes")))?;
            let dtype_name = field("dtype")?.as_str().unwrap_or_default();
            let dtype = parse_dtype(dtype_name)
                .ok_or_else(|| bad(&manifest_path, format!("tensors.{name}: unknown dtype {dtype_name:?}")))?;
            manifest.insert(name.clone(), Entry { file, shape, dtype });
        }
        let inputs = Store::open(&dir.join(INPUTS))?;
        let outputs = match dir.join(OUTPUTS) {
            p if p.exists() => Some(Store::open(&p)?),
            _ => None,
        };
        let configs = json.get("configs").cloned().unwrap_or(serde_json::Value::Null);
        Ok(Fixture { dir: dir.to_path_buf(), manifest, configs, inputs, outputs })
    }

    /// The released checkpoint folder.
    pub fn checkpoint(&self) -> PathBuf {
        self.dir.join("official")
    }

    /// Where the manifest says `name` is kept, if it lists it.
    pub fn entry(&self, name: &str) -> Option<&Entry> {
        self.manifest.get(name)
    }

    /// A recorded tensor from the file the manifest names (an input, or a recorded RNG draw or
    /// trajectory kept with the outputs); an error names it and the file where it cannot be had.
    pub fn recorded(&self, name: &str) -> Result<(Vec<usize>, Values)> {
        let file = self.entry(name).map(|e| e.file.as_str()).unwrap_or(INPUTS);
        let store = match file {
            INPUTS => &self.inputs,
            _ => self.outputs.as_ref().ok_or_else(|| {
                bad(
                    &self.dir,
                    format!("{name} is kept in {OUTPUTS}, which is absent (the replay needs it as a recorded input)"),
                )
            })?,
        };
        let (shape, _, values) = store.get(name)?;
        Ok((shape, values))
    }

    /// Whether `name` can be had with [`Fixture::recorded`].
    pub fn has_recorded(&self, name: &str) -> bool {
        match self.entry(name).map(|e| e.file.as_str()) {
            Some(OUTPUTS) => self.outputs.as_ref().is_some_and(|s| s.contains(name)),
            _ => self.inputs.contains(name),
        }
    }
}

fn bad(path: &Path, problem: impl Into<String>) -> ModelError {
    ModelError::Checkpoint { path: path.display().to_string(), problem: problem.into() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_written_in_the_manifest_dtype_or_refused() {
        let v = Values::Int(vec![0, 63, 1]);
        assert_eq!(v.to_bytes(Dtype::U8, "x").unwrap(), [0, 63, 1]);
        assert_eq!(v.to_bytes(Dtype::I32, "x").unwrap().len(), 12);
        let e = Values::Int(vec![300]).to_bytes(Dtype::U8, "samp_x").unwrap_err().to_string();
        assert!(e.contains("samp_x") && e.contains("300"), "{e}");
        assert!(Values::F32(vec![0.5]).to_bytes(Dtype::I64, "y").is_err());
        assert_eq!(Values::F32(vec![0.5]).to_bytes(Dtype::F64, "y").unwrap(), 0.5f64.to_le_bytes());
        assert_eq!(parse_dtype("int64"), Some(Dtype::I64));
        assert_eq!(parse_dtype("complex64"), None);
    }
}

//! Checkpoints: safetensors with the config in the metadata. Loading checks names, shapes and the
//! config against the network the config builds, and says exactly what does not match.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::VarMap;

use crate::config::Config;
use crate::error::{ModelError, Result};
use crate::params::parameter_shapes;

/// Metadata key of the format marker.
const FORMAT_KEY: &str = "format";
const FORMAT: &str = "tssr-checkpoint-v1";
const CONFIG_KEY: &str = "config";

/// Metadata key of the training step a checkpoint was saved at (the trainer writes it).
pub(crate) const STEP_KEY: &str = "step";

/// The training step in a checkpoint's `metadata`, when it says.
pub(crate) fn trained_step(metadata: &BTreeMap<String, String>) -> Option<u64> {
    metadata.get(STEP_KEY).and_then(|s| s.parse().ok())
}

/// Name prefix of the optimiser state that a training checkpoint holds beside the weights.
pub const OPTIMIZER_PREFIX: &str = "optim.";

/// What a checkpoint file holds, read from its header only.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CheckpointInfo {
    /// The stored network config.
    pub config: Config,
    /// Other metadata (e.g. the training step), as stored.
    pub metadata: BTreeMap<String, String>,
    /// Tensors in the file.
    pub tensors: usize,
    /// Elements over all tensors (optimiser state included, if any).
    pub parameters: usize,
    /// File size in bytes.
    pub bytes: u64,
}

fn err(path: &Path, problem: impl Into<String>) -> ModelError {
    ModelError::Checkpoint { path: path.display().to_string(), problem: problem.into() }
}

/// Save `vars` (a model's weights, plus any extra tensors such as optimizer state) with `cfg` and
/// `metadata`, atomically.
pub fn save(
    path: &Path,
    cfg: &Config,
    tensors: &BTreeMap<String, Tensor>,
    metadata: &BTreeMap<String, String>,
) -> Result<()> {
    let mut info: HashMap<String, String> = metadata.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    info.insert(FORMAT_KEY.into(), FORMAT.into());
    info.insert(CONFIG_KEY.into(), serde_json::to_string(cfg).map_err(|e| err(path, e.to_string()))?);
    let contiguous: Vec<(String, Tensor)> =
        tensors.iter().map(|(k, t)| Ok((k.clone(), t.contiguous()?))).collect::<candle_core::Result<_>>()?;
    let bytes = safetensors::serialize(contiguous.iter().map(|(k, t)| (k.as_str(), t)), Some(info))
        .map_err(|e| err(path, format!("cannot serialise: {e}")))?;
    tssr_mesh::atomic::write_bytes_atomic(path, &bytes).map_err(|e| err(path, format!("cannot write: {e}")))
}

/// The model's weights of a varmap, by name.
pub fn varmap_tensors(vm: &VarMap) -> BTreeMap<String, Tensor> {
    let data = vm.data().lock().expect("varmap lock");
    data.iter().map(|(k, v)| (k.clone(), v.as_tensor().clone())).collect()
}

fn read_header(path: &Path, bytes: &[u8]) -> Result<(Config, BTreeMap<String, String>)> {
    let (_, meta) = safetensors::SafeTensors::read_metadata(bytes)
        .map_err(|e| err(path, format!("not a safetensors file ({e})")))?;
    let mut md: BTreeMap<String, String> = meta.metadata().clone().unwrap_or_default().into_iter().collect();
    match md.remove(FORMAT_KEY).as_deref() {
        Some(FORMAT) => {}
        Some(other) => return Err(err(path, format!("unknown checkpoint format {other:?} (expected {FORMAT})"))),
        None => return Err(err(path, "a safetensors file, but not a tssr checkpoint (no format metadata)")),
    }
    let cfg_json = md.remove(CONFIG_KEY).ok_or_else(|| err(path, "no config in the metadata"))?;
    let cfg = Config::from_str_any(&cfg_json).map_err(|e| err(path, format!("stored config: {e}")))?;
    Ok((cfg, md))
}

/// The file memory-mapped: a checkpoint of the released 2B model is 4–9 GB, and reading it into a
/// buffer before widening its tensors would hold it twice.
pub(crate) fn map(path: &Path) -> Result<memmap2::Mmap> {
    let f = std::fs::File::open(path).map_err(|e| err(path, format!("cannot read: {e}")))?;
    // SAFETY: opened read-only and only read while mapped; checkpoints are written by rename
    // (atomically), so a writer never changes the bytes of a mapped file.
    unsafe { memmap2::Mmap::map(&f) }.map_err(|e| err(path, format!("cannot map: {e}")))
}

/// The error for tensors that do not fit: `what`, then the first 12 problems and how many more.
fn mismatch(path: &Path, what: &str, mut problems: Vec<String>) -> ModelError {
    let n = problems.len();
    problems.truncate(12);
    let more = if n > 12 { format!(" (and {} more)", n - 12) } else { String::new() };
    err(path, format!("{what}: {}{more}", problems.join("; ")))
}

/// Describe a checkpoint (or the authors' released folder) without loading its tensors.
pub fn describe(path: &Path) -> Result<CheckpointInfo> {
    if path.is_dir() {
        return crate::official::folder::describe(path);
    }
    let bytes = map(path)?;
    let (config, metadata) = read_header(path, &bytes)?;
    let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| err(path, format!("corrupt: {e}")))?;
    let parameters = st.tensors().iter().map(|(_, v)| v.shape().iter().product::<usize>()).sum();
    Ok(CheckpointInfo { config, metadata, tensors: st.len(), parameters, bytes: bytes.len() as u64 })
}

/// A loaded checkpoint: its config, the model's weights as a [`VarMap`], the other tensors
/// (names not in the model, e.g. optimizer state) and the metadata.
pub struct Loaded {
    pub config: Config,
    pub varmap: VarMap,
    pub extra: BTreeMap<String, Tensor>,
    pub metadata: BTreeMap<String, String>,
}

/// Load a checkpoint, checking every model weight's name and shape against what its config builds.
/// Tensors whose names start with one of `extra_prefixes` are returned in [`Loaded::extra`].
pub fn load(path: &Path, device: &Device, extra_prefixes: &[&str]) -> Result<Loaded> {
    load_bytes(path, &map(path)?, device, extra_prefixes)
}

/// [`load`] of a checkpoint's bytes; `path` names it in errors.
pub fn load_bytes(path: &Path, bytes: &[u8], device: &Device, extra_prefixes: &[&str]) -> Result<Loaded> {
    let (config, metadata) = read_header(path, bytes)?;
    let tensors =
        candle_core::safetensors::load_buffer(bytes, device).map_err(|e| err(path, format!("corrupt: {e}")))?;
    let expected = parameter_shapes(&config)?;

    let mut problems = Vec::new();
    for (name, shape) in &expected {
        match tensors.get(name) {
            None => problems.push(format!("missing {name} {shape:?}")),
            Some(t) if t.dims() != shape.as_slice() => {
                problems.push(format!("{name} has shape {:?}, the config needs {shape:?}", t.dims()))
            }
            Some(t) if !matches!(t.dtype(), DType::F32 | DType::F16 | DType::BF16) => {
                problems.push(format!("{name} is {:?}, expected f32 (or f16 / bf16 weights)", t.dtype()))
            }
            _ => {}
        }
    }
    let mut extra = BTreeMap::new();
    for (name, t) in &tensors {
        if expected.contains_key(name) {
            continue;
        }
        if extra_prefixes.iter().any(|p| name.starts_with(p)) {
            extra.insert(name.clone(), t.clone());
        } else {
            problems.push(format!("unexpected tensor {name} {:?}", t.dims()));
        }
    }
    if !problems.is_empty() {
        return Err(mismatch(path, "does not match its config", problems));
    }
    let varmap = VarMap::new();
    {
        let mut data = varmap.data().lock().expect("varmap lock");
        for name in expected.keys() {
            // Half-precision exports are widened: the model computes in f32.
            data.insert(name.clone(), Var::from_tensor(&tensors[name].to_dtype(DType::F32)?)?);
        }
    }
    Ok(Loaded { config, varmap, extra, metadata })
}

/// The model weights of any checkpoint: an inference one, or a training one whose optimiser state
/// is skipped.
pub fn load_weights(path: &Path, device: &Device) -> Result<Loaded> {
    load(path, device, &[OPTIMIZER_PREFIX])
}

/// The model weights of checkpoint `path` as the start of a new run whose network (`cfg`) may have
/// parameters the checkpoint lacks (fine-tuning, `tssr train --init-from`): every weight of the
/// checkpoint must be one of `cfg`'s with the same shape; the names of `cfg`'s weights it lacks are
/// returned (they are drawn fresh by the caller). Optimiser state is dropped.
pub fn load_for_fine_tuning(path: &Path, cfg: &Config, device: &Device) -> Result<(VarMap, Vec<String>)> {
    let loaded = load_weights(path, device)?;
    let expected = parameter_shapes(cfg)?;
    let tensors = varmap_tensors(&loaded.varmap);
    let mut problems = Vec::new();
    for (name, t) in &tensors {
        match expected.get(name) {
            None => problems.push(format!("{name} is not a weight of the new config")),
            Some(shape) if shape.as_slice() != t.dims() => {
                problems.push(format!("{name} has shape {:?}, the new config needs {shape:?}", t.dims()))
            }
            _ => {}
        }
    }
    if !problems.is_empty() {
        return Err(mismatch(path, "cannot start the new config from it", problems));
    }
    let new = expected.keys().filter(|k| !tensors.contains_key(*k)).cloned().collect();
    Ok((loaded.varmap, new))
}

/// Write the model weights of checkpoint `src` (and its metadata) to `dst` as `dtype` (f32, or f16 /
/// bf16 at half the size; loading widens them to f32), dropping every other tensor (e.g. optimiser
/// state): an inference checkpoint. Returns the bytes written.
pub fn export_weights(src: &Path, dst: &Path, dtype: DType) -> Result<u64> {
    let loaded = load_weights(src, &Device::Cpu)?;
    let md: BTreeMap<String, String> =
        loaded.metadata.into_iter().filter(|(k, _)| k != FORMAT_KEY && k != CONFIG_KEY).collect();
    let tensors = varmap_tensors(&loaded.varmap)
        .into_iter()
        .map(|(k, t)| Ok((k, t.to_dtype(dtype)?)))
        .collect::<Result<BTreeMap<_, _>>>()?;
    save(dst, &loaded.config, &tensors, &md)?;
    Ok(std::fs::metadata(dst).map(|m| m.len()).unwrap_or(0))
}

/// Metadata key of an averaged checkpoint's sources ([`average_weights`]).
pub const AVERAGED_FROM_KEY: &str = "averaged_from";

/// One input of [`average_weights`], as recorded in the output's metadata.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AveragedFrom {
    /// The input's path, as given.
    pub path: String,
    /// Its training step, when its metadata says.
    pub step: Option<u64>,
}

/// Write the element-wise mean of the model weights of `srcs` to `dst`, an inference checkpoint
/// (checkpoint averaging, a uniform "model soup": Wortsman et al. 2022, weights of one lineage
/// averaged; ours, not the paper's). Every input must hold the same config; optimiser state is
/// dropped; f16/bf16 inputs are widened and the sum is taken in f32 in the inputs' order (no wider copy
/// of a large network is held). The metadata is
/// the last input's (its training settings, so `tssr validate` rebuilds that run's shapes) plus
/// [`AVERAGED_FROM_KEY`]: each input's path (as given) and step, in order. Returns those.
pub fn average_weights(srcs: &[&Path], dst: &Path) -> Result<Vec<AveragedFrom>> {
    let Some((&first, rest)) = srcs.split_first() else {
        return Err(ModelError::Input("averaging needs at least one checkpoint".into()));
    };
    let from =
        |path: &Path, l: &Loaded| AveragedFrom { path: path.display().to_string(), step: trained_step(&l.metadata) };
    let base = load_weights(first, &Device::Cpu)?;
    let mut sum = varmap_tensors(&base.varmap);
    let mut sources = vec![from(first, &base)];
    let mut metadata = base.metadata.clone();
    for &path in rest {
        let l = load_weights(path, &Device::Cpu)?;
        if l.config != base.config {
            let fields = config_differences(&base.config, &l.config);
            return Err(err(
                path,
                format!(
                    "its config differs from {}'s ({}): only one network's weights average",
                    first.display(),
                    fields
                ),
            ));
        }
        for (k, t) in varmap_tensors(&l.varmap) {
            let acc = sum.get_mut(&k).expect("the same config has the same weights");
            *acc = (&*acc + t)?;
        }
        sources.push(from(path, &l));
        metadata = l.metadata;
    }
    let n = srcs.len() as f64;
    let mean = sum.into_iter().map(|(k, t)| Ok((k, (t / n)?))).collect::<Result<_>>()?;
    metadata.insert(AVERAGED_FROM_KEY.into(), serde_json::to_string(&sources).expect("sources serialise"));
    save(dst, &base.config, &mean, &metadata)?;
    Ok(sources)
}

/// The top-level config fields in which `a` and `b` differ, comma-separated.
fn config_differences(a: &Config, b: &Config) -> String {
    let (a, b) = (serde_json::to_value(a), serde_json::to_value(b));
    let (Ok(serde_json::Value::Object(a)), Ok(serde_json::Value::Object(b))) = (a, b) else {
        return "the stored configs".into();
    };
    let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
    keys.into_iter().filter(|k| a.get(*k) != b.get(*k)).map(|k| k.as_str()).collect::<Vec<_>>().join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::max_abs_diff;
    use crate::tssr::network::TssrNet;
    use candle_nn::VarBuilder;

    fn tiny() -> Config {
        Config::micro()
    }

    fn saved(dir: &Path) -> (std::path::PathBuf, VarMap) {
        let vm = VarMap::new();
        TssrNet::new(&tiny(), VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu)).unwrap();
        let p = dir.join("m.safetensors");
        let md = BTreeMap::from([("step".to_string(), "7".to_string())]);
        save(&p, &tiny(), &varmap_tensors(&vm), &md).unwrap();
        (p, vm)
    }

    #[test]
    fn round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let (p, vm) = saved(dir.path());
        let l = load(&p, &Device::Cpu, &[]).unwrap();
        assert_eq!(l.config, tiny());
        assert_eq!(l.metadata["step"], "7");
        for (k, t) in varmap_tensors(&vm) {
            let u = &varmap_tensors(&l.varmap)[&k];
            let diff: f32 = (t - u).unwrap().abs().unwrap().sum_all().unwrap().to_scalar().unwrap();
            assert_eq!(diff, 0.0, "{k}");
        }
        let info = describe(&p).unwrap();
        assert_eq!(info.tensors, vm.all_vars().len());
    }

    #[test]
    fn export_keeps_weights_and_metadata_and_drops_the_rest() {
        let dir = tempfile::tempdir().unwrap();
        let (_, vm) = saved(dir.path());
        let mut with_state = varmap_tensors(&vm);
        with_state.insert("optim.m.x".into(), Tensor::zeros(3, DType::F32, &Device::Cpu).unwrap());
        let (src, dst) = (dir.path().join("train.safetensors"), dir.path().join("w.safetensors"));
        save(&src, &tiny(), &with_state, &BTreeMap::from([("step".to_string(), "9".to_string())])).unwrap();
        export_weights(&src, &dst, DType::F32).unwrap();
        let l = load(&dst, &Device::Cpu, &[]).unwrap();
        assert!(l.extra.is_empty());
        assert_eq!(l.metadata["step"], "9");
        assert_eq!(varmap_tensors(&l.varmap).len(), vm.all_vars().len());
    }

    /// f16 exports are half the size and load back as f32 within f16 rounding.
    #[test]
    fn half_precision_exports_load_as_f32() {
        let dir = tempfile::tempdir().unwrap();
        let (src, vm) = saved(dir.path());
        let (full, half) = (dir.path().join("f32.safetensors"), dir.path().join("f16.safetensors"));
        let n32 = export_weights(&src, &full, DType::F32).unwrap();
        let n16 = export_weights(&src, &half, DType::F16).unwrap();
        assert!((n16 as f64) < 0.55 * n32 as f64, "{n16} vs {n32} bytes");
        let l = load(&half, &Device::Cpu, &[]).unwrap();
        for (k, t) in varmap_tensors(&vm) {
            let u = &varmap_tensors(&l.varmap)[&k];
            assert_eq!(u.dtype(), DType::F32, "{k}");
            let err: f32 = (&t - u).unwrap().abs().unwrap().flatten_all().unwrap().max(0).unwrap().to_scalar().unwrap();
            assert!(err <= 1e-2, "{k}: {err}");
        }
    }

    #[test]
    fn mismatches_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let (_, vm) = saved(dir.path());
        // A checkpoint whose config says a wider model: every shape mismatches.
        let mut tensors = varmap_tensors(&vm);
        let wide = Config { d_model: 64, ctx_dim: 64, ..tiny() };
        let q = dir.path().join("wide.safetensors");
        save(&q, &wide, &tensors, &BTreeMap::new()).unwrap();
        let e = load(&q, &Device::Cpu, &[]).err().unwrap().to_string();
        assert!(e.contains("wide.safetensors") && e.contains("the config needs"), "{e}");
        // Missing and unexpected names.
        let (k, t) = tensors.pop_first().unwrap();
        tensors.insert("bogus.weight".into(), t);
        let r = dir.path().join("renamed.safetensors");
        save(&r, &tiny(), &tensors, &BTreeMap::new()).unwrap();
        let e = load(&r, &Device::Cpu, &[]).err().unwrap().to_string();
        assert!(e.contains(&format!("missing {k}")) && e.contains("unexpected tensor bogus.weight"), "{e}");
    }

    #[test]
    fn extra_tensors_under_a_prefix_are_returned() {
        let dir = tempfile::tempdir().unwrap();
        let (_, vm) = saved(dir.path());
        let mut tensors = varmap_tensors(&vm);
        tensors.insert("optim.m.x".into(), Tensor::ones(3, DType::F32, &Device::Cpu).unwrap());
        let p = dir.path().join("with_optim.safetensors");
        save(&p, &tiny(), &tensors, &BTreeMap::new()).unwrap();
        assert!(load(&p, &Device::Cpu, &[]).is_err(), "unexpected without the prefix");
        let l = load(&p, &Device::Cpu, &["optim."]).unwrap();
        assert_eq!(l.extra.keys().collect::<Vec<_>>(), ["optim.m.x"]);
    }

    #[test]
    fn corrupt_files_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let (p, _) = saved(dir.path());
        let bytes = std::fs::read(&p).unwrap();
        let cases: [(&str, Vec<u8>); 3] = [
            ("garbage", b"hello world, not a checkpoint".to_vec()),
            ("truncated", bytes[..bytes.len() / 2].to_vec()),
            ("empty", Vec::new()),
        ];
        for (name, b) in cases {
            let q = dir.path().join(name);
            std::fs::write(&q, b).unwrap();
            let e = load(&q, &Device::Cpu, &[]).err().expect(name).to_string();
            assert!(e.contains(name), "{e}");
        }
        let plain = dir.path().join("plain.safetensors");
        candle_core::safetensors::save(
            &HashMap::from([("x", Tensor::zeros(3, DType::F32, &Device::Cpu).unwrap())]),
            &plain,
        )
        .unwrap();
        assert!(load(&plain, &Device::Cpu, &[]).err().unwrap().to_string().contains("not a tssr checkpoint"));
    }

    /// The average of two checkpoints is their element-wise mean, with optimiser state and f16
    /// storage undone, the last input's metadata and the sources recorded; an average of one is the
    /// input itself.
    #[test]
    fn average_is_the_element_wise_mean() {
        let dir = tempfile::tempdir().unwrap();
        let dev = Device::Cpu;
        let net = |seed: u64| {
            let (vm, _) = crate::nn::init::seeded(&tiny(), seed, &dev, TssrNet::new).unwrap();
            vm
        };
        let (a, b) = (net(1), net(2));
        let (pa, pb) = (dir.path().join("a.safetensors"), dir.path().join("b.safetensors"));
        let mut with_state = varmap_tensors(&a);
        with_state.insert("optim.m.x".into(), Tensor::ones(3, DType::F32, &dev).unwrap());
        save(&pa, &tiny(), &with_state, &BTreeMap::from([("step".into(), "3".into())])).unwrap();
        let half: BTreeMap<_, _> =
            varmap_tensors(&b).into_iter().map(|(k, t)| (k, t.to_dtype(DType::F16).unwrap())).collect();
        save(&pb, &tiny(), &half, &BTreeMap::from([("step".into(), "5".into()), ("x".into(), "y".into())])).unwrap();
        let out = dir.path().join("avg.safetensors");
        let sources = average_weights(&[&pa, &pb], &out).unwrap();
        assert_eq!(
            sources,
            [
                AveragedFrom { path: pa.display().to_string(), step: Some(3) },
                AveragedFrom { path: pb.display().to_string(), step: Some(5) }
            ]
        );
        let l = load(&out, &dev, &[]).unwrap();
        assert_eq!((l.metadata["step"].as_str(), l.metadata["x"].as_str()), ("5", "y"));
        let recorded: Vec<AveragedFrom> = serde_json::from_str(&l.metadata[AVERAGED_FROM_KEY]).unwrap();
        assert_eq!(recorded, sources);
        let (ta, tb, tm) = (varmap_tensors(&a), varmap_tensors(&b), varmap_tensors(&l.varmap));
        let mut moved = 0;
        for (k, m) in &tm {
            let b16 = tb[k].to_dtype(DType::F16).unwrap().to_dtype(DType::F32).unwrap();
            let want = ((&ta[k] + b16).unwrap() / 2.0).unwrap();
            assert!(max_abs_diff(m, &want) <= 1e-7, "{k}");
            moved += usize::from(max_abs_diff(m, &ta[k]) > 0.0);
        }
        assert!(moved > tm.len() / 2, "the inputs differ, so most means differ from either");
        let one = dir.path().join("one.safetensors");
        average_weights(&[&pa], &one).unwrap();
        for (k, t) in varmap_tensors(&load(&one, &dev, &[]).unwrap().varmap) {
            assert_eq!(max_abs_diff(&t, &ta[&k]), 0.0, "{k}");
        }
    }

    #[test]
    fn average_refuses_different_networks_and_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let (p, _) = saved(dir.path());
        let wide = Config { d_model: 64, ctx_dim: 64, ..tiny() };
        let vm = VarMap::new();
        TssrNet::new(&wide, VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu)).unwrap();
        let q = dir.path().join("wide.safetensors");
        save(&q, &wide, &varmap_tensors(&vm), &BTreeMap::new()).unwrap();
        let out = dir.path().join("avg.safetensors");
        let e = average_weights(&[&p, &q], &out).err().unwrap().to_string();
        assert!(e.contains("wide.safetensors") && e.contains("d_model") && e.contains("ctx_dim"), "{e}");
        assert!(!out.exists(), "nothing written");
        let e = average_weights(&[&p, &dir.path().join("absent.safetensors")], &out).err().unwrap().to_string();
        assert!(e.contains("absent.safetensors"), "{e}");
        assert!(average_weights(&[], &out).is_err());
    }
}

//! Reading the released checkpoint folder (official-format.md §1–2): the diffusers layout, single or
//! sharded safetensors in F32/F16/BF16, the released tensor names mapped onto tssr's network, and the
//! per-head permutation that turns the released interleaved RoPE pairs into tssr's half layout.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use candle_core::safetensors::Load;
use candle_core::{DType, Device, Tensor};

use crate::config::{Config, RopeSemantics};
use crate::error::{ModelError, Result};
use crate::nn::michelangelo::MichelangeloConfig;
use crate::official::config::{read_json, translate, MeshtronConfig, TokenizerConfig};
use crate::params::parameter_shapes;

/// The released components (§1.1).
pub(crate) const NET: &str = "meshtron_net";
pub(crate) const ENCODER: &str = "point_encoder";
pub(crate) const TOKENIZER: &str = "tokenizer";
pub(crate) const WEIGHTS: &str = "diffusion_pytorch_model.safetensors";

fn bad(path: &Path, problem: impl Into<String>) -> ModelError {
    ModelError::Checkpoint { path: path.display().to_string(), problem: problem.into() }
}

/// Whether `dir` looks like a released checkpoint folder (it has `meshtron_net/config.json`).
pub fn is_official_folder(dir: &Path) -> bool {
    dir.join(NET).join("config.json").is_file()
}

/// A released checkpoint read into tssr's network: the translated config and every weight under
/// tssr's name, in f32.
pub struct Official {
    /// The tssr config (the released wiring).
    pub config: Config,
    /// The weights by tssr name.
    pub tensors: BTreeMap<String, Tensor>,
    /// The dtype the network's weights had on disk.
    pub stored_dtype: DType,
}

/// Read the released folder `dir` with RoPE `semantics`, checking every tensor's name and shape
/// against the network its config builds.
pub fn read(dir: &Path, semantics: RopeSemantics, device: &Device) -> Result<Official> {
    let config = read_config(dir, semantics)?;
    let hd = config.head_dim();
    let expected = parameter_shapes(&config)?;
    let mut tensors = BTreeMap::new();
    let mut problems = Vec::new();
    let mut stored_dtype = DType::F32;
    for (part, prefix) in [(NET, ""), (ENCODER, "context.point_encoder.")] {
        for file in weight_files(&dir.join(part))? {
            let mmap = crate::checkpoint::map(&file)?;
            let st = safetensors::SafeTensors::deserialize(&mmap).map_err(|e| bad(&file, format!("corrupt: {e}")))?;
            for (name, view) in st.tensors() {
                let Some(ours) = tssr_name(part, &name).map(|n| format!("{prefix}{n}")) else { continue };
                let Some(shape) = expected.get(&ours) else {
                    problems.push(format!("unexpected tensor {part}/{name} {:?}", view.shape()));
                    continue;
                };
                if view.shape() != shape.as_slice() {
                    problems.push(format!("{part}/{name} has shape {:?}, the config needs {shape:?}", view.shape()));
                    continue;
                }
                let t = match view.dtype() {
                    safetensors::Dtype::F32 | safetensors::Dtype::F16 | safetensors::Dtype::BF16 => {
                        view.load(device).map_err(|e| bad(&file, format!("{name}: {e}")))?
                    }
                    other => {
                        problems.push(format!("{part}/{name} is {other:?}, expected F32, F16 or BF16"));
                        continue;
                    }
                };
                if part == NET {
                    stored_dtype = t.dtype();
                }
                let t = t.to_dtype(DType::F32)?;
                let t = if rotates(&name) { interleaved_to_half(&t, hd)? } else { t };
                tensors.insert(ours, t);
                release_pages(&mmap, view.data());
            }
        }
    }
    for (name, shape) in &expected {
        if !tensors.contains_key(name) {
            problems.push(format!("missing {} {shape:?}", released_name(name)));
        }
    }
    if !problems.is_empty() {
        let n = problems.len();
        problems.truncate(12);
        let more = if n > 12 { format!(" (and {} more)", n - 12) } else { String::new() };
        return Err(bad(dir, format!("does not match its config: {}{more}", problems.join("; "))));
    }
    Ok(Official { config, tensors, stored_dtype })
}

/// Hand the mapped pages of a tensor already copied out back to the OS, so that loading a 2B
/// checkpoint holds its f32 weights, not those and the file's pages too (13.6 → 9 GB at the peak).
fn release_pages(mmap: &memmap2::Mmap, data: &[u8]) {
    let offset = data.as_ptr() as usize - mmap.as_ptr() as usize;
    // SAFETY: the map is read-only and its file is never written while mapped (checkpoints are
    // replaced by rename), so a page dropped here and touched again is read back from the file with
    // the same bytes; nothing holds a reference into it that expects other contents. Failure is
    // harmless (the pages stay until the map is dropped).
    let _ = unsafe { mmap.unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, offset, data.len()) };
}

/// The tssr config of the released folder `dir` (its three config files), with RoPE `semantics`.
pub fn read_config(dir: &Path, semantics: RopeSemantics) -> Result<Config> {
    if !dir.is_dir() {
        return Err(bad(
            dir,
            "not a folder (a released checkpoint is a folder with meshtron_net/, point_encoder/, tokenizer/)",
        ));
    }
    for part in [NET, ENCODER] {
        let c = dir.join(part).join("config.json");
        if !c.is_file() {
            return Err(bad(
                &c,
                "missing: not a released TSSR checkpoint folder (meshtron_net/, point_encoder/, tokenizer/)",
            ));
        }
    }
    let tok_path = dir.join(TOKENIZER).join("tokenizer_config.json");
    if !tok_path.is_file() {
        return Err(bad(&tok_path, "missing: the released folder's tokenizer config"));
    }
    let net_path = dir.join(NET).join("config.json");
    let net: MeshtronConfig = read_json(&net_path)?;
    let encoder_path = dir.join(ENCODER).join("config.json");
    let text = std::fs::read_to_string(&encoder_path).map_err(|e| bad(&encoder_path, format!("cannot read: {e}")))?;
    let encoder = MichelangeloConfig::from_json(&text).map_err(|e| bad(&encoder_path, e.to_string()))?;
    let tokenizer: TokenizerConfig = read_json(&tok_path)?;
    translate(&net_path, &net, &encoder, &tokenizer, semantics)
}

/// What the released folder `dir` holds, from its config files and safetensors headers only.
pub fn describe(dir: &Path) -> Result<crate::checkpoint::CheckpointInfo> {
    let config = read_config(dir, RopeSemantics::Rotation)?;
    let (mut tensors, mut parameters, mut bytes) = (0, 0, 0);
    let mut metadata = BTreeMap::from([("released_folder".to_string(), dir.display().to_string())]);
    for part in [NET, ENCODER] {
        // The released parameter count of each part, as §2 counts it: real tensors, with the complex
        // RoPE tables (recomputed, never loaded) said apart.
        let (mut real, mut complex, mut n, mut n_complex) = (0usize, 0usize, 0usize, 0usize);
        for file in weight_files(&dir.join(part))? {
            let mmap = crate::checkpoint::map(&file)?;
            let (_, meta) =
                safetensors::SafeTensors::read_metadata(&mmap).map_err(|e| bad(&file, format!("corrupt: {e}")))?;
            for t in meta.tensors().values() {
                let count = t.shape.iter().product::<usize>();
                if t.dtype == safetensors::Dtype::C64 {
                    complex += count;
                    n_complex += 1;
                } else {
                    real += count;
                    n += 1;
                }
            }
            bytes += mmap.len() as u64;
        }
        tensors += n + n_complex;
        parameters += real + complex;
        let complex = match n_complex {
            0 => String::new(),
            _ => format!(" + {complex} complex in {n_complex} RoPE tables (recomputed, not loaded)"),
        };
        metadata.insert(format!("{part}_parameters"), format!("{real} real in {n} tensors{complex}"));
    }
    Ok(crate::checkpoint::CheckpointInfo { config, metadata, tensors, parameters, bytes })
}

/// The weight files of a component: one safetensors file, or the shards its index names (§1.1).
fn weight_files(part: &Path) -> Result<Vec<PathBuf>> {
    let single = part.join(WEIGHTS);
    if single.is_file() {
        return Ok(vec![single]);
    }
    let index = part.join(format!("{WEIGHTS}.index.json"));
    if !index.is_file() {
        return Err(bad(part, format!("neither {WEIGHTS} nor {WEIGHTS}.index.json is there")));
    }
    #[derive(serde::Deserialize)]
    struct Index {
        weight_map: BTreeMap<String, String>,
    }
    let idx: Index = read_json(&index)?;
    let mut files: Vec<String> = idx.weight_map.into_values().collect();
    files.sort();
    files.dedup();
    files
        .into_iter()
        .map(|f| {
            let p = part.join(&f);
            if p.is_file() {
                Ok(p)
            } else {
                Err(bad(&index, format!("names the shard {f}, which is missing")))
            }
        })
        .collect()
}

/// Stack prefixes: the released name, tssr's name (§2.1).
const STACKS: [(&str, &str); 5] = [
    ("hourglass_transformer.valley_transformer.valley_transformer.", "face."),
    ("hourglass_transformer.valley_transformer.pre_transformer.", "vert_down."),
    ("hourglass_transformer.valley_transformer.post_transformer.", "vert_up."),
    ("hourglass_transformer.pre_transformer.", "tok_down."),
    ("hourglass_transformer.post_transformer.", "tok_up."),
];

/// Down/up projections.
const RESAMPLE: [(&str, &str); 4] = [
    ("hourglass_transformer.valley_transformer.downsample.proj.", "down2."),
    ("hourglass_transformer.valley_transformer.upsample.proj.", "up2."),
    ("hourglass_transformer.downsample.proj.", "down1."),
    ("hourglass_transformer.upsample.proj.", "up1."),
];

/// Block members (§3.7): released, tssr.
const BLOCK: [(&str, &str); 16] = [
    ("norm1.", "n1."),
    ("attn1.", "attn."),
    ("norm3.", "n2."),
    ("attn3.", "level."),
    ("norm2.", "n3."),
    ("attn2.", "cond."),
    ("ffn_norm.", "n4."),
    ("feed_forward.w1.", "ffn.gate."),
    ("feed_forward.w3.", "ffn.up."),
    ("feed_forward.w2.", "ffn.down."),
    ("to_q.", "q."),
    ("to_k.", "k."),
    ("to_v.", "v."),
    ("to_out.", "out."),
    ("norm_q.", "q_norm."),
    ("norm_k.", "k_norm."),
];

/// Top-level names.
const TOP: [(&str, &str); 5] = [
    ("token_emb.", "embed."),
    ("to_logits.", "head."),
    ("to_acc.0.", "classifier.0."),
    ("to_acc.2.", "classifier.1."),
    ("to_acc.4.", "classifier.2."),
];

/// tssr's name of a released tensor of component `part`, or `None` for the tensors inference skips:
/// the RoPE tables (recomputed), `null_condition` and the occupancy decoder (unused, §1.5).
fn tssr_name(part: &str, name: &str) -> Option<String> {
    if part == ENCODER {
        return (!name.starts_with("decoder.")).then(|| name.to_string());
    }
    if name.starts_with("freqs_cis.") || name == "null_condition" {
        return None;
    }
    for (from, to) in TOP {
        if let Some(rest) = name.strip_prefix(from) {
            return Some(format!("{to}{rest}"));
        }
    }
    for (from, to) in RESAMPLE {
        if let Some(rest) = name.strip_prefix(from) {
            return Some(format!("{to}{rest}"));
        }
    }
    for (from, to) in STACKS {
        if let Some(rest) = name.strip_prefix(from) {
            let rest = rest.strip_prefix("layers.").map(|r| format!("blocks.{r}")).unwrap_or(rest.to_string());
            let mut out = String::new();
            let mut rest = rest.as_str();
            // blocks.{i}. then up to two member levels (attn1. then to_q.).
            if let Some(r) = rest.strip_prefix("blocks.") {
                let (i, r) = r.split_once('.').unwrap_or((r, ""));
                out.push_str(&format!("blocks.{i}."));
                rest = r;
                for _ in 0..2 {
                    if let Some((f, t)) = BLOCK.iter().find(|(f, _)| rest.starts_with(f)) {
                        out.push_str(t);
                        rest = &rest[f.len()..];
                    }
                }
            }
            out.push_str(rest);
            return Some(format!("{to}{out}"));
        }
    }
    // The flag and time embeddings keep their released names under `context.`.
    Some(format!("context.{name}"))
}

/// The released name of a tssr weight (for error messages).
pub(crate) fn released_name(ours: &str) -> String {
    if let Some(rest) = ours.strip_prefix("context.point_encoder.") {
        return format!("{ENCODER}/{rest}");
    }
    let mut s = ours.strip_prefix("context.").unwrap_or(ours).to_string();
    let swap = |s: &str, table: &[(&str, &str)]| -> String {
        for (from, to) in table {
            if let Some(rest) = s.strip_prefix(to) {
                return format!("{from}{rest}");
            }
        }
        s.to_string()
    };
    s = swap(&s, &TOP);
    s = swap(&s, &RESAMPLE);
    if let Some((from, to)) = STACKS.iter().find(|(_, to)| s.starts_with(to)) {
        let rest = &s[to.len()..];
        let mut out = from.to_string();
        let mut rest = match rest.strip_prefix("blocks.") {
            Some(r) => {
                let (i, r) = r.split_once('.').unwrap_or((r, ""));
                out.push_str(&format!("layers.{i}."));
                r.to_string()
            }
            None => rest.to_string(),
        };
        for _ in 0..2 {
            // The longest tssr member name that prefixes the rest (`ffn.up.` before `up.`).
            if let Some((f, t)) = BLOCK.iter().filter(|(_, t)| rest.starts_with(t)).max_by_key(|(_, t)| t.len()) {
                out.push_str(f);
                rest = rest[t.len()..].to_string();
            }
        }
        out.push_str(&rest);
        s = out;
    }
    format!("{NET}/{s}")
}

/// Whether a released tensor is a query/key projection or qk-norm gain of a rotary attention
/// (attn1, attn3; attn2 has no RoPE).
fn rotates(name: &str) -> bool {
    (name.contains(".attn1.") || name.contains(".attn3."))
        && [".to_q.weight", ".to_k.weight", ".norm_q.weight", ".norm_k.weight"].iter().any(|s| name.ends_with(s))
}

/// Reorder the per-head features of a query/key projection (rows, `[H·hd, D]`) or of a qk-norm gain
/// (`[hd]`) from the released interleaved RoPE pairs (x[2j], x[2j+1]) to tssr's half layout
/// (x[j], x[j + hd/2]): new feature j of a head is old feature 2j, new j + hd/2 is old 2j + 1.
/// Scores are unchanged (q and k are permuted alike; RMSNorm does not see the order).
fn interleaved_to_half(t: &Tensor, hd: usize) -> Result<Tensor> {
    let rows = t.dim(0)?;
    let heads = rows / hd;
    let perm: Vec<u32> = (0..heads)
        .flat_map(|h| (0..hd).map(move |j| (h * hd + if j < hd / 2 { 2 * j } else { 2 * (j - hd / 2) + 1 }) as u32))
        .collect();
    let idx = Tensor::from_vec(perm, rows, t.device())?;
    Ok(t.index_select(&idx, 0)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_map_both_ways() {
        let cases = [
            ("hourglass_transformer.pre_transformer.layers.0.attn1.to_q.weight", "tok_down.blocks.0.attn.q.weight"),
            (
                "hourglass_transformer.valley_transformer.valley_transformer.layers.4.attn2.norm_k.weight",
                "face.blocks.4.cond.k_norm.weight",
            ),
            ("hourglass_transformer.valley_transformer.post_transformer.norm.weight", "vert_up.norm.weight"),
            ("hourglass_transformer.post_transformer.layers.0.feed_forward.w3.weight", "tok_up.blocks.0.ffn.up.weight"),
            ("hourglass_transformer.post_transformer.layers.0.ffn_norm.weight", "tok_up.blocks.0.n4.weight"),
            ("hourglass_transformer.valley_transformer.upsample.proj.bias", "up2.bias"),
            ("hourglass_transformer.downsample.proj.weight", "down1.weight"),
            ("to_acc.4.bias", "classifier.2.bias"),
            ("token_emb.weight", "embed.weight"),
            ("time_proj.weight", "context.time_proj.weight"),
        ];
        for (released, ours) in cases {
            assert_eq!(tssr_name(NET, released).as_deref(), Some(ours), "{released}");
            assert_eq!(released_name(ours), format!("{NET}/{released}"), "{ours}");
        }
        assert_eq!(tssr_name(NET, "freqs_cis.freqs_cis_face"), None);
        assert_eq!(tssr_name(NET, "null_condition"), None);
        assert_eq!(tssr_name(ENCODER, "decoder.query_proj.weight"), None);
        assert_eq!(tssr_name(ENCODER, "encoder.query").as_deref(), Some("encoder.query"));
    }

    #[test]
    fn the_permutation_turns_interleaved_pairs_into_halves() {
        // Two heads of hd = 4: features (h, 0..4) hold 10h + j.
        let t = Tensor::from_vec(vec![0f32, 1., 2., 3., 10., 11., 12., 13.], 8, &Device::Cpu).unwrap();
        let p: Vec<f32> = interleaved_to_half(&t, 4).unwrap().to_vec1().unwrap();
        assert_eq!(p, vec![0., 2., 1., 3., 10., 12., 11., 13.]);
        assert!(rotates("x.layers.0.attn3.to_k.weight") && !rotates("x.layers.0.attn2.to_k.weight"));
        assert!(!rotates("x.layers.0.attn1.to_v.weight"));
    }
}

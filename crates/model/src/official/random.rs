//! A random-weight checkpoint in the released layout (official-format.md §1–2), for tests of loading
//! and for benchmarks at the real size without the real weights: the three config files and every
//! tensor the released `save_pretrained` writes that inference reads, with its released name, shape
//! and a dtype of choice, plus `null_condition` and the complex `freqs_cis.*` tables (C64), which the
//! loader must skip. Not written: the point encoder's occupancy decoder (`decoder.*`, unused by TSSR
//! and of shapes the release does not state).
//!
//! Files are written tensor by tensor (memory stays at one tensor, not the 4–9 GB of a 2B network),
//! each atomically. Values: N(0, 0.02²) for matrices and embeddings, 1 for norm gains, 0 for other
//! vectors; the query/key rows are left in whatever order they come (random either way).

use std::io::Write;
use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use safetensors::Dtype;

use super::config::{read_json, MeshtronConfig};
use super::folder::{read_config, released_name, ENCODER, NET, TOKENIZER, WEIGHTS};
use crate::config::RopeSemantics;
use crate::error::{ModelError, Result};

/// The released 2B network's `meshtron_net/config.json` (§1.2, the yaml values).
pub const NET_2B: &str = r#"{
  "_class_name": "MeshtronNet",
  "Alibi": false, "RoPE": "3d", "codebook_size": 1024, "condition_interval": 4, "context_dim": 768,
  "depth": [4, 10, 10], "dim": 2048, "ffn_multiple": 4, "max_infer_triangles": 64000,
  "metric_induced": false, "n_heads": 16, "n_kv_heads": 16, "n_sliding_triangles": 4000,
  "noise_type": "mask", "num_timesteps": 1000, "qk_norm": "rms_norm", "shorten_factor": 3,
  "theta_rotary_emb": 1000000.0, "time_freq_dim": 768, "updown_sample_type": "linear", "vocab_size": 1028
}"#;

/// A point encoder for the 2B network. **Assumed**: the release's `point_encoder/config.json` is
/// unknown (§1.3); width 768 and 3 point features are required, 3072 latents are hinted by
/// `null_condition`; the rest are the class defaults (8 + 16 layers, 12 heads, 4096 samples).
pub const ENCODER_2B_ASSUMED: &str = r#"{
  "_class_name": "MichelangeloAutoencoder",
  "embed_dim": 64, "embed_point_feats": false, "embed_type": "fourier", "heads": 12, "include_pi": false,
  "init_scale": 0.25, "n_samples": 4096, "num_decoder_layers": 16, "num_encoder_layers": 8, "num_freqs": 8,
  "num_latents": 3072, "out_dim": 1, "point_feats": 3, "qk_norm": false, "qkv_bias": true,
  "resolutions": null, "sampling_prob": null, "use_downsample": false, "use_flash": false,
  "use_ln_post": true, "use_multi_reso": false, "width": 768
}"#;

/// The 2B tokenizer's `tokenizer_config.json` (§1.4).
pub const TOKENIZER_2B: &str = r#"{
  "_class_name": "MeshTokenizer", "bos_len": 9, "eos_len": 9, "n_discrete_size": 1024,
  "n_sliding_triangles": 4000, "split_method": "random"
}"#;

/// The three config files of a released checkpoint, as JSON text.
pub struct ReleasedConfigs {
    /// `meshtron_net/config.json`.
    pub net: String,
    /// `point_encoder/config.json`.
    pub encoder: String,
    /// `tokenizer/tokenizer_config.json`.
    pub tokenizer: String,
}

impl ReleasedConfigs {
    /// The 2B network (with the assumed encoder, [`ENCODER_2B_ASSUMED`]).
    pub fn released_2b() -> ReleasedConfigs {
        ReleasedConfigs { net: NET_2B.into(), encoder: ENCODER_2B_ASSUMED.into(), tokenizer: TOKENIZER_2B.into() }
    }

    /// The config files of the released folder `dir`.
    pub fn from_folder(dir: &Path) -> Result<ReleasedConfigs> {
        let read = |p: &str| {
            let path = dir.join(p);
            std::fs::read_to_string(&path).map_err(|error| ModelError::Io { path: path.display().to_string(), error })
        };
        Ok(ReleasedConfigs {
            net: read(&format!("{NET}/config.json"))?,
            encoder: read(&format!("{ENCODER}/config.json"))?,
            tokenizer: read(&format!("{TOKENIZER}/tokenizer_config.json"))?,
        })
    }
}

/// What [`write`] wrote.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Written {
    /// Real-valued tensors (both components).
    pub tensors: usize,
    /// Their elements: the released network's parameter count plus the encoder's.
    pub parameters: usize,
    /// Elements of the complex RoPE tables.
    pub complex: usize,
    /// Bytes written.
    pub bytes: u64,
}

/// One tensor to write: its released name, shape, dtype and how to fill it.
struct Spec {
    name: String,
    shape: Vec<usize>,
    dtype: Dtype,
    fill: Fill,
}

#[derive(Clone, Copy)]
enum Fill {
    Normal,
    Ones,
    Zeros,
    /// A complex RoPE table of unit entries (C64: real 1, imaginary 0); never read by the loader.
    UnitComplex,
}

/// Write a random-weight released checkpoint to `dir` (created; must not hold one already) with
/// `configs`, the weights in `dtype` (F32 or BF16), drawn from `seed`.
pub fn write(dir: &Path, configs: &ReleasedConfigs, dtype: candle_core::DType, seed: u64) -> Result<Written> {
    let dtype = match dtype {
        candle_core::DType::F32 => Dtype::F32,
        candle_core::DType::BF16 => Dtype::BF16,
        other => {
            return Err(ModelError::Input(format!("a random checkpoint is written in F32 or BF16, not {other:?}")))
        }
    };
    if dir.join(NET).exists() {
        return Err(ModelError::Input(format!("{}: already holds a checkpoint ({NET}/ is there)", dir.display())));
    }
    for (part, file, text) in [
        (NET, "config.json", &configs.net),
        (ENCODER, "config.json", &configs.encoder),
        (TOKENIZER, "tokenizer_config.json", &configs.tokenizer),
    ] {
        let path = dir.join(part).join(file);
        let io = |error| ModelError::Io { path: path.display().to_string(), error };
        std::fs::create_dir_all(dir.join(part)).map_err(io)?;
        tssr_mesh::atomic::write_bytes_atomic(&path, text.as_bytes()).map_err(io)?;
    }
    // The config files translate (or the error names the file), and the network they build names
    // every tensor.
    let cfg = read_config(dir, RopeSemantics::Rotation)?;
    let net: MeshtronConfig = read_json(&dir.join(NET).join("config.json"))?;
    let shapes = crate::params::parameter_shapes(&cfg)?;
    let (mut net_specs, mut enc_specs) = (Vec::new(), Vec::new());
    for (ours, shape) in shapes {
        let released = released_name(&ours);
        let (part, name) = released.split_once('/').expect("component/name");
        let leaf = name.rsplit('.').next().unwrap_or_default();
        let fill = if shape.len() > 1 {
            Fill::Normal
        } else if leaf == "weight" && (name.contains("norm") || name.contains("ln")) {
            Fill::Ones
        } else if leaf == "weight" || leaf == "query" {
            Fill::Normal
        } else {
            Fill::Zeros
        };
        let spec = Spec { name: name.to_string(), shape, dtype, fill };
        if part == NET {
            net_specs.push(spec)
        } else {
            enc_specs.push(spec)
        }
    }
    let (t, hd) = (net.max_infer_triangles, net.dim / net.n_heads);
    net_specs.push(Spec {
        name: "null_condition".into(),
        shape: vec![1, 3072, net.context_dim],
        dtype,
        fill: Fill::Normal,
    });
    for (level, rows) in [("face", t), ("vertex", 3 * t), ("token", 9 * t)] {
        let name = format!("freqs_cis.freqs_cis_{level}");
        net_specs.push(Spec { name, shape: vec![rows, hd / 2], dtype: Dtype::C64, fill: Fill::UnitComplex });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut written = Written { tensors: 0, parameters: 0, complex: 0, bytes: 0 };
    for (part, specs) in [(NET, &mut net_specs), (ENCODER, &mut enc_specs)] {
        specs.sort_by(|a, b| a.name.cmp(&b.name));
        let path = dir.join(part).join(WEIGHTS);
        written.bytes += write_file(&path, specs, &mut rng)?;
        for s in specs.iter() {
            let n: usize = s.shape.iter().product();
            if s.dtype == Dtype::C64 {
                written.complex += n;
            } else {
                written.tensors += 1;
                written.parameters += n;
            }
        }
    }
    Ok(written)
}

fn element_bytes(d: Dtype) -> usize {
    match d {
        Dtype::BF16 => 2,
        Dtype::F32 => 4,
        Dtype::C64 => 8,
        _ => unreachable!("only these are written"),
    }
}

/// A safetensors file written as it is filled: the header (offsets known from the shapes), then
/// each tensor's bytes.
fn write_file(path: &Path, specs: &[Spec], rng: &mut ChaCha8Rng) -> Result<u64> {
    let mut header = serde_json::Map::new();
    let mut offset = 0usize;
    for s in specs.iter() {
        let n = s.shape.iter().product::<usize>() * element_bytes(s.dtype);
        let dtype = match s.dtype {
            Dtype::BF16 => "BF16",
            Dtype::F32 => "F32",
            _ => "C64",
        };
        header.insert(
            s.name.clone(),
            serde_json::json!({ "dtype": dtype, "shape": s.shape, "data_offsets": [offset, offset + n] }),
        );
        offset += n;
    }
    header.insert("__metadata__".into(), serde_json::json!({ "format": "pt", "tssr": "random weights" }));
    let mut text = serde_json::to_string(&header).map_err(|e| ModelError::Input(e.to_string()))?.into_bytes();
    while text.len() % 8 != 0 {
        text.push(b' ');
    }
    let total = 8 + text.len() as u64 + offset as u64;
    tssr_mesh::atomic::write_atomic(path, |w: &mut dyn Write| {
        w.write_all(&(text.len() as u64).to_le_bytes())?;
        w.write_all(&text)?;
        let mut buf = Vec::new();
        for s in specs {
            let n: usize = s.shape.iter().product();
            buf.clear();
            buf.reserve(n * element_bytes(s.dtype));
            for _ in 0..n {
                let x: f32 = match s.fill {
                    Fill::Normal => 0.02 * normal(rng),
                    Fill::Ones => 1.0,
                    Fill::Zeros => 0.0,
                    Fill::UnitComplex => {
                        buf.extend_from_slice(&1f32.to_le_bytes());
                        buf.extend_from_slice(&0f32.to_le_bytes());
                        continue;
                    }
                };
                match s.dtype {
                    Dtype::BF16 => buf.extend_from_slice(&to_bf16(x).to_le_bytes()),
                    _ => buf.extend_from_slice(&x.to_le_bytes()),
                }
            }
            w.write_all(&buf)?;
        }
        Ok(())
    })
    .map_err(|error| ModelError::Io { path: path.display().to_string(), error })?;
    Ok(total)
}

/// A standard normal draw (Box–Muller).
fn normal(rng: &mut ChaCha8Rng) -> f32 {
    let u: f32 = rng.random::<f32>().max(f32::MIN_POSITIVE);
    let v: f32 = rng.random::<f32>();
    (-2.0 * u.ln()).sqrt() * (std::f32::consts::TAU * v).cos()
}

/// f32 → bf16 bits, rounding to nearest even (the values here are finite).
fn to_bf16(x: f32) -> u16 {
    let b = x.to_bits();
    ((b + 0x7FFF + ((b >> 16) & 1)) >> 16) as u16
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn bf16_rounds_to_nearest_even() {
        assert_eq!(to_bf16(1.0), 0x3F80);
        assert_eq!(to_bf16(-2.5), 0xC020);
        // 1 + 2⁻⁸ is halfway between two bf16 values: to the even one (1.0).
        assert_eq!(to_bf16(1.0 + 1.0 / 256.0), 0x3F80);
        assert_eq!(to_bf16(1.0 + 3.0 / 256.0), 0x3F82);
    }

    /// A random checkpoint of the dev fixture's configs loads as a released folder, its parameter
    /// count is the fixture's, and a second write onto it is refused.
    #[test]
    fn a_random_checkpoint_loads_as_a_released_folder() {
        let dev = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/official-fixture/dev/official"));
        let configs = if dev.is_dir() {
            ReleasedConfigs::from_folder(dev).unwrap()
        } else {
            eprintln!("SKIPPED (partly): the dev fixture is absent, so its configs are not compared");
            return;
        };
        let dir = tempfile::tempdir().unwrap();
        let w = write(dir.path(), &configs, candle_core::DType::BF16, 7).unwrap();
        let off = super::super::read(dir.path(), RopeSemantics::Rotation, &Device::Cpu).unwrap();
        assert_eq!(off.stored_dtype, candle_core::DType::BF16);
        let fixture = super::super::folder::describe(dev).unwrap();
        let ours = super::super::folder::describe(dir.path()).unwrap();
        assert_eq!(ours.metadata["meshtron_net_parameters"], fixture.metadata["meshtron_net_parameters"]);
        assert_eq!(w.complex, 4160);
        let e = write(dir.path(), &configs, candle_core::DType::BF16, 7).unwrap_err().to_string();
        assert!(e.contains("already holds a checkpoint"), "{e}");
    }
}

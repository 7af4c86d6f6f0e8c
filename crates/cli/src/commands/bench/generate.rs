//! `tssr bench generate`: wall time of hybrid TSSR generation (Algorithm 2, T steps) against the
//! KV-cached AR baseline sized to the same parameter count, in the same run, for N faces each. The
//! weights are seeded random: this measures cost, not quality (quality at the same T is
//! `tssr eval`'s job; docs/results.md has both).

use anyhow::{ensure, Result};
use tssr_mesh::pointcloud::sample_points;
use tssr_mesh::tokenizer::FaceCount;
use tssr_model::ar::decode::{decode as ar_decode, ArOptions};
use tssr_model::ar::ArNet;
use tssr_model::matched_config;
use tssr_model::nn::init::seeded;
use tssr_model::parameter_counts;
use tssr_model::tssr::network::TssrNet;
use tssr_model::tssr::sampler::{cloud_tensor, sample_tokens};
use tssr_model::SamplerOptions;

use super::util::median_s;
use crate::args::checkpoint::{DeviceArg, BUILTIN_CONFIG};
use crate::args::config::resolve_config;

#[derive(clap::Args)]
pub struct Args {
    /// The TSSR config (a preset or a file); the AR baseline is sized to its parameter count.
    /// Default: the built-in model's (configs/tiny-v64.toml).
    #[arg(long, default_value = BUILTIN_CONFIG)]
    config: String,
    /// Face counts (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "100,500,2000")]
    faces: Vec<usize>,
    /// T: TSSR sampler steps. Default: the shipped sampler default.
    #[arg(long, default_value_t = SamplerOptions::default().steps)]
    steps: usize,
    /// Timed repeats per measurement (the median is reported).
    #[arg(long, default_value_t = 1)]
    repeats: usize,
    /// Skip the AR baseline above this many faces (its time is then null).
    #[arg(long)]
    ar_max_faces: Option<usize>,
    #[command(flatten)]
    device: DeviceArg,
    /// Print only the JSON list.
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> Result<()> {
    ensure!(!a.faces.is_empty() && a.faces.iter().all(|&n| n > 0), "--faces: give positive face counts");
    ensure!(a.steps > 0 && a.repeats > 0, "--steps and --repeats must be at least 1");
    let device = a.device.open()?;
    let most = *a.faces.iter().max().expect("non-empty");
    // Random weights: lift the face limit to the largest N (a cost measurement, not a trained model).
    let cfg = tssr_model::Config { max_faces: most, ..resolve_config(&a.config)? };
    let ar_cfg = matched_config(&cfg)?;
    let (tssr_params, ar_params) = (parameter_counts(&cfg)?["total"], parameter_counts(&ar_cfg)?["total"]);
    let (_, tssr) = seeded(&cfg, 1, &device, TssrNet::new)?;
    let (_, ar) = seeded(&ar_cfg, 1, &device, ArNet::new)?;
    let shape = tssr_mesh::shapes::procedural(0, &Default::default()).mesh;
    let cloud = sample_points(&shape, cfg.points, 0)?;
    let points = cloud_tensor(&cfg, &cloud, &device)?;
    let opts = SamplerOptions { steps: a.steps, ..Default::default() };
    if !a.json {
        eprintln!(
            "TSSR {} ({tssr_params} params, T = {}) vs AR {} ({ar_params} params, {:?}), {} thread(s)",
            cfg.name,
            a.steps,
            ar_cfg.name,
            ar_cfg.arch,
            rayon::current_num_threads()
        );
    }
    let mut rows = Vec::new();
    for &n in &a.faces {
        let faces = FaceCount::new(n)?;
        let tssr_s = median_s(a.repeats, || {
            sample_tokens(&tssr, &cloud, faces, &opts, |_| {})?;
            Ok(())
        })?;
        let ar_s = if a.ar_max_faces.is_some_and(|m| n > m) {
            None
        } else {
            // Exactly N faces ([EOS] masked until then), so both write the same number of tokens.
            let ar_opts = ArOptions { max_faces: n, min_faces: n, temperature: 1.0, top_k: 0, seed: 0, grammar: None };
            Some(median_s(a.repeats, || {
                ar_decode(&ar, &points, &ar_opts, |_| {})?;
                Ok(())
            })?)
        };
        let row = serde_json::json!({
            "faces": n, "tssr_s": tssr_s, "ar_s": ar_s, "steps": a.steps,
            "params": tssr_params, "ar_params": ar_params,
            "ar_over_tssr": ar_s.map(|s| s / tssr_s),
        });
        if !a.json {
            let ar = ar_s.map_or("skipped".to_string(), |s| format!("{s:.2} s ({:.2}× TSSR)", s / tssr_s));
            eprintln!("N = {n}: TSSR {tssr_s:.2} s, AR {ar}");
        }
        rows.push(row);
    }
    if !a.json {
        // Growth exponents between successive N: time ∝ N^k.
        for w in rows.windows(2) {
            let k = |key: &str| -> Option<f64> {
                let (t0, t1) = (w[0][key].as_f64()?, w[1][key].as_f64()?);
                let (n0, n1) = (w[0]["faces"].as_f64()?, w[1]["faces"].as_f64()?);
                Some((t1 / t0).ln() / (n1 / n0).ln())
            };
            let fmt = |k: Option<f64>| k.map_or("-".into(), |k| format!("{k:.2}"));
            eprintln!(
                "N {} → {}: TSSR ∝ N^{}, AR ∝ N^{}",
                w[0]["faces"],
                w[1]["faces"],
                fmt(k("tssr_s")),
                fmt(k("ar_s"))
            );
        }
    }
    crate::commands::print_json(&serde_json::Value::Array(rows))
}

//! `tssr bench model`: the network's speed at N faces, with the machine's matmul peak measured in the
//! same run, so achieved GFLOP/s can be read against it.

use std::collections::HashMap;

use anyhow::Result;
use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use rand::SeedableRng;
use tssr_model::nn::context::Task;
use tssr_model::nn::flops;
use tssr_model::train::batch::Batch;
use tssr_model::train::optim::{AdamW, AdamWConfig};
use tssr_model::tssr::network::TssrNet;
use tssr_model::tssr::{train_step_phased, StepPhases, TrainOptions};

use super::util::{make_batch, median_s, middle, peak_rss_mib, StepInputs};
use crate::args::config::resolve_config;

#[derive(clap::Args)]
pub struct Args {
    /// A preset or config file.
    #[arg(long, default_value = "tiny")]
    config: String,
    /// Face counts (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "100,500,2000")]
    faces: Vec<usize>,
    #[arg(long, default_value_t = 2)]
    batch: usize,
    /// Timed repeats (the median is reported), after one warm-up.
    #[arg(long, default_value_t = 3)]
    repeats: usize,
    /// Only the forward passes (no training step).
    #[arg(long)]
    forward_only: bool,
    #[command(flatten)]
    device: crate::args::checkpoint::DeviceArg,
    #[arg(long)]
    json: bool,
}

/// GFLOP/s of a square f32 matmul with candle on this machine (median of 5).
fn matmul_peak(n: usize) -> Result<f64> {
    let a = Tensor::randn(0f32, 1.0, (n, n), &Device::Cpu)?;
    let b = Tensor::randn(0f32, 1.0, (n, n), &Device::Cpu)?;
    let _ = a.matmul(&b)?;
    let t = median_s(5, || {
        std::hint::black_box(a.matmul(&b)?);
        Ok(())
    })?;
    Ok(2.0 * (n as f64).powi(3) / t / 1e9)
}

/// The sampler's work per step, without gradients: encoder, sculptor, argmax fill, refiner with φ.
fn forward_passes(net: &TssrNet, batch: &Batch) -> Result<()> {
    let inputs = StepInputs::new(net, batch)?;
    let y = inputs.sculptor(net)?.argmax(2)?;
    let ctx = net.context_tokens(&inputs.latents, &inputs.t, Task::Refiner)?;
    let o = net.forward(&y, &inputs.levels, &ctx, true)?;
    // Read back: on a GPU this waits for the kernels.
    std::hint::black_box(o.logits.argmax(2)?.to_device(&Device::Cpu)?);
    Ok(())
}

/// Per phase, the median over the timed steps, in ms (the phases' medians need not sum to the step's).
fn median_phases_ms(runs: &[StepPhases]) -> serde_json::Value {
    let median = |phase: fn(&StepPhases) -> std::time::Duration| {
        middle(runs.iter().map(|p| phase(p).as_secs_f64() * 1e3).collect())
    };
    serde_json::json!({
        "encoder": median(|p| p.encoder), "sculptor": median(|p| p.sculptor), "refiner": median(|p| p.refiner),
        "backward": median(|p| p.backward), "optimizer": median(|p| p.optimizer),
    })
}

pub fn run(a: Args) -> Result<()> {
    let cfg = resolve_config(&a.config)?;
    anyhow::ensure!(a.batch > 0 && a.repeats > 0, "--batch and --repeats must be at least 1");
    let counts = tssr_model::parameter_counts(&cfg)?;
    let peak = matmul_peak(1024)?;
    let dev = a.device.open()?;
    let varmap = VarMap::new();
    let train_net = TssrNet::new(&cfg, VarBuilder::from_varmap(&varmap, DType::F32, &dev))?;
    // The inference copy: plain tensors, so no autograd graph is kept alive.
    let tensors: HashMap<String, Tensor> =
        varmap.data().lock().expect("varmap").iter().map(|(k, v)| (k.clone(), v.as_tensor().detach())).collect();
    let infer_net = TssrNet::new(&cfg, VarBuilder::from_tensors(tensors, DType::F32, &dev))?;
    let mut opt = AdamW::new(&varmap, AdamWConfig::default())?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);

    let mut runs = Vec::new();
    for &n in &a.faces {
        let batch = make_batch(&cfg, n, a.batch, &dev)?;
        let s = batch.s;
        forward_passes(&infer_net, &batch)?;
        let fwd = median_s(a.repeats, || forward_passes(&infer_net, &batch))?;
        let fwd_flops = flops::sampling_step(&cfg, s, a.batch);
        let mut run = serde_json::json!({
            "faces": n, "batch": a.batch, "tokens": s,
            "forward_ms": fwd * 1e3, "forward_gflops": fwd_flops / fwd / 1e9, "forward_peak_ratio": fwd_flops / fwd / 1e9 / peak,
        });
        if !a.forward_only {
            let opts = TrainOptions::default();
            train_step_phased(&train_net, &batch, &mut opt, &opts, &mut rng)?;
            let mut phases = Vec::new();
            let step = median_s(a.repeats, || {
                phases.push(train_step_phased(&train_net, &batch, &mut opt, &opts, &mut rng)?.1);
                Ok(())
            })?;
            let tf = flops::train_step(&cfg, s, a.batch);
            run["train_step_ms"] = (step * 1e3).into();
            run["train_phases_ms"] = median_phases_ms(&phases);
            run["train_gflops"] = (tf / step / 1e9).into();
            run["train_peak_ratio"] = (tf / step / 1e9 / peak).into();
        }
        run["peak_rss_mib"] = peak_rss_mib().into();
        if !a.json {
            eprintln!("{run}");
        }
        runs.push(run);
    }
    let report = serde_json::json!({
        "config": cfg.name, "params": counts, "threads": rayon::current_num_threads(),
        "precision": tssr_kernels::matmul::precision().to_string(),
        "matmul_peak_gflops": peak, "runs": runs, "peak_rss_mib": peak_rss_mib(),
    });
    if a.json {
        return crate::commands::print_json(&report);
    }
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}

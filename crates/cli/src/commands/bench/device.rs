//! `tssr bench device`: a device (CUDA) against the CPU in one run: a few ops and one forward pass
//! of the same seeded network on both (max abs difference), then the train-step time on each. The
//! first thing `scripts/gpu-train.sh` runs on a GPU machine; with `--device cpu` it compares the
//! CPU with itself (the command's own check on a machine without a GPU).

use anyhow::{ensure, Result};
use candle_core::{Device, Tensor, D};
use rand::SeedableRng;
use tssr_model::kernels::attention::{plain_attention, AttnSpec, Window};
use tssr_model::nn::init::seeded_network;
use tssr_model::train::batch::Batch;
use tssr_model::train::optim::{AdamW, AdamWConfig};
use tssr_model::tssr::{train_step, TrainOptions};

use super::util::median_s;
use super::util::{make_batch, StepInputs};
use crate::args::checkpoint::{DeviceArg, BUILTIN_CONFIG};
use crate::args::config::resolve_config;

#[derive(clap::Args)]
pub struct Args {
    /// A preset or config file. Default: the built-in model's.
    #[arg(long, default_value = BUILTIN_CONFIG)]
    config: String,
    /// Faces per item of the forward pass and the timed train steps.
    #[arg(long, default_value_t = 100)]
    faces: usize,
    #[arg(long, default_value_t = 8)]
    batch: usize,
    /// Timed train steps per device (after one warm-up step; the median is reported).
    #[arg(long, default_value_t = 3)]
    steps: usize,
    #[command(flatten)]
    device: DeviceArg,
}

/// max |a − b| over two tensors of one shape (moved to the CPU), and max |a|.
fn diff(a: &Tensor, b: &Tensor) -> Result<(f64, f64)> {
    let a = a.to_device(&Device::Cpu)?.to_dtype(candle_core::DType::F32)?.flatten_all()?;
    let b = b.to_device(&Device::Cpu)?.to_dtype(candle_core::DType::F32)?.flatten_all()?;
    let d: f32 = (&a - &b)?.abs()?.max(0)?.to_scalar()?;
    let m: f32 = a.abs()?.max(0)?.to_scalar()?;
    Ok((d as f64, m as f64))
}

/// Median seconds of a train step on `device` (seeded weights, one warm-up step).
fn train_step_s(cfg: &tssr_model::Config, batch: &Batch, steps: usize, device: &Device) -> Result<f64> {
    let (vm, net) = seeded_network(cfg, 1, device)?;
    let mut opt = AdamW::new(&vm, AdamWConfig::default())?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let opts = TrainOptions::default();
    train_step(&net, batch, &mut opt, &opts, &mut rng)?;
    // The step reads its losses back to the host, which waits for the device.
    median_s(steps, || {
        train_step(&net, batch, &mut opt, &opts, &mut rng)?;
        Ok(())
    })
}

pub fn run(a: Args) -> Result<()> {
    ensure!(a.faces > 0 && a.batch > 0 && a.steps > 0, "--faces, --batch and --steps must be at least 1");
    let cfg = resolve_config(&a.config)?;
    let cfg = tssr_model::Config { max_faces: cfg.max_faces.max(a.faces), ..cfg };
    let device = a.device.open()?;
    let cpu = Device::Cpu;

    // A few ops on the same inputs.
    let x = Tensor::randn(0f32, 1.0, (256, 512), &cpu)?;
    let w = Tensor::randn(0f32, 1.0, (512, 384), &cpu)?;
    let g = Tensor::randn(1f32, 0.1, 512, &cpu)?;
    let qkv: Vec<Tensor> = (0..3).map(|_| Tensor::randn(0f32, 1.0, (2, 4, 270, 32), &cpu)).collect::<Result<_, _>>()?;
    let on = |t: &Tensor| t.to_device(&device);
    let (xd, wd, gd) = (on(&x)?, on(&w)?, on(&g)?);
    let qkvd: Vec<Tensor> = qkv.iter().map(on).collect::<Result<_, _>>()?;
    let spec = AttnSpec::new(32).with_window(Some(Window::new(2, 9, 9)));
    let ops = [
        ("matmul", diff(&x.matmul(&w)?, &xd.matmul(&wd)?)?),
        ("softmax", diff(&candle_nn::ops::softmax(&x, D::Minus1)?, &candle_nn::ops::softmax(&xd, D::Minus1)?)?),
        ("silu", diff(&candle_nn::ops::silu(&x)?, &candle_nn::ops::silu(&xd)?)?),
        (
            "rms_norm",
            diff(
                &tssr_model::kernels::ops::rms_norm::rms_norm(&x, &g, 1e-6)?,
                &tssr_model::kernels::ops::rms_norm::rms_norm(&xd, &gd, 1e-6)?,
            )?,
        ),
        (
            "windowed_attention",
            // The CPU runs the fused kernel, the device candle's ops: the two implementations agree.
            diff(
                &tssr_model::kernels::attention::attention(&qkv[0], &qkv[1], &qkv[2], &spec)?,
                &plain_attention(&qkvd[0], &qkvd[1], &qkvd[2], &spec)?,
            )?,
        ),
    ];

    // One forward pass of the same seeded network.
    let batch_cpu = make_batch(&cfg, a.faces, a.batch, &cpu)?;
    let batch_dev = make_batch(&cfg, a.faces, a.batch, &device)?;
    let (_, net_cpu) = seeded_network(&cfg, 1, &cpu)?;
    let (_, net_dev) = seeded_network(&cfg, 1, &device)?;
    let (fwd_diff, fwd_max) = diff(
        &StepInputs::new(&net_cpu, &batch_cpu)?.sculptor(&net_cpu)?,
        &StepInputs::new(&net_dev, &batch_dev)?.sculptor(&net_dev)?,
    )?;

    // Train-step times.
    let cpu_s = train_step_s(&cfg, &batch_cpu, a.steps, &cpu)?;
    let dev_s = train_step_s(&cfg, &batch_dev, a.steps, &device)?;
    let tokens = batch_cpu.real_tokens() as f64;
    let report = serde_json::json!({
        "device": format!("{device:?}"),
        "config": cfg.name, "faces": a.faces, "batch": a.batch,
        "ops_max_abs_diff": ops.iter().map(|(n, (d, m))| (n.to_string(), serde_json::json!({"diff": d, "max_abs": m}))).collect::<serde_json::Map<_, _>>(),
        "forward_max_abs_diff": fwd_diff, "forward_max_abs_logit": fwd_max,
        "train_step_s": {"cpu": cpu_s, "device": dev_s},
        "cpu_over_device": cpu_s / dev_s,
        "tokens_per_s": {"cpu": tokens / cpu_s, "device": tokens / dev_s},
        "cpu_threads": rayon::current_num_threads(),
    });
    crate::commands::print_json(&report)
}

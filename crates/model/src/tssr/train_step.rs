//! One decoupled training step (method.md §4, Algorithm 1).

use std::time::{Duration, Instant};

use candle_core::{DType, Device, Tensor, D};
use rand::Rng;

use super::losses::{connection_loss, weighted_bce_with_logits};
use super::noise::{draw_t, mask_noise, region_mask_noise};
use crate::error::{ModelError, Result};
use crate::nn::context::Task;
use crate::train::batch::Batch;
use crate::train::loss::{mask_f32, weighted_cross_entropy, StepLosses};
use crate::train::optim::AdamW;
use crate::tssr::network::{LevelInputs, TssrNet};

/// Which losses and noise a step uses (the ablation switches of the trainer).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainOptions {
    /// L_connection on (λ_conn = `lambda_connection`).
    pub connection_loss: bool,
    /// λ_conn: weight of L_connection in L (method.md §4).
    pub lambda_connection: f64,
    /// The refiner pass, L_uniform and L_φ (off: a mask-only model).
    pub refiner: bool,
    /// The share of items, drawn per item, noised by [`region_mask_noise`] instead of the paper's
    /// i.i.d. mask noise (tssr's addition, docs/method.md §2; 0: the paper's method). Settings stored
    /// before it existed read as 0.
    #[serde(default)]
    pub region_mask_share: f64,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions { connection_loss: true, lambda_connection: 1.0, refiner: true, region_mask_share: 0.0 }
    }
}

impl TrainOptions {
    /// Refuse a region mask share outside [0, 1].
    pub fn validate(&self) -> Result<()> {
        if !(0.0..=1.0).contains(&self.region_mask_share) {
            return Err(ModelError::Input(format!(
                "region mask share {} is not in [0, 1] (the share of items given region noise)",
                self.region_mask_share
            )));
        }
        Ok(())
    }
}

/// Where one step's wall time went, phase by phase (host time: on the CPU every op has finished when
/// it returns; on a GPU a phase may end before its kernels do, so only the total is reliable there).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepPhases {
    /// Noise, level inputs and the point encoder (line 1).
    pub encoder: Duration,
    /// The sculptor pass and L_mask (line 2).
    pub sculptor: Duration,
    /// Sampling the sculptor, the refiner pass, L_uniform, L_φ and L_connection (lines 3–7).
    pub refiner: Duration,
    /// Backpropagation of L.
    pub backward: Duration,
    /// Clipping and the AdamW update.
    pub optimizer: Duration,
}

/// Successive laps of one clock.
struct Laps(Instant);

impl Laps {
    fn lap(&mut self) -> Duration {
        let now = Instant::now();
        now - std::mem::replace(&mut self.0, now)
    }
}

/// Gumbel-max: a sample of softmax(row) for every flagged row of `logits` `[N, V]`; other rows keep `x`.
fn sample_masked(logits: &Tensor, x: &[u32], masked: &[bool], rng: &mut impl Rng) -> Result<Vec<u32>> {
    let v = logits.dim(D::Minus1)?;
    let flat: Vec<f32> = logits.to_dtype(DType::F32)?.flatten_all()?.to_vec1()?;
    let mut out = x.to_vec();
    for (i, o) in out.iter_mut().enumerate() {
        if !masked[i] {
            continue;
        }
        let row = &flat[i * v..(i + 1) * v];
        let mut best = (f32::NEG_INFINITY, 0u32);
        for (c, &l) in row.iter().enumerate() {
            let u: f32 = rng.random::<f32>().max(f32::MIN_POSITIVE);
            let g = l - (-u.ln()).ln();
            if g > best.0 {
                best = (g, c as u32);
            }
        }
        *o = best.1;
    }
    Ok(out)
}

fn argmax_rows(logits: &Tensor) -> Result<Vec<u32>> {
    Ok(logits.argmax(D::Minus1)?.flatten_all()?.to_vec1()?)
}

/// Line 1's x_m and its masked positions for every item of `batch` at its time `ts[i]`: each item is
/// given region noise with probability `opts.region_mask_share`, else i.i.d. mask noise. At share 0
/// nothing more is drawn from `rng` than the paper's method draws, so such runs keep their noise.
fn noise_batch(batch: &Batch, ts: &[f64], opts: &TrainOptions, mask: u32, rng: &mut impl Rng) -> (Vec<u32>, Vec<bool>) {
    let s = batch.s;
    let mut x_m = Vec::with_capacity(batch.b * s);
    let mut masked = Vec::with_capacity(batch.b * s);
    for (i, &t) in ts.iter().enumerate() {
        let r = i * s..(i + 1) * s;
        let (x1, valid) = (&batch.x1[r.clone()], &batch.valid[r]);
        let region = opts.region_mask_share > 0.0 && rng.random_bool(opts.region_mask_share);
        let (x, m) = match region {
            true => region_mask_noise(x1, valid, t, mask, rng),
            false => mask_noise(x1, valid, t, mask, rng),
        };
        x_m.extend(x);
        masked.extend(m);
    }
    (x_m, masked)
}

/// One step of Algorithm 1 on `batch`: noise, sculptor pass, sample, refiner pass, the four losses,
/// backward, clip, AdamW. Returns the losses.
pub fn train_step(
    net: &TssrNet,
    batch: &Batch,
    opt: &mut AdamW,
    opts: &TrainOptions,
    rng: &mut impl Rng,
) -> Result<StepLosses> {
    Ok(train_step_phased(net, batch, opt, opts, rng)?.0)
}

/// [`train_step`], also returning where its time went.
pub fn train_step_phased(
    net: &TssrNet,
    batch: &Batch,
    opt: &mut AdamW,
    opts: &TrainOptions,
    rng: &mut impl Rng,
) -> Result<(StepLosses, StepPhases)> {
    opts.validate()?;
    let mut laps = Laps(Instant::now());
    let mut phases = StepPhases::default();
    let device: Device = batch.points.device().clone();
    let cfg = net.config();
    let vocab_v = cfg.bins;
    let (b, s) = (batch.b, batch.s);

    // Line 1: t per item, x_m = mask-noised x1.
    let ts: Vec<f64> = (0..b).map(|_| draw_t(rng)).collect();
    let (x_m, masked) = noise_batch(batch, &ts, opts, vocab_v, rng);
    let t = Tensor::from_vec(ts.iter().map(|&t| t as f32).collect::<Vec<_>>(), b, &device)?;
    let valid = batch.valid_mask(&device)?;
    let levels = LevelInputs::new(cfg, s, valid.as_ref(), &device)?;
    let latents = net.context.encoder.forward(&batch.points)?; // shared by both passes
    let target: Vec<u32> = batch.x1.iter().zip(&batch.valid).map(|(&x, &v)| if v { x } else { 0 }).collect();
    let target = Tensor::from_vec(target, b * s, &device)?;
    phases.encoder = laps.lap();

    // Line 2: sculptor pass; L_mask over masked positions.
    let ctx = net.context_tokens(&latents, &t, Task::Sculptor)?;
    let xm = Tensor::from_vec(x_m.clone(), (b, s), &device)?;
    let l_m = net.forward(&xm, &levels, &ctx, false)?.logits; // [B, S, V]
    let l_m_flat = l_m.reshape((b * s, vocab_v as usize))?;
    let w_masked = mask_f32(&masked, &device)?;
    let loss_mask = weighted_cross_entropy(&l_m_flat, &target, &w_masked)?;
    let mut total = loss_mask.clone();

    let pred_m = argmax_rows(&l_m_flat)?;
    let n_masked = masked.iter().filter(|&&m| m).count();
    let correct_m = (0..b * s).filter(|&i| masked[i] && pred_m[i] == batch.x1[i]).count();
    let mut out = StepLosses {
        mask: loss_mask.to_scalar::<f32>()? as f64,
        masked_accuracy: correct_m as f64 / n_masked.max(1) as f64,
        tokens: batch.real_tokens(),
        lr: opt.lr(),
        ..Default::default()
    };

    let mut connection = None;
    if opts.connection_loss {
        connection = Some(connection_loss(&l_m, &batch.groups)?);
    }
    phases.sculptor = laps.lap();

    if opts.refiner {
        // Line 3: fill every masked position with a sample of the sculptor (no gradient); region
        // noise differs only in which positions `masked` flags.
        let x_u = sample_masked(&l_m_flat.detach(), &x_m, &masked, rng)?;
        // Line 4: refiner pass; L_uniform over all real positions.
        let ctx = net.context_tokens(&latents, &t, Task::Refiner)?;
        let xu = Tensor::from_vec(x_u, (b, s), &device)?;
        let o = net.forward(&xu, &levels, &ctx, true)?;
        let l_u_flat = o.logits.reshape((b * s, vocab_v as usize))?;
        let w_valid = mask_f32(&batch.valid, &device)?;
        let loss_uniform = weighted_cross_entropy(&l_u_flat, &target, &w_valid)?;
        // Line 5: L_φ = BCE(φ, [argmax ℓ_u == x1]) over real positions.
        let pred_u = argmax_rows(&l_u_flat)?;
        let right: Vec<bool> = (0..b * s).map(|i| pred_u[i] == batch.x1[i]).collect();
        let phi = o.confidence.expect("asked for φ").reshape(b * s)?;
        let loss_phi = weighted_bce_with_logits(&phi, &mask_f32(&right, &device)?, &w_valid)?;
        out.uniform = loss_uniform.to_scalar::<f32>()? as f64;
        out.phi = loss_phi.to_scalar::<f32>()? as f64;
        let n_real = batch.real_tokens();
        out.refined_accuracy = (0..b * s).filter(|&i| batch.valid[i] && right[i]).count() as f64 / n_real.max(1) as f64;
        total = ((total + loss_uniform)? + loss_phi)?;
        if opts.connection_loss {
            let c = connection_loss(&o.logits, &batch.groups)?;
            connection = Some(match connection {
                Some(m) => (m + c)?,
                None => c,
            });
        }
    }
    // Line 6–7: L = L_mask + L_uniform + L_φ + λ·L_connection.
    if let Some(c) = connection {
        out.connection = c.to_scalar::<f32>()? as f64;
        total = (total + (c * opts.lambda_connection)?)?;
    }
    out.total = total.to_scalar::<f32>()? as f64;
    phases.refiner = laps.lap();
    let grads = total.backward()?;
    phases.backward = laps.lap();
    out.grad_norm = opt.step(&grads)?;
    phases.optimizer = laps.lap();
    Ok((out, phases))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::train::optim::AdamWConfig;
    use candle_core::DType;
    use candle_nn::{VarBuilder, VarMap};
    use rand::SeedableRng;

    fn batch(cfg: &Config) -> Batch {
        crate::test_util::shape_batch(cfg, 0, 40)
    }

    /// One step changes the weights and lowers the mask loss of the same noised batch.
    #[test]
    fn one_step_lowers_the_loss_on_a_fixed_batch() {
        let cfg = Config::micro();
        let vm = VarMap::new();
        let net = TssrNet::new(&cfg, VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu)).unwrap();
        let b = batch(&cfg);
        let mut opt = AdamW::new(&vm, AdamWConfig { lr: 1e-3, warmup: 1, ..Default::default() }).unwrap();
        let before: Vec<f32> = vm.all_vars()[0].flatten_all().unwrap().to_vec1().unwrap();
        let opts = TrainOptions::default();
        let first = train_step(&net, &b, &mut opt, &opts, &mut rand_chacha::ChaCha8Rng::seed_from_u64(9)).unwrap();
        let after: Vec<f32> = vm.all_vars()[0].flatten_all().unwrap().to_vec1().unwrap();
        assert_ne!(before, after, "the step must change the weights");
        let second = train_step(&net, &b, &mut opt, &opts, &mut rand_chacha::ChaCha8Rng::seed_from_u64(9)).unwrap();
        // L_mask: the same noised inputs both times (the same seed), so it must fall. (The total
        // also holds L_uniform on the sculptor's own samples, which change with the weights.)
        assert!(second.mask < first.mask, "{} → {}", first.mask, second.mask);
        for l in [first.mask, first.uniform, first.phi, first.connection] {
            assert!(l.is_finite() && l >= 0.0, "{first:?}");
        }
        assert!(first.connection > 0.0, "shared vertices exist, so L_connection is active");
    }

    #[test]
    fn mask_only_skips_the_refiner_losses() {
        let cfg = Config::micro();
        let vm = VarMap::new();
        let net = TssrNet::new(&cfg, VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu)).unwrap();
        let mut opt = AdamW::new(&vm, AdamWConfig::default()).unwrap();
        let opts = TrainOptions { refiner: false, connection_loss: false, ..Default::default() };
        let l =
            train_step(&net, &batch(&cfg), &mut opt, &opts, &mut rand_chacha::ChaCha8Rng::seed_from_u64(1)).unwrap();
        assert_eq!((l.uniform, l.phi, l.connection), (0.0, 0.0, 0.0));
        assert!((l.total - l.mask).abs() < 1e-9);
    }

    fn noised(b: &Batch, opts: &TrainOptions, rng: &mut rand_chacha::ChaCha8Rng) -> (Vec<u32>, Vec<bool>) {
        let ts: Vec<f64> = (0..b.b).map(|_| draw_t(rng)).collect();
        noise_batch(b, &ts, opts, 99, rng)
    }

    /// At region share 0 the noise is the paper's, drawn from the same stream: seeded runs trained
    /// before the option existed reproduce exactly.
    #[test]
    fn share_zero_is_the_iid_noise_of_the_same_stream() {
        let b = batch(&Config::micro());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let got = noised(&b, &TrainOptions::default(), &mut rng);
        let mut old = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let ts: Vec<f64> = (0..b.b).map(|_| draw_t(&mut old)).collect();
        let (mut x, mut m) = (Vec::new(), Vec::new());
        for (i, &t) in ts.iter().enumerate() {
            let r = i * b.s..(i + 1) * b.s;
            let (xi, mi) = mask_noise(&b.x1[r.clone()], &b.valid[r], t, 99, &mut old);
            x.extend(xi);
            m.extend(mi);
        }
        assert_eq!(got, (x, m));
        assert_eq!(rng, old, "no extra draws");
    }

    /// At region share 1 every item's mask is whole real faces, at least one.
    #[test]
    fn share_one_masks_whole_faces_in_every_item() {
        let b = batch(&Config::micro());
        let opts = TrainOptions { region_mask_share: 1.0, ..Default::default() };
        for seed in 0..8 {
            let (x, m) = noised(&b, &opts, &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
            for item in 0..b.b {
                let r = item * b.s..(item + 1) * b.s;
                let faces: Vec<_> = m[r.clone()].chunks_exact(9).collect();
                assert!(faces.iter().all(|f| f.iter().all(|&v| v == f[0])), "seed {seed} item {item}");
                assert!(faces.iter().any(|f| f[0]), "seed {seed} item {item}: nothing masked");
                assert!(r.clone().all(|i| !m[i] || (b.valid[i] && x[i] == 99)));
            }
        }
    }

    /// Region-noised items go through the whole step (the refiner fills what `masked` flags), and a
    /// share outside [0, 1] is refused.
    #[test]
    fn region_noise_trains_and_a_bad_share_is_refused() {
        let cfg = Config::micro();
        let vm = VarMap::new();
        let net = TssrNet::new(&cfg, VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu)).unwrap();
        let mut opt = AdamW::new(&vm, AdamWConfig::default()).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let opts = TrainOptions { region_mask_share: 1.0, ..Default::default() };
        let l = train_step(&net, &batch(&cfg), &mut opt, &opts, &mut rng).unwrap();
        for v in [l.total, l.mask, l.uniform, l.phi, l.connection] {
            assert!(v.is_finite() && v > 0.0, "{l:?}");
        }
        for share in [-0.1, 1.5, f64::NAN] {
            let opts = TrainOptions { region_mask_share: share, ..Default::default() };
            let e = train_step(&net, &batch(&cfg), &mut opt, &opts, &mut rng).unwrap_err().to_string();
            assert!(e.contains("region mask share") && e.contains("[0, 1]"), "{e}");
        }
    }
}

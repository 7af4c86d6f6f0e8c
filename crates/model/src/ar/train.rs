//! Training the AR baseline: next-token cross-entropy under teacher forcing, on the same batches
//! (padded token sequences and point clouds) as TSSR.

use candle_core::{Device, Tensor};
use tssr_mesh::tokenizer::Vocab;

use super::network::ArNet;
use crate::data::Item;
use crate::error::Result;
use crate::train::batch::Batch;
use crate::train::loss::{mask_f32, weighted_cross_entropy, StepLosses, Validation};
use crate::train::optim::AdamW;

/// Teacher-forcing inputs and targets of a batch, `S + 1` positions per item: input [BOS] then the
/// GT tokens (then [PAD]); target the GT tokens, then [EOS] (class V), then nothing (weight 0).
struct Teacher {
    /// `[B, S + 1]` input ids.
    ids: Tensor,
    /// `[B·(S + 1)]` target classes.
    target: Vec<u32>,
    /// `[B·(S + 1)]`: which positions are scored.
    scored: Vec<bool>,
}

fn teacher(batch: &Batch, vocab: Vocab, device: &Device) -> Result<Teacher> {
    let (b, s) = (batch.b, batch.s);
    let l = s + 1;
    let mut ids = vec![vocab.pad(); b * l];
    let mut target = vec![0u32; b * l];
    let mut scored = vec![false; b * l];
    for i in 0..b {
        let row = &batch.x1[i * s..(i + 1) * s];
        let n = batch.valid[i * s..(i + 1) * s].iter().filter(|&&v| v).count();
        ids[i * l] = vocab.bos();
        ids[i * l + 1..i * l + 1 + n].copy_from_slice(&row[..n]);
        target[i * l..i * l + n].copy_from_slice(&row[..n]);
        target[i * l + n] = vocab.bins(); // [EOS]
        scored[i * l..=i * l + n].iter_mut().for_each(|w| *w = true);
    }
    Ok(Teacher { ids: Tensor::from_vec(ids, (b, l), device)?, target, scored })
}

/// Next-token CE and accuracy of `net` on `batch` (the loss keeps its graph).
fn loss(net: &ArNet, batch: &Batch) -> Result<(Tensor, f64, usize)> {
    let device = net.device().clone();
    let vocab = Vocab::new(net.config().bins)?;
    let t = teacher(batch, vocab, &device)?;
    let latents = net.encoder.forward(&batch.points)?;
    let logits = net.forward(&t.ids, &latents)?; // [B, S + 1, V + 1]
    let classes = net.config().bins as usize + 1;
    let flat = logits.reshape((t.target.len(), classes))?;
    let target = Tensor::from_vec(t.target.clone(), t.target.len(), &device)?;
    let ce = weighted_cross_entropy(&flat, &target, &mask_f32(&t.scored, &device)?)?;
    let pred: Vec<u32> = flat.argmax(1)?.to_vec1()?;
    let n = t.scored.iter().filter(|&&w| w).count();
    let right = (0..t.target.len()).filter(|&i| t.scored[i] && pred[i] == t.target[i]).count();
    Ok((ce, right as f64 / n.max(1) as f64, n))
}

/// One AR training step: teacher-forced next-token CE, backward, clip, AdamW. The CE is reported as
/// `total` and `mask` and the next-token accuracy as `masked_accuracy` (the TSSR-only losses are 0).
pub fn step(net: &ArNet, batch: &Batch, opt: &mut AdamW) -> Result<StepLosses> {
    let lr = opt.lr();
    let (ce, accuracy, _) = loss(net, batch)?;
    let value = ce.to_scalar::<f32>()? as f64;
    let grads = ce.backward()?;
    let grad_norm = opt.step(&grads)?;
    Ok(StepLosses {
        total: value,
        mask: value,
        masked_accuracy: accuracy,
        grad_norm,
        lr,
        tokens: batch.real_tokens(),
        ..Default::default()
    })
}

/// Held-out validation: the next-token CE and accuracy over `items`, one batch each.
pub fn validation(net: &ArNet, items: &[Item], device: &Device) -> Result<Validation> {
    let vocab = Vocab::new(net.config().bins)?;
    let batches =
        items.iter().map(|i| Batch::new(&[(&i.tokens, &i.cloud)], vocab, device)).collect::<Result<Vec<_>>>()?;
    let (mask_loss, masked_accuracy) = evaluate(net, &batches)?;
    Ok(Validation { mask_loss, masked_accuracy })
}

/// Next-token CE and accuracy over `batches` (no gradient, no update), weighted by scored positions.
pub fn evaluate(net: &ArNet, batches: &[Batch]) -> Result<(f64, f64)> {
    let (mut ce, mut acc, mut total) = (0.0, 0.0, 0usize);
    for b in batches {
        let (l, a, n) = loss(net, b)?;
        ce += l.to_scalar::<f32>()? as f64 * n as f64;
        acc += a * n as f64;
        total += n;
    }
    let n = total.max(1) as f64;
    Ok((ce / n, acc / n))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Arch, Config};
    use crate::nn::init::seeded;
    use crate::train::optim::AdamWConfig;

    fn batch(cfg: &Config) -> Batch {
        crate::test_util::shape_batch(cfg, 10, 30)
    }

    #[test]
    fn teacher_forcing_shifts_by_one_and_ends_in_eos() {
        let cfg = Config { arch: Arch::Ar { layers: 1 }, ..Config::micro() };
        let b = batch(&cfg);
        let vocab = Vocab::new(cfg.bins).unwrap();
        let t = teacher(&b, vocab, &Device::Cpu).unwrap();
        let ids: Vec<Vec<u32>> = t.ids.to_vec2().unwrap();
        let l = b.s + 1;
        for (i, row) in ids.iter().enumerate() {
            let n = b.valid[i * b.s..(i + 1) * b.s].iter().filter(|&&v| v).count();
            assert_eq!(row[0], vocab.bos());
            assert_eq!(&row[1..=n], &b.x1[i * b.s..i * b.s + n]);
            assert_eq!(&t.target[i * l..i * l + n], &b.x1[i * b.s..i * b.s + n]);
            assert_eq!(t.target[i * l + n], cfg.bins, "[EOS] after the last token");
            assert_eq!(t.scored[i * l..(i + 1) * l].iter().filter(|&&s| s).count(), n + 1);
        }
    }

    #[test]
    fn steps_lower_the_loss_on_a_fixed_batch() {
        let cfg = Config { arch: Arch::Ar { layers: 2 }, ..Config::micro() };
        let (vm, net) = seeded(&cfg, 2, &Device::Cpu, ArNet::new).unwrap();
        let mut opt = AdamW::new(&vm, AdamWConfig { lr: 3e-3, warmup: 1, ..Default::default() }).unwrap();
        let b = batch(&cfg);
        let first = step(&net, &b, &mut opt).unwrap();
        let mut last = first;
        for _ in 0..30 {
            last = step(&net, &b, &mut opt).unwrap();
        }
        assert!(last.total < 0.7 * first.total, "{} → {}", first.total, last.total);
        let (ce, acc) = evaluate(&net, std::slice::from_ref(&b)).unwrap();
        assert!(ce.is_finite() && (0.0..=1.0).contains(&acc));
    }
}

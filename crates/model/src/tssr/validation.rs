//! Held-out validation of the TSSR denoiser: the sculptor's masked-token loss and accuracy at fixed
//! noise levels, the run's quality signal between checkpoints.

use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tssr_mesh::tokenizer::Vocab;

use crate::data::{derive, Item, TAG_VALIDATION};
use crate::error::Result;
use crate::nn::context::Task;
use crate::train::batch::Batch;
use crate::train::loss::{mask_f32, weighted_cross_entropy, Validation};
use crate::tssr::network::{LevelInputs, TssrNet};
use crate::tssr::noise::mask_noise;

/// The sculptor's masked-token CE and accuracy on held-out `items` at t ∈ {¼, ½, ¾}, with masks
/// drawn from `seed` (the same every time: comparable across a run); no gradient, no update. The
/// masks are the paper's i.i.d. noise whatever the run's region mask share, so runs with and without
/// region noise are scored alike.
pub fn score(net: &TssrNet, items: &[Item], seed: u64, device: &Device) -> Result<Validation> {
    let cfg = net.config();
    let vocab = Vocab::new(cfg.bins)?;
    let (mut loss, mut correct, mut masked_total, mut n) = (0.0, 0usize, 0usize, 0usize);
    for (i, item) in items.iter().enumerate() {
        let batch = Batch::new(&[(&item.tokens, &item.cloud)], vocab, device)?;
        let latents = net.context.encoder.forward(&batch.points)?;
        let levels = LevelInputs::new(cfg, batch.s, None, device)?;
        for (j, t) in [0.25f64, 0.5, 0.75].into_iter().enumerate() {
            let mut rng = ChaCha8Rng::seed_from_u64(derive(seed, TAG_VALIDATION, (i * 3 + j) as u64));
            let (x, masked) = mask_noise(&batch.x1, &batch.valid, t, vocab.mask(), &mut rng);
            if !masked.iter().any(|&m| m) {
                continue;
            }
            let tt = Tensor::new(&[t as f32], device)?;
            let ctx = net.context_tokens(&latents, &tt, Task::Sculptor)?;
            let logits = net.forward(&Tensor::from_vec(x, (1, batch.s), device)?, &levels, &ctx, false)?.logits;
            let flat = logits.reshape((batch.s, cfg.bins as usize))?;
            let target = Tensor::from_vec(batch.x1.clone(), batch.s, device)?;
            loss += weighted_cross_entropy(&flat, &target, &mask_f32(&masked, device)?)?.to_scalar::<f32>()? as f64;
            let pred: Vec<u32> = flat.argmax(1)?.to_vec1()?;
            correct += (0..batch.s).filter(|&k| masked[k] && pred[k] == batch.x1[k]).count();
            masked_total += masked.iter().filter(|&&m| m).count();
            n += 1;
        }
    }
    Ok(Validation { mask_loss: loss / n.max(1) as f64, masked_accuracy: correct as f64 / masked_total.max(1) as f64 })
}

//! The TSSR-only losses of Algorithm 1 (method.md §4): L_φ's BCE and L_connection (the CE both
//! networks use is [`crate::train::loss`]).

use candle_core::Tensor;

use crate::error::Result;
use crate::train::batch::Groups;

/// Σ w·BCE(σ(x), y) / Σ w, computed stably as max(x, 0) − x·y + log(1 + e^{−|x|}). Used for L_φ.
pub fn weighted_bce_with_logits(x: &Tensor, y: &Tensor, weight: &Tensor) -> Result<Tensor> {
    let relu = x.relu()?;
    let soft = (x.abs()?.neg()?.exp()? + 1.0)?.log()?;
    let per = ((relu - (x * y)?)? + soft)?;
    let denom = weight.sum_all()?.to_scalar::<f32>()?.max(1.0) as f64;
    Ok(((per * weight)?.sum_all()? / denom)?)
}

/// L_connection (Eq. 7–10): for every shared-vertex group and coordinate, the mean L1 distance of each
/// member's logits to the group's mean logits, averaged over groups (and the 3 coordinates and V
/// classes). logits `[B, S, V]`.
pub fn connection_loss(logits: &Tensor, groups: &Groups) -> Result<Tensor> {
    let (b, s, v) = logits.dims3()?;
    let device = logits.device();
    if groups.counts.is_empty() {
        return Ok(Tensor::zeros((), logits.dtype(), device)?);
    }
    let m = groups.offsets.len();
    let n_groups = groups.counts.len();
    let flat = logits.reshape((b * s, v))?;
    // Token rows z, y, x of every member corner: [M·3].
    let rows: Vec<u32> = groups.offsets.iter().flat_map(|&o| [o, o + 1, o + 2]).collect();
    let rows = Tensor::from_vec(rows, m * 3, device)?;
    let members = flat.index_select(&rows, 0)?.reshape((m, 3 * v))?; // [M, 3V]
    let gid = Tensor::from_slice(&groups.gid, m, device)?;
    let sums = Tensor::zeros((n_groups, 3 * v), logits.dtype(), device)?.index_add(&gid, &members, 0)?; // [G, 3V]
    let counts: Vec<f32> = groups.counts.iter().map(|&c| c as f32).collect();
    let counts = Tensor::from_vec(counts, (n_groups, 1), device)?;
    let mean = sums.broadcast_div(&counts)?; // [G, 3V]
    let dev = (members - mean.index_select(&gid, 0)?)?.abs()?.sum(1)?; // [M]
                                                                       // Member weight: 1 / (|G_g| · #groups · 3 · V), so the sum is the mean over groups of the mean over members.
    let w: Vec<f32> = groups
        .gid
        .iter()
        .map(|&g| 1.0 / (groups.counts[g as usize] as f32 * n_groups as f32 * 3.0 * v as f32))
        .collect();
    let w = Tensor::from_vec(w, m, device)?.to_dtype(logits.dtype())?;
    Ok((dev * w)?.sum_all()?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn bce_matches_definition() {
        let d = Device::Cpu;
        let x = Tensor::new(&[-3f32, 0.5, 40.0], &d).unwrap();
        let y = Tensor::new(&[0f32, 1., 1.], &d).unwrap();
        let w = Tensor::new(&[1f32, 1., 1.], &d).unwrap();
        let got: f32 = weighted_bce_with_logits(&x, &y, &w).unwrap().to_scalar().unwrap();
        let s = |z: f32| 1.0 / (1.0 + (-z).exp());
        let want = (-(1.0 - s(-3.0)).ln() - s(0.5).ln() - s(40.0).ln()) / 3.0;
        assert!((got - want).abs() < 1e-5, "{got} {want}");
    }

    #[test]
    fn connection_loss_is_zero_for_equal_copies_and_positive_otherwise() {
        let d = Device::Cpu;
        // B = 1, S = 9, V = 2. Group: corners at offsets 0 and 3.
        let mut v = vec![0f32; 9 * 2];
        let groups = Groups { offsets: vec![0, 3], gid: vec![0, 0], counts: vec![2] };
        let logits = Tensor::from_vec(v.clone(), (1, 9, 2), &d).unwrap();
        assert_eq!(connection_loss(&logits, &groups).unwrap().to_scalar::<f32>().unwrap(), 0.0);
        v[0] = 1.0; // member 0, z coordinate, class 0: mean 0.5, deviations 0.5 + 0.5
        let logits = Tensor::from_vec(v, (1, 9, 2), &d).unwrap();
        let got: f32 = connection_loss(&logits, &groups).unwrap().to_scalar().unwrap();
        // Σ_m |dev| · 1/(|G|·#G·3·V) = 1.0 / (2·1·3·2)
        assert!((got - 1.0 / 12.0).abs() < 1e-7, "{got}");
    }
}

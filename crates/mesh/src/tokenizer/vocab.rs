//! Token ids and quantisation (method.md §1.3, §1.6).

use crate::error::{MeshError, Result};

/// How [`Vocab::quantize_with`] rounds a coordinate that lies exactly between two bins.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Rounding {
    /// Half away from zero ([`f64::round`]): 16.5 → 17. Ours (method.md §1.3).
    #[default]
    HalfAwayFromZero,
    /// Half to even, numpy's `np.round` ([`f64::round_ties_even`]): 16.5 → 16, 46.5 → 46, −0.5 → 0.
    /// The released tokenizer (official-format.md §5 step 3).
    HalfToEven,
}

impl Rounding {
    /// Round `v` to an integer (as a float).
    #[inline]
    pub fn round(self, v: f64) -> f64 {
        match self {
            Rounding::HalfAwayFromZero => v.round(),
            Rounding::HalfToEven => v.round_ties_even(),
        }
    }
}

/// The vocabulary for `V` bins per axis: ids `0..V` are coordinates, then `[MASK]`, `[PAD]`, `[BOS]`, `[EOS]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "u32", into = "u32")]
pub struct Vocab {
    bins: u32,
}

impl Vocab {
    /// Largest supported bin count.
    pub const MAX_BINS: u32 = 1 << 16;

    /// `V` bins per axis, 2 ≤ V ≤ 65536.
    pub fn new(bins: u32) -> Result<Vocab> {
        if !(2..=Self::MAX_BINS).contains(&bins) {
            return Err(MeshError::Invalid(format!("bins must be in 2..={}, got {bins}", Self::MAX_BINS)));
        }
        Ok(Vocab { bins })
    }
    /// `V`, the number of coordinate classes (what the output head predicts).
    pub fn bins(self) -> u32 {
        self.bins
    }
    /// `[MASK]` = V.
    pub fn mask(self) -> u32 {
        self.bins
    }
    /// `[PAD]` = V + 1.
    pub fn pad(self) -> u32 {
        self.bins + 1
    }
    /// `[BOS]` = V + 2 (autoregressive baseline only).
    pub fn bos(self) -> u32 {
        self.bins + 2
    }
    /// `[EOS]` = V + 3 (autoregressive baseline only).
    pub fn eos(self) -> u32 {
        self.bins + 3
    }
    /// Embedding table size, V + 4.
    pub fn size(self) -> u32 {
        self.bins + 4
    }
    /// Whether `id` is a coordinate token.
    #[inline]
    pub fn is_coord(self, id: u32) -> bool {
        id < self.bins
    }

    /// q = clamp(round((v + 0.5)·V − 0.5), 0, V−1) for a coordinate in the normalised frame,
    /// rounding half away from zero.
    #[inline]
    pub fn quantize(self, v: f64) -> u32 {
        self.quantize_with(v, Rounding::HalfAwayFromZero)
    }

    /// q = clamp(round((v + 0.5)·V − 0.5), 0, V−1) with the given tie rule, evaluated in exactly this
    /// order: add 0.5, multiply by V, subtract 0.5, round, clip (official-format.md §5 step 3).
    #[inline]
    pub fn quantize_with(self, v: f64, rounding: Rounding) -> u32 {
        let q = rounding.round((v + 0.5) * self.bins as f64 - 0.5);
        q.clamp(0.0, (self.bins - 1) as f64) as u32
    }

    /// v = (q + 0.5)/V − 0.5, the centre of bin q.
    #[inline]
    pub fn dequantize(self, q: u32) -> f64 {
        (q as f64 + 0.5) / self.bins as f64 - 0.5
    }
}

impl TryFrom<u32> for Vocab {
    type Error = MeshError;
    fn try_from(bins: u32) -> Result<Vocab> {
        Vocab::new(bins)
    }
}

impl From<Vocab> for u32 {
    fn from(v: Vocab) -> u32 {
        v.bins
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids() {
        let v = Vocab::new(128).unwrap();
        assert_eq!((v.mask(), v.pad(), v.bos(), v.eos(), v.size()), (128, 129, 130, 131, 132));
        assert!(v.is_coord(127) && !v.is_coord(128));
        assert!(Vocab::new(1).is_err() && Vocab::new(Vocab::MAX_BINS + 1).is_err());
    }

    #[test]
    fn tie_rounding() {
        // Exact ties of the grid: (v + 0.5)·64 − 0.5 = 16.5, 46.5 and −0.5.
        let v = Vocab::new(64).unwrap();
        let at = |t: f64| (t + 0.5) / 64.0 - 0.5;
        assert_eq!(((at(16.5) + 0.5) * 64.0 - 0.5, (at(46.5) + 0.5) * 64.0 - 0.5), (16.5, 46.5));
        assert_eq!(v.quantize_with(at(16.5), Rounding::HalfToEven), 16);
        assert_eq!(v.quantize_with(at(46.5), Rounding::HalfToEven), 46);
        assert_eq!(v.quantize_with(-0.5, Rounding::HalfToEven), 0);
        assert_eq!(v.quantize_with(at(17.5), Rounding::HalfToEven), 18);
        // Ours rounds half away from zero.
        assert_eq!((v.quantize(at(16.5)), v.quantize(at(46.5)), v.quantize(-0.5)), (17, 47, 0));
        assert_eq!(Rounding::HalfToEven.round(-0.5), 0.0);
        assert_eq!(Rounding::HalfToEven.round(-1.5), -2.0);
        assert_eq!(Rounding::HalfAwayFromZero.round(-0.5), -1.0);
    }

    #[test]
    fn quantize_dequantize() {
        for bins in [2, 3, 64, 128, 1024] {
            let v = Vocab::new(bins).unwrap();
            assert_eq!(v.quantize(-0.5), 0);
            assert_eq!(v.quantize(0.5), bins - 1);
            assert_eq!(v.quantize(-3.0), 0);
            assert_eq!(v.quantize(3.0), bins - 1);
            for q in 0..bins {
                assert_eq!(v.quantize(v.dequantize(q)), q);
                assert_eq!(v.quantize(v.dequantize(q) as f32 as f64), q, "f32 round trip");
            }
        }
    }
}

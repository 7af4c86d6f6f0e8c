//! The authors' released tokenizer (`MeshTokenizer`, `mesh_features.py` path), bit for bit:
//! official-format.md §5.
//!
//! Encoding is the shared pipeline of [`super::encode`] under [`Convention::Released`] (steps 1–5),
//! plus the released id layout of step 6: 9×BOS, 9 tokens per face, 9×EOS, with BOS = R, EOS = R + 1,
//! PAD = R + 2 and the tokenizer's MASK = R + 3. These ids are a vocabulary of their own
//! ([`ReleasedVocab`]); ours ([`Vocab`]) is unchanged.
//!
//! Decoding is the pipeline's `postprocess_output_ids` + `MeshTokenizer.detokenize` ("Detokenise"
//! steps 1–7): no merging or cleaning, one triangle per 9 ids, NaN for a face that is not all
//! coordinates, as a [`TriangleSoup`] in the z-up unit frame, and its float16, y-up variant.
//!
//! ```
//! use tssr_mesh::tokenizer::released::ReleasedTokenizer;
//!
//! let tok = ReleasedTokenizer::new(64).unwrap();
//! let vertices = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
//! let faces = [[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]];
//! let ids = tok.encode(&vertices, &faces).unwrap();
//! assert_eq!(ids.len(), 9 + 4 * 9 + 9);
//! let soup = tok.detokenize(&ids); // the BOS and EOS groups become NaN faces
//! assert_eq!((soup.len(), soup.num_valid()), (6, 4));
//! assert_eq!(soup.to_mesh().num_faces(), 4);
//! ```

use crate::error::Result;
use crate::geom::V3;
use crate::mesh::Mesh;

use super::encode::{tokenize_with, Convention, Tokenized, TokenizerOptions};
use super::frame::UpAxis;
use super::seq::TOKENS_PER_FACE;
use super::vocab::Vocab;

/// The number of BOS ids before the face tokens (`bos_len`, official-format.md §1.4).
pub const BOS_LEN: usize = 9;
/// The number of EOS ids after the face tokens (`eos_len`, official-format.md §1.4).
pub const EOS_LEN: usize = 9;

/// The released id layout for R bins (official-format.md §5 "Ids"): coordinates `0..R`, then BOS = R,
/// EOS = R + 1, PAD = R + 2, the tokenizer's MASK = R + 3; `vocab_size` = R + 4.
///
/// The network's mask id is R (= BOS), because its `codebook_size` is R: see
/// [`ReleasedVocab::network_mask`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ReleasedVocab {
    coords: Vocab,
}

impl ReleasedVocab {
    /// R bins per axis (`n_discrete_size`), 2 ≤ R ≤ [`Vocab::MAX_BINS`].
    pub fn new(bins: u32) -> Result<ReleasedVocab> {
        Ok(ReleasedVocab { coords: Vocab::new(bins)? })
    }
    /// R, the number of coordinate classes.
    pub fn bins(self) -> u32 {
        self.coords.bins()
    }
    /// The coordinate grid (quantisation and bin centres are shared with ours).
    pub fn coords(self) -> Vocab {
        self.coords
    }
    /// BOS = R.
    pub fn bos(self) -> u32 {
        self.bins()
    }
    /// EOS = R + 1.
    pub fn eos(self) -> u32 {
        self.bins() + 1
    }
    /// PAD = R + 2.
    pub fn pad(self) -> u32 {
        self.bins() + 2
    }
    /// The tokenizer's MASK = R + 3 (unused by the released pipeline).
    pub fn mask(self) -> u32 {
        self.bins() + 3
    }
    /// The id the network masks with: R (= BOS), its `codebook_size`.
    pub fn network_mask(self) -> u32 {
        self.bins()
    }
    /// `vocab_size` = R + 4.
    pub fn size(self) -> u32 {
        self.bins() + 4
    }
    /// Whether `id` is a coordinate, `0..R`.
    #[inline]
    pub fn is_coord(self, id: u32) -> bool {
        self.coords.is_coord(id)
    }
    /// The released dequantisation of a coordinate id: ((id + 0.5)/R)·1.0 + (−0.5) in float32
    /// ("Detokenise" step 5), in (−0.5, 0.5).
    #[inline]
    pub fn dequantize(self, id: u32) -> f32 {
        (id as f32 + 0.5) / self.bins() as f32 * 1.0 + (-0.5)
    }
}

/// The released tokenizer: [`Convention::Released`] encoding with the released ids, and the released
/// detokeniser.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ReleasedTokenizer {
    vocab: ReleasedVocab,
}

impl ReleasedTokenizer {
    /// The tokenizer for R = `bins` (`n_discrete_size`: 1024 for the 2B checkpoint).
    pub fn new(bins: u32) -> Result<ReleasedTokenizer> {
        Ok(ReleasedTokenizer { vocab: ReleasedVocab::new(bins)? })
    }
    /// Its ids.
    pub fn vocab(&self) -> ReleasedVocab {
        self.vocab
    }
    /// The options it runs the shared pipeline with: y-up input (the file frame), normalised.
    pub fn options(&self) -> TokenizerOptions {
        TokenizerOptions { vocab: self.vocab.coords(), up: UpAxis::Y, normalize: true }
    }

    /// Steps 1–2 for every vertex: y-up → z-up ([`UpAxis::to_internal_matmul`]), then
    /// (v − c)/s·2 into [−1, 1] over the box of all vertices (the fixtures' `tok_*_norm_vertices`).
    /// Errors when the box has no extent.
    pub fn normalize_vertices(&self, vertices: &[V3]) -> Result<Vec<V3>> {
        let frame = Convention::Released.fit_frame(vertices, &[], UpAxis::Y)?;
        let n = frame.normalization.expect("fit_frame normalises");
        Ok(vertices.iter().map(|&v| n.apply_signed(UpAxis::Y.to_internal_matmul(v))).collect())
    }

    /// Steps 1–3 for every vertex, before any cleaning: the grid cell `[x, y, z]` of each y-up
    /// input vertex (the fixtures' `tok_*_quant_vertices`). Errors when the box has no extent.
    pub fn quantize_vertices(&self, vertices: &[V3]) -> Result<Vec<[u32; 3]>> {
        let opts = self.options();
        let frame = Convention::Released.fit_frame(vertices, &[], opts.up)?;
        Ok(vertices.iter().map(|&v| Convention::Released.quantize(&frame, opts.vocab, v)).collect())
    }

    /// Steps 1–5 on a y-up mesh: the clean, sorted grid mesh. `tokens` are the 9F face tokens of
    /// step 6, (z, y, x) per vertex, without BOS/EOS (what the network is given and samples).
    ///
    /// Errors on a non-finite coordinate, a face index out of range, or a mesh with no extent.
    pub fn tokenize(&self, vertices: &[V3], faces: &[[u32; 3]]) -> Result<Tokenized> {
        tokenize_with(vertices, faces, &self.options(), Convention::Released)
    }

    /// [`ReleasedTokenizer::tokenize`] of a [`Mesh`] (f32 coordinates, widened exactly to f64).
    pub fn tokenize_mesh(&self, mesh: &Mesh) -> Result<Tokenized> {
        let vertices: Vec<V3> = mesh.vertices().iter().map(|v| v.map(f64::from)).collect();
        self.tokenize(&vertices, mesh.faces())
    }

    /// Steps 1–6: the released token ids of a y-up mesh, 9×BOS + 9F face tokens + 9×EOS
    /// (`MeshTokenizer.preprocess(split=False)`; the fixtures' `tok_*_ids`).
    pub fn encode(&self, vertices: &[V3], faces: &[[u32; 3]]) -> Result<Vec<u32>> {
        Ok(self.add_special_tokens(self.tokenize(vertices, faces)?.tokens.as_slice()))
    }

    /// Step 6's framing: 9×BOS, then `face_tokens`, then 9×EOS.
    pub fn add_special_tokens(&self, face_tokens: &[u32]) -> Vec<u32> {
        let mut ids = Vec::with_capacity(BOS_LEN + face_tokens.len() + EOS_LEN);
        ids.extend(std::iter::repeat_n(self.vocab.bos(), BOS_LEN));
        ids.extend_from_slice(face_tokens);
        ids.extend(std::iter::repeat_n(self.vocab.eos(), EOS_LEN));
        ids
    }

    /// The pipeline's `postprocess_output_ids`, "Detokenise" steps 1–3: every id after the first EOS
    /// becomes EOS, BOS and EOS become PAD, and the sequence is cut to a multiple of 9.
    pub fn postprocess_output_ids(&self, ids: &[u32]) -> Vec<u32> {
        let (bos, eos, pad) = (self.vocab.bos(), self.vocab.eos(), self.vocab.pad());
        let first_eos = ids.iter().position(|&t| t == eos).unwrap_or(ids.len());
        let keep = ids.len() / TOKENS_PER_FACE * TOKENS_PER_FACE;
        (0..keep)
            .map(|i| {
                let t = if i > first_eos { eos } else { ids[i] };
                if t == bos || t == eos {
                    pad
                } else {
                    t
                }
            })
            .collect()
    }

    /// "Detokenise" steps 1–6: one triangle per 9 ids, `[x, y, z]` per corner in the z-up unit frame,
    /// NaN for a face with any id that is not a coordinate (the fixtures' `tok_*_recon`).
    ///
    /// Takes a full sequence (BOS and EOS groups become NaN faces, F + 2 in all) or the sampler's 9F
    /// face tokens (exactly F faces; a still-masked id R, = BOS, makes its face NaN).
    ///
    /// The released code makes a face NaN when it holds a PAD (every BOS and EOS is PAD by then); here
    /// every id ≥ R does, so a tokenizer MASK (R + 3) or an out-of-range id is NaN too rather than a
    /// point outside the unit box. The released pipeline never produces those ids.
    pub fn detokenize(&self, ids: &[u32]) -> TriangleSoup {
        let ids = self.postprocess_output_ids(ids);
        let faces = ids
            .chunks_exact(TOKENS_PER_FACE)
            .map(|face| {
                if face.iter().all(|&t| self.vocab.is_coord(t)) {
                    let corner = |k: usize| {
                        let [z, y, x] = [face[3 * k], face[3 * k + 1], face[3 * k + 2]];
                        [x, y, z].map(|t| self.vocab.dequantize(t))
                    };
                    [corner(0), corner(1), corner(2)]
                } else {
                    [[f32::NAN; 3]; 3]
                }
            })
            .collect();
        TriangleSoup { faces }
    }

    /// [`ReleasedTokenizer::detokenize`] as a [`Mesh`] in the z-up unit frame: NaN faces dropped,
    /// 3 fresh vertices per face.
    pub fn decode_mesh(&self, ids: &[u32]) -> Mesh {
        self.detokenize(ids).to_mesh()
    }
}

/// Triangles as corner positions, `[x, y, z]` per corner; a face the detokeniser rejected is all NaN.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriangleSoup {
    faces: Vec<[[f32; 3]; 3]>,
}

impl TriangleSoup {
    /// Wrap faces.
    pub fn new(faces: Vec<[[f32; 3]; 3]>) -> TriangleSoup {
        TriangleSoup { faces }
    }
    /// The faces, NaN ones included.
    pub fn faces(&self) -> &[[[f32; 3]; 3]] {
        &self.faces
    }
    /// The faces, consuming the soup.
    pub fn into_faces(self) -> Vec<[[f32; 3]; 3]> {
        self.faces
    }
    /// The number of faces, NaN ones included.
    pub fn len(&self) -> usize {
        self.faces.len()
    }
    /// Whether there is no face at all.
    pub fn is_empty(&self) -> bool {
        self.faces.is_empty()
    }
    /// The number of faces whose corners are all finite.
    pub fn num_valid(&self) -> usize {
        self.valid_faces().count()
    }
    /// The faces whose corners are all finite.
    pub fn valid_faces(&self) -> impl Iterator<Item = &[[f32; 3]; 3]> + '_ {
        self.faces.iter().filter(|f| f.iter().flatten().all(|c| c.is_finite()))
    }

    /// "Detokenise" step 7, the pipeline's final mesh: every coordinate cast to float16 (round to
    /// nearest even), then rotated z-up → y-up, (x, y, z) → (x, z, −y) (the fixtures'
    /// `tok_*_recon_yup`). NaN stays NaN.
    pub fn to_y_up_f16(&self) -> TriangleSoup {
        let faces = self.faces.iter().map(|f| f.map(|c| c.map(round_to_f16)).map(|[x, y, z]| [x, z, -y])).collect();
        TriangleSoup { faces }
    }

    /// The valid faces as a [`Mesh`], 3 fresh vertices per face, as the released PLY writer writes
    /// them (NaN faces dropped).
    pub fn to_mesh(&self) -> Mesh {
        let vertices: Vec<[f32; 3]> = self.valid_faces().flatten().copied().collect();
        let faces = (0..vertices.len() as u32 / 3).map(|f| [3 * f, 3 * f + 1, 3 * f + 2]).collect();
        Mesh::new(vertices, faces).expect("finite corners, faces index them")
    }
}

/// `x` rounded to the nearest float16 (ties to even), as float32: torch's `.half().float()`.
/// Overflow gives ±∞, values below half the smallest subnormal give ±0, NaN stays NaN.
pub fn round_to_f16(x: f32) -> f32 {
    f16_bits_to_f32(f32_to_f16_bits(x))
}

/// IEEE binary32 → binary16, round to nearest even.
fn f32_to_f16_bits(x: f32) -> u16 {
    let b = x.to_bits();
    let sign = ((b >> 16) & 0x8000) as u16;
    let exp = ((b >> 23) & 0xff) as i32;
    let man = b & 0x7f_ffff;
    if exp == 0xff {
        // ∞ stays ∞; NaN stays a (quiet) NaN.
        return sign | 0x7c00 | if man != 0 { 0x0200 | (man >> 13) as u16 } else { 0 };
    }
    // Round the integer `m` shifted right by `shift`, to nearest, ties to even.
    let round_shift = |m: u32, shift: u32| {
        let r = m >> shift;
        let rem = m & ((1 << shift) - 1);
        let half = 1 << (shift - 1);
        if rem > half || (rem == half && r & 1 == 1) {
            r + 1
        } else {
            r
        }
    };
    let e = exp - 127 + 15; // the float16 biased exponent
    if e >= 0x1f {
        return sign | 0x7c00;
    }
    if e <= 0 {
        // A float16 subnormal (or 0): units of 2^-24, from the 24-bit significand with its leading 1.
        if e < -10 {
            return sign;
        }
        return sign | round_shift(man | 0x80_0000, (14 - e) as u32) as u16;
    }
    // A carry out of the mantissa increments the exponent, and to ∞ past the largest finite value.
    sign | round_shift(((e as u32) << 23) | man, 13) as u16
}

/// IEEE binary16 → binary32 (exact).
fn f16_bits_to_f32(h: u16) -> f32 {
    let sign = u32::from(h & 0x8000) << 16;
    let exp = u32::from((h >> 10) & 0x1f);
    let man = u32::from(h & 0x3ff);
    let bits = match exp {
        0 => {
            let v = man as f32 * (1.0 / 16_777_216.0); // man · 2^-24, exact
            return if sign != 0 { -v } else { v };
        }
        0x1f => sign | 0x7f80_0000 | (man << 13),
        _ => sign | ((exp + 112) << 23) | (man << 13),
    };
    f32::from_bits(bits)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn ids() {
        let v = ReleasedVocab::new(64).unwrap();
        assert_eq!((v.bos(), v.eos(), v.pad(), v.mask(), v.network_mask(), v.size()), (64, 65, 66, 67, 64, 68));
        assert!(v.is_coord(63) && !v.is_coord(64));
        assert!(ReleasedVocab::new(1).is_err());
    }

    #[test]
    fn postprocess() {
        let tok = ReleasedTokenizer::new(16).unwrap();
        let (bos, eos, pad) = (16, 17, 18);
        // After the first EOS everything is EOS, then BOS/EOS → PAD, then cut to a multiple of 9.
        let ids = [bos, 1, 2, eos, 3, 4, 5, 6, 7, 8, 9, 10];
        assert_eq!(tok.postprocess_output_ids(&ids), vec![pad, 1, 2, pad, pad, pad, pad, pad, pad]);
        assert_eq!(tok.postprocess_output_ids(&[1, 2, 3]), Vec::<u32>::new());
        let face = [0, 1, 2, 3, 4, 5, 6, 7, 8];
        assert_eq!(tok.postprocess_output_ids(&face), face.to_vec());
    }

    #[test]
    fn detokenize_faces() {
        let tok = ReleasedTokenizer::new(16).unwrap();
        let good = [0, 1, 2, 3, 4, 5, 15, 14, 13];
        let masked = [0, 1, 2, 16, 4, 5, 6, 7, 8]; // the network's mask id R
        let tok_mask = [0, 1, 2, 19, 4, 5, 6, 7, 8]; // the tokenizer's MASK R + 3
        let ids: Vec<u32> = [&good[..], &masked, &tok_mask, &[1, 2]].concat();
        let soup = tok.detokenize(&ids);
        assert_eq!((soup.len(), soup.num_valid()), (3, 1));
        let d = |t: u32| (t as f32 + 0.5) / 16.0 - 0.5;
        // (z, y, x) tokens → [x, y, z] corners.
        assert_eq!(soup.faces()[0], [[d(2), d(1), d(0)], [d(5), d(4), d(3)], [d(13), d(14), d(15)]]);
        assert!(soup.faces()[1].iter().flatten().all(|c| c.is_nan()));
        assert!(soup.faces()[2].iter().flatten().all(|c| c.is_nan()));
        let m = soup.to_mesh();
        assert_eq!((m.num_vertices(), m.num_faces()), (3, 1));
        let y = soup.to_y_up_f16();
        assert_eq!(y.faces()[0][0], [round_to_f16(d(2)), round_to_f16(d(0)), -round_to_f16(d(1))]);
        assert_eq!(y.num_valid(), 1);
    }

    #[test]
    fn f16_every_value_round_trips_and_ties_go_to_even() {
        for h in 0..=u16::MAX {
            let x = f16_bits_to_f32(h);
            if x.is_nan() {
                assert!(round_to_f16(x).is_nan());
                continue;
            }
            assert_eq!(f32_to_f16_bits(x), h, "{h:#06x}");
            // The midpoint to the next float16 (same sign) rounds to the even one of the two.
            let next = h.wrapping_add(1);
            if h & 0x7fff < 0x7c00 && next & 0x7fff <= 0x7c00 {
                // Past the largest finite value the next step would be 2^16.
                let b = if next & 0x7fff == 0x7c00 { 65536f32.copysign(x) } else { f16_bits_to_f32(next) };
                let (a, b) = (x as f64, b as f64);
                let mid = ((a + b) / 2.0) as f32; // exact: float16 midpoints fit in float32
                assert_eq!(mid as f64, (a + b) / 2.0);
                let even = if h & 1 == 0 { h } else { next };
                if next & 0x7fff == 0x7c00 {
                    // Half-way past the largest finite value overflows to ∞ (an even code).
                    assert_eq!(f32_to_f16_bits(mid), next, "{h:#06x}");
                } else {
                    assert_eq!(f32_to_f16_bits(mid), even, "{h:#06x}");
                }
                // Just below / above the midpoint goes to the nearer one.
                let toward_zero = f32::from_bits(mid.to_bits() - 1);
                let away = f32::from_bits(mid.to_bits() + 1);
                assert_eq!(f32_to_f16_bits(toward_zero), h, "{h:#06x}");
                assert_eq!(f32_to_f16_bits(away), next, "{h:#06x}");
            }
        }
        assert_eq!(round_to_f16(1e6), f32::INFINITY);
        assert_eq!(round_to_f16(-1e-9).to_bits(), (-0.0f32).to_bits());
        assert_eq!(round_to_f16(65504.0), 65504.0);
    }

    /// A random y-up mesh on a coarse lattice: merges, exact ties, collinear and duplicate faces.
    fn arb_parts() -> impl Strategy<Value = (Vec<V3>, Vec<[u32; 3]>)> {
        (3usize..30).prop_flat_map(|nv| {
            (
                prop::collection::vec(prop::array::uniform3(-8i32..8), nv),
                prop::collection::vec(prop::array::uniform3(0..nv as u32), 1..40),
                prop::sample::select(vec![0.25, 0.37, 1.0]),
            )
                .prop_map(|(vs, fs, step)| (vs.into_iter().map(|v| v.map(|c| c as f64 * step)).collect(), fs))
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        /// Sorted unique vertices in (z, y, x), min-first faces, sorted unique faces, no face of zero
        /// area, every vertex used; the ids are 9×BOS + 9F + 9×EOS and detokenise to the bin centres.
        #[test]
        fn released_invariants((vs, fs) in arb_parts(), bins in prop::sample::select(vec![4u32, 7, 64, 1024])) {
            let tok = ReleasedTokenizer::new(bins).unwrap();
            let t = tok.tokenize(&vs, &fs);
            prop_assume!(t.is_ok(), "a mesh with no extent");
            let t = t.unwrap();
            let keys: Vec<_> = t.vertices.iter().map(|&[x, y, z]| (z, y, x)).collect();
            prop_assert!(keys.windows(2).all(|w| w[0] < w[1]));
            prop_assert!(t.vertices.iter().flatten().all(|&c| c < bins));
            prop_assert!(t.faces.iter().all(|f| f[0] < f[1] && f[0] < f[2]));
            prop_assert!(t.faces.windows(2).all(|w| w[0] < w[1]));
            let mut sets: Vec<_> = t.faces.iter().map(|f| { let mut s = *f; s.sort_unstable(); s }).collect();
            sets.sort_unstable();
            sets.dedup();
            prop_assert_eq!(sets.len(), t.faces.len());
            for f in &t.faces {
                let [a, b, c] = f.map(|i| t.vertices[i as usize].map(i64::from));
                let (e1, e2) = ([b[0] - a[0], b[1] - a[1], b[2] - a[2]], [c[0] - a[0], c[1] - a[1], c[2] - a[2]]);
                let cross = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
                prop_assert!(cross != [0, 0, 0], "zero-area face {:?}", f);
            }
            let mut used = vec![false; t.vertices.len()];
            t.faces.iter().flatten().for_each(|&i| used[i as usize] = true);
            prop_assert!(used.iter().all(|&u| u));
            prop_assert_eq!(t.report.degenerate_faces + t.report.duplicate_faces + t.faces.len(), fs.len());

            let ids = tok.encode(&vs, &fs).unwrap();
            prop_assert_eq!(ids.len(), 9 * t.faces.len() + 18);
            prop_assert!(ids[..9].iter().all(|&i| i == bins) && ids[ids.len() - 9..].iter().all(|&i| i == bins + 1));
            let soup = tok.detokenize(&ids);
            prop_assert_eq!((soup.len(), soup.num_valid()), (t.faces.len() + 2, t.faces.len()));
            let centre = |q: [u32; 3]| q.map(|c| tok.vocab().dequantize(c));
            for (got, f) in soup.faces()[1..].iter().zip(&t.faces) {
                prop_assert_eq!(*got, f.map(|i| centre(t.vertices[i as usize])));
            }
        }
    }
}

/// The recorded official outputs (official-format.md §8), every `tok_*` / `tok1024_*` stage, exactly.
#[cfg(test)]
mod fixture {
    use super::*;
    use safetensors::{Dtype, SafeTensors};

    const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/official-fixture/dev");

    struct Files {
        inputs: Vec<u8>,
        outputs: Vec<u8>,
        /// `n_discrete_size` of the fixture's tokenizer config.
        bins: u32,
    }

    fn load() -> Option<Files> {
        let dir = std::path::Path::new(DIR);
        if !dir.join("outputs.safetensors").exists() {
            eprintln!(
                "SKIPPED: the official fixture is not at {} (the tokenizer fixture tests did not run)",
                dir.display()
            );
            return None;
        }
        let read = |f: &str| std::fs::read(dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        let manifest: serde_json::Value = serde_json::from_slice(&read("manifest.json")).unwrap();
        let bins = manifest["configs"]["tokenizer"]["n_discrete_size"].as_u64().expect("n_discrete_size") as u32;
        Some(Files { inputs: read("inputs.safetensors"), outputs: read("outputs.safetensors"), bins })
    }

    /// A tensor's shape and its little-endian elements of `N` bytes.
    fn raw<const N: usize>(st: &SafeTensors, name: &str, dtype: Dtype) -> (Vec<usize>, Vec<[u8; N]>) {
        let t = st.tensor(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(t.dtype(), dtype, "{name}");
        let data = t.data().chunks_exact(N).map(|c| c.try_into().unwrap()).collect();
        (t.shape().to_vec(), data)
    }
    fn f64s(st: &SafeTensors, name: &str) -> (Vec<usize>, Vec<f64>) {
        let (s, d) = raw::<8>(st, name, Dtype::F64);
        (s, d.into_iter().map(f64::from_le_bytes).collect())
    }
    fn f32s(st: &SafeTensors, name: &str) -> (Vec<usize>, Vec<f32>) {
        let (s, d) = raw::<4>(st, name, Dtype::F32);
        (s, d.into_iter().map(f32::from_le_bytes).collect())
    }
    fn i32s(st: &SafeTensors, name: &str) -> (Vec<usize>, Vec<i32>) {
        let (s, d) = raw::<4>(st, name, Dtype::I32);
        (s, d.into_iter().map(i32::from_le_bytes).collect())
    }
    fn triples<T: Copy>(v: &[T]) -> Vec<[T; 3]> {
        v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
    }
    fn ints<const N: usize>(v: &[[u32; N]]) -> Vec<i32> {
        v.iter().flatten().map(|&c| c as i32).collect()
    }

    /// Bitwise equal (so −0 ≠ +0), NaN = NaN.
    fn assert_f64_exact(name: &str, got: &[f64], want: &[f64]) {
        assert_eq!(got.len(), want.len(), "{name}: length");
        let bad: Vec<_> = got
            .iter()
            .zip(want)
            .enumerate()
            .filter(|(_, (g, w))| g.to_bits() != w.to_bits() && !(g.is_nan() && w.is_nan()))
            .take(5)
            .collect();
        assert!(bad.is_empty(), "{name}: elements differ, first (index, (got, want)): {bad:?}");
    }
    /// The same check on f32 (widening to f64 is exact and keeps −0 and NaN apart from the rest).
    fn assert_f32_exact(name: &str, got: &[f32], want: &[f32]) {
        let widen = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<_>>();
        assert_f64_exact(name, &widen(got), &widen(want));
    }

    /// Check every recorded stage of `group` (tokenizing input `input` with R = `bins`), returning the
    /// stages checked. Fails on a recorded stage it does not know, so none is skipped silently.
    fn check_group(fx: &Files, group: &str, input: &str, bins: u32) -> Vec<String> {
        let inputs = SafeTensors::deserialize(&fx.inputs).unwrap();
        let outputs = SafeTensors::deserialize(&fx.outputs).unwrap();
        let (vshape, raw_v) = f64s(&inputs, &format!("{input}_raw_vertices"));
        let (fshape, raw_f) = i32s(&inputs, &format!("{input}_raw_faces"));
        assert_eq!((vshape[1], fshape[1]), (3, 3));
        let raw_v: Vec<V3> = triples(&raw_v);
        let raw_f: Vec<[u32; 3]> = triples(&raw_f.iter().map(|&i| i as u32).collect::<Vec<_>>());

        let tok = ReleasedTokenizer::new(bins).unwrap();
        let t = tok.tokenize(&raw_v, &raw_f).unwrap();
        let ids = tok.encode(&raw_v, &raw_f).unwrap();
        let recon = tok.detokenize(&ids);
        let flat = |s: &TriangleSoup| s.faces().iter().flatten().flatten().copied().collect::<Vec<f32>>();

        let mut stages: Vec<String> =
            outputs.names().into_iter().filter(|n| n.starts_with(&format!("{group}_"))).map(str::to_owned).collect();
        stages.sort();
        assert!(!stages.is_empty(), "no stage recorded for {group}");
        for name in &stages {
            let stage = &name[group.len() + 1..];
            match stage {
                // Steps 1–2, in f64.
                "zup_vertices" => {
                    let got: Vec<f64> = raw_v.iter().flat_map(|&v| UpAxis::Y.to_internal_matmul(v)).collect();
                    assert_f64_exact(name, &got, &f64s(&outputs, name).1);
                }
                "norm_vertices" => {
                    let got: Vec<f64> = tok.normalize_vertices(&raw_v).unwrap().into_iter().flatten().collect();
                    assert_f64_exact(name, &got, &f64s(&outputs, name).1);
                }
                // Step 3, every vertex before cleaning.
                "quant_vertices" => {
                    let got = tok.quantize_vertices(&raw_v).unwrap();
                    assert_eq!(ints(&got), i32s(&outputs, name).1, "{name}");
                }
                // Steps 4–5.
                "clean_vertices_zyx" => {
                    let zyx: Vec<[u32; 3]> = t.vertices.iter().map(|&[x, y, z]| [z, y, x]).collect();
                    assert_eq!(ints(&zyx), i32s(&outputs, name).1, "{name}");
                }
                "clean_faces" => assert_eq!(ints(&t.faces), i32s(&outputs, name).1, "{name}"),
                // Step 6.
                "ids" => {
                    let (shape, want) = i32s(&outputs, name);
                    assert_eq!(shape, [1, ids.len()], "{name}: shape");
                    assert_eq!(ids.iter().map(|&i| i as i32).collect::<Vec<_>>(), want, "{name}");
                }
                // Detokenise steps 1–6, and 7.
                "recon" => {
                    let (shape, want) = f32s(&outputs, name);
                    assert_eq!(shape, [1, recon.len(), 3, 3], "{name}: shape");
                    assert_f32_exact(name, &flat(&recon), &want);
                }
                "recon_yup" => {
                    let (shape, want) = f32s(&outputs, name);
                    assert_eq!(shape, [1, recon.len(), 3, 3], "{name}: shape");
                    assert_f32_exact(name, &flat(&recon.to_y_up_f16()), &want);
                }
                _ => panic!("{name}: a recorded stage this test does not check"),
            }
        }
        // The BOS and EOS groups are the only NaN faces.
        assert_eq!((recon.len(), recon.num_valid()), (t.faces.len() + 2, t.faces.len()));
        eprintln!("{group}: {} faces ({:?}), exact: {}", t.faces.len(), t.report, stages.join(", "));
        stages
    }

    const ALL_STAGES: [&str; 8] = [
        "clean_faces",
        "clean_vertices_zyx",
        "ids",
        "norm_vertices",
        "quant_vertices",
        "recon",
        "recon_yup",
        "zup_vertices",
    ];

    fn stage_names(group: &str, stages: &[&str]) -> Vec<String> {
        stages.iter().map(|s| format!("{group}_{s}")).collect()
    }

    #[test]
    fn tok_box_tie() {
        let Some(fx) = load() else { return };
        assert_eq!(check_group(&fx, "tok_box_tie", "tok_box_tie", fx.bins), stage_names("tok_box_tie", &ALL_STAGES));
        // The box holds exact ties (16.5, 46.5): half away from zero would quantise them differently.
        let inputs = SafeTensors::deserialize(&fx.inputs).unwrap();
        let raw_v: Vec<V3> = triples(&f64s(&inputs, "tok_box_tie_raw_vertices").1);
        let tok = ReleasedTokenizer::new(fx.bins).unwrap();
        let ties = tok.normalize_vertices(&raw_v).unwrap().into_iter().flatten();
        let ties = ties.filter(|c| ((c * 0.5 + 0.5) * fx.bins as f64 - 0.5).fract().abs() == 0.5);
        let mut ties: Vec<f64> = ties.map(|c| (c * 0.5 + 0.5) * fx.bins as f64 - 0.5).collect();
        ties.sort_by(f64::total_cmp);
        ties.dedup();
        assert!(ties.contains(&16.5) && ties.contains(&46.5), "{ties:?}");
        let vocab = tok.vocab().coords();
        let half_away: Vec<[u32; 3]> = (tok.normalize_vertices(&raw_v).unwrap().iter())
            .map(|v| v.map(|c| vocab.quantize_with(c * 0.5, crate::tokenizer::Rounding::HalfAwayFromZero)))
            .collect();
        assert_ne!(half_away, tok.quantize_vertices(&raw_v).unwrap());
    }

    #[test]
    fn tok_cylinder() {
        let Some(fx) = load() else { return };
        assert_eq!(check_group(&fx, "tok_cylinder", "tok_cylinder", fx.bins), stage_names("tok_cylinder", &ALL_STAGES));
    }

    #[test]
    fn tok_obj9() {
        let Some(fx) = load() else { return };
        let want = stage_names("tok_obj9", &["clean_faces", "clean_vertices_zyx", "ids", "recon"]);
        assert_eq!(check_group(&fx, "tok_obj9", "tok_obj9", fx.bins), want);
    }

    #[test]
    fn tok1024_obj9() {
        let Some(fx) = load() else { return };
        let want = stage_names("tok1024_obj9", &["clean_faces", "clean_vertices_zyx", "ids", "recon"]);
        assert_eq!(check_group(&fx, "tok1024_obj9", "tok_obj9", 1024), want);
    }
}

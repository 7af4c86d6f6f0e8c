//! bf16 matrix products on AVX512-BF16: both operands rounded to bf16 (round to nearest even),
//! products summed in f32 by `vdpbf16ps`, the result f32 — what PyTorch's CPU autocast does for a
//! matmul, without its casts to and from bf16 tensors (the rounding happens while packing).
//!
//! The layout is the usual one of GotoBLAS-style kernels (Goto & van de Geijn 2008): operands are
//! packed into panels of [`MR`] rows of A and [`NR`] columns of B, here as *pairs* along the
//! reduction dimension (`vdpbf16ps` multiplies two bf16 pairs per 32-bit lane and adds both products
//! to an f32 lane), K is cut into blocks of `2·KC` so that a block of packed B stays in L2, and an
//! `MR × NR` micro-kernel keeps its 16 accumulators in registers.
//!
//! A reduction dimension of odd length is padded with a zero; rows and columns past the edge of a
//! panel are zero and are not stored. Denormal inputs are flushed to zero by the conversion
//! instructions (as on every bf16 unit), so the scalar packing path does the same.

use std::arch::x86_64::*;
use std::mem::MaybeUninit;

use rayon::prelude::*;

use super::view::{check_product, Mat, MatMut};

/// Rows of A per micro-panel (one broadcast each per pair of K).
pub(crate) const MR: usize = 8;
/// Columns of B per micro-panel: two AVX-512 registers of f32 accumulators per row.
pub(crate) const NR: usize = 32;
/// Pairs of K per block: a packed B block of `KC · NR` pairs per column panel is 16 KiB.
const KC: usize = 128;

/// Whether the running CPU has what the kernels use: AVX512-BF16 with AVX-512F/BW/VL. Detected once.
pub(crate) fn supported() -> bool {
    static SUPPORTED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *SUPPORTED.get_or_init(|| {
        use std::arch::is_x86_feature_detected as has;
        has!("avx512f") && has!("avx512bw") && has!("avx512vl") && has!("avx512bf16")
    })
}

/// The bf16 bits of `x`, rounded to nearest even as `vcvtneps2bf16` does: NaN stays a (quiet) NaN,
/// denormals become a zero of the same sign.
fn bf16_bits(x: f32) -> u32 {
    let b = x.to_bits();
    if x.is_nan() {
        return (b >> 16) | 0x40;
    }
    if x.abs() < f32::MIN_POSITIVE {
        return (b >> 16) & 0x8000;
    }
    (b + 0x7fff + ((b >> 16) & 1)) >> 16
}

/// `x` rounded to bf16 and back (the value the kernels multiply): the test oracle's rounding.
#[cfg(test)]
pub(crate) fn round_bf16(x: f32) -> f32 {
    f32::from_bits(bf16_bits(x) << 16)
}

/// A mask of the first `n ≤ 16` lanes.
#[inline(always)]
fn lanes(n: usize) -> __mmask16 {
    if n >= 16 {
        0xffff
    } else {
        ((1u32 << n) - 1) as __mmask16
    }
}

/// Packs `count ≤ W` lanes of a strided source into pairs along its reduction dimension:
/// `out[p·W + l] = bf16(s(l, 2p)) | bf16(s(l, 2p + 1)) << 16` for `p < ⌈k / 2⌉`, where
/// `s(l, q) = *src.add(l·ls + q·ks)`; zero for lanes `l ≥ count` and for `2p + 1 = k`.
///
/// # Safety
/// AVX512-BF16/F/BW/VL ([`supported`]); every `s(l, q)` with `l < count`, `q < k` is readable;
/// `out.len() ≥ ⌈k / 2⌉ · W`.
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512bf16")]
unsafe fn pack<const W: usize>(
    src: *const f32,
    ls: usize,
    ks: usize,
    count: usize,
    k: usize,
    out: &mut [MaybeUninit<u32>],
) {
    let kp = k.div_ceil(2);
    debug_assert!(count <= W && out.len() >= kp * W);
    if ls == 1 {
        // Lanes contiguous: two rows of the reduction at a time, 16 lanes per load, interleaved.
        for p in 0..kp {
            let row0 = src.add(2 * p * ks);
            let second = 2 * p + 1 < k;
            for l0 in (0..W).step_by(16) {
                let m = lanes(count.saturating_sub(l0));
                let v0 = _mm512_maskz_loadu_ps(m, row0.add(l0));
                let v1 = if second { _mm512_maskz_loadu_ps(m, row0.add(ks + l0)) } else { _mm512_setzero_ps() };
                let u0 = _mm512_cvtepu16_epi32(std::mem::transmute::<__m256bh, __m256i>(_mm512_cvtneps_pbh(v0)));
                let u1 = _mm512_cvtepu16_epi32(std::mem::transmute::<__m256bh, __m256i>(_mm512_cvtneps_pbh(v1)));
                let pair = _mm512_or_si512(u0, _mm512_slli_epi32::<16>(u1));
                _mm512_mask_storeu_epi32(out.as_mut_ptr().add(p * W + l0).cast(), lanes(W - l0), pair);
            }
        }
    } else if ks == 1 && W.is_multiple_of(16) {
        // Reduction contiguous: 32 values (16 pairs) of each of 16 lanes converted, then the 16 × 16
        // pairs transposed in registers so that each store writes one pair of 16 lanes.
        for l0 in (0..W).step_by(16) {
            for p0 in (0..kp).step_by(16) {
                let q0 = 2 * p0;
                let n = k - q0;
                let mut r = [_mm512_setzero_si512(); 16];
                for (l, r) in r.iter_mut().enumerate().take(count.saturating_sub(l0)) {
                    let s = src.add((l0 + l) * ls + q0);
                    let lo = _mm512_maskz_loadu_ps(lanes(n), s);
                    let hi = _mm512_maskz_loadu_ps(lanes(n.saturating_sub(16)), s.add(16));
                    *r = std::mem::transmute::<__m512bh, __m512i>(_mm512_cvtne2ps_pbh(hi, lo));
                }
                let t = transpose16(r);
                for (i, &v) in t.iter().enumerate().take(kp - p0) {
                    _mm512_storeu_si512(out.as_mut_ptr().add((p0 + i) * W + l0).cast(), v);
                }
            }
        }
    } else {
        out[..kp * W].fill(MaybeUninit::new(0));
        let out = out.as_mut_ptr().cast::<u32>(); // initialised just above
        for l in 0..count {
            for q in 0..k {
                *out.add((q / 2) * W + l) |= bf16_bits(*src.add(l * ls + q * ks)) << (16 * (q % 2));
            }
        }
    }
}

/// The transpose of a 16 × 16 matrix of 32-bit values, one row per register: interleaves of 32- and
/// 64-bit elements within 128-bit lanes, then two rounds of 128-bit lane shuffles.
///
/// # Safety
/// AVX-512F.
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn transpose16(r: [__m512i; 16]) -> [__m512i; 16] {
    let mut t = [_mm512_setzero_si512(); 16];
    for i in 0..8 {
        t[2 * i] = _mm512_unpacklo_epi32(r[2 * i], r[2 * i + 1]);
        t[2 * i + 1] = _mm512_unpackhi_epi32(r[2 * i], r[2 * i + 1]);
    }
    // u[4i + c], 128-bit lane L: rows 4i..4i+4 of column 4L + c.
    let mut u = [_mm512_setzero_si512(); 16];
    for i in 0..4 {
        u[4 * i] = _mm512_unpacklo_epi64(t[4 * i], t[4 * i + 2]);
        u[4 * i + 1] = _mm512_unpackhi_epi64(t[4 * i], t[4 * i + 2]);
        u[4 * i + 2] = _mm512_unpacklo_epi64(t[4 * i + 1], t[4 * i + 3]);
        u[4 * i + 3] = _mm512_unpackhi_epi64(t[4 * i + 1], t[4 * i + 3]);
    }
    let mut out = [_mm512_setzero_si512(); 16];
    for c in 0..4 {
        let x0 = _mm512_shuffle_i32x4::<0x44>(u[c], u[4 + c]);
        let x1 = _mm512_shuffle_i32x4::<0xEE>(u[c], u[4 + c]);
        let y0 = _mm512_shuffle_i32x4::<0x44>(u[8 + c], u[12 + c]);
        let y1 = _mm512_shuffle_i32x4::<0xEE>(u[8 + c], u[12 + c]);
        out[c] = _mm512_shuffle_i32x4::<0x88>(x0, y0);
        out[4 + c] = _mm512_shuffle_i32x4::<0xDD>(x0, y0);
        out[8 + c] = _mm512_shuffle_i32x4::<0x88>(x1, y1);
        out[12 + c] = _mm512_shuffle_i32x4::<0xDD>(x1, y1);
    }
    out
}

/// Packs `count ≤ MR` rows of A whose reduction dimension is contiguous, each row to its own run
/// of pairs: `out[l·KC + p] = bf16(s(l, 2p)) | bf16(s(l, 2p + 1)) << 16` (zero past `k` and for rows
/// `l ≥ count`), `s(l, q) = *src.add(l·ls + q)`. No transposition: the micro-kernel broadcasts
/// each row's pair from its own run.
///
/// # Safety
/// AVX512-BF16/F/BW/VL ([`supported`]); every `s(l, q)` with `l < count`, `q < k ≤ 2·KC` readable.
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512bf16")]
unsafe fn pack_rows(src: *const f32, ls: usize, count: usize, k: usize, out: &mut [MaybeUninit<u32>; KC * MR]) {
    let kp = k.div_ceil(2);
    for l in 0..MR {
        let run = &mut out[l * KC..l * KC + kp];
        if l >= count {
            run.fill(MaybeUninit::new(0));
            continue;
        }
        let s = src.add(l * ls);
        for q0 in (0..k).step_by(32) {
            let n = k - q0;
            let lo = _mm512_maskz_loadu_ps(lanes(n), s.add(q0));
            let hi = _mm512_maskz_loadu_ps(lanes(n.saturating_sub(16)), s.add(q0 + 16));
            let pairs = _mm512_cvtne2ps_pbh(hi, lo);
            let dst = run.as_mut_ptr().add(q0 / 2).cast();
            _mm512_mask_storeu_epi32(dst, lanes(n.div_ceil(2)), std::mem::transmute::<__m512bh, __m512i>(pairs));
        }
    }
}

/// Where the micro-kernel finds pair `p` of A's row `i`: `a[i·row + p·pair]`.
#[derive(Clone, Copy)]
struct APanel {
    row: usize,
    pair: usize,
}

/// [`pack`]'s layout: the `MR` rows' pairs interleaved.
const INTERLEAVED: APanel = APanel { row: 1, pair: MR };
/// [`pack_rows`]'s layout: one run of pairs per row.
const RUNS: APanel = APanel { row: KC, pair: 1 };

/// `dst[..rows, ..cols] ← [dst +] alpha · (A-panel · B-panel)` over `kp` pairs: the micro-kernel.
///
/// # Safety
/// AVX512-BF16/F; `a` holds the `MR × kp` pairs at the places `layout` says, `b` holds `kp · NR`; `dst` row `i < rows` has `cols ≤ NR`
/// writable (and, with `accumulate`, readable) values at `dst.add(i · drs)`; `rows ≤ MR`.
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512bf16")]
#[allow(clippy::too_many_arguments)]
unsafe fn micro_kernel(
    kp: usize,
    a: *const u32,
    layout: APanel,
    b: *const u32,
    dst: *mut f32,
    drs: usize,
    (rows, cols): (usize, usize),
    alpha: f32,
    accumulate: bool,
) {
    let mut acc = [[_mm512_setzero_ps(); 2]; MR];
    for p in 0..kp {
        let b0: __m512bh = std::mem::transmute(_mm512_loadu_si512(b.add(p * NR).cast()));
        let b1: __m512bh = std::mem::transmute(_mm512_loadu_si512(b.add(p * NR + 16).cast()));
        for (i, acc) in acc.iter_mut().enumerate() {
            let ai: __m512bh = std::mem::transmute(_mm512_set1_epi32(*a.add(i * layout.row + p * layout.pair) as i32));
            acc[0] = _mm512_dpbf16_ps(acc[0], ai, b0);
            acc[1] = _mm512_dpbf16_ps(acc[1], ai, b1);
        }
    }
    let alpha = _mm512_set1_ps(alpha);
    for (i, acc) in acc.iter().enumerate().take(rows) {
        let row = dst.add(i * drs);
        for (z, &v) in acc.iter().enumerate() {
            let c = 16 * z;
            if c >= cols {
                break;
            }
            let m = lanes(cols - c);
            let mut v = _mm512_mul_ps(v, alpha);
            if accumulate {
                v = _mm512_add_ps(v, _mm512_maskz_loadu_ps(m, row.add(c)));
            }
            _mm512_mask_storeu_ps(row.add(c), m, v);
        }
    }
}

/// B packed once for every row block: `[K block][column panel][pairs of the block][NR]`.
struct PackedB {
    data: Vec<u32>,
    k: usize,
    n: usize,
}

impl PackedB {
    /// Packs `b` (`[k, n]`), its K blocks in parallel with `parallel`.
    ///
    /// # Safety
    /// [`supported`]; `b`'s elements all readable (`Mat::in_bounds`).
    unsafe fn new(b: Mat, parallel: bool) -> PackedB {
        let (k, n) = (b.rows, b.cols);
        let panels = n.div_ceil(NR);
        let len = k.div_ceil(2) * panels * NR;
        let mut data = Vec::with_capacity(len);
        // One K block of every column panel per chunk (the last block, and so chunk, may be short).
        let block = |(t, out): (usize, &mut [MaybeUninit<u32>])| {
            let k0 = t * 2 * KC;
            let kk = (k - k0).min(2 * KC);
            let len = kk.div_ceil(2) * NR;
            for (j, out) in out.chunks_exact_mut(len).enumerate() {
                // SAFETY: inside `b` (the caller's contract); `out` is one panel's `len` pairs.
                unsafe {
                    let src = b.data.as_ptr().add(b.offset + k0 * b.rs + j * NR * b.cs);
                    pack::<NR>(src, b.cs, b.rs, (n - j * NR).min(NR), kk, out);
                }
            }
        };
        let chunk = KC * NR * panels;
        let spare = &mut data.spare_capacity_mut()[..len];
        if parallel {
            spare.par_chunks_mut(chunk).enumerate().for_each(block);
        } else {
            spare.chunks_mut(chunk).enumerate().for_each(block);
        }
        // SAFETY: every chunk is one K block of all `panels` panels, each of which `pack` wrote whole.
        data.set_len(len);
        PackedB { data, k, n }
    }

    /// `dst rows ← [dst +] alpha · a · B` for the rows of `a` (`[rows, k]`), `dst` row-major with
    /// row stride `drs`, its first row at `dst`.
    ///
    /// # Safety
    /// [`supported`]; `a` in bounds with `a.cols == self.k`; `dst` has `a.rows` rows of `self.n`
    /// writable values at stride `drs` (readable too with `accumulate`), disjoint from `a`.
    unsafe fn times(&self, a: Mat, dst: *mut f32, drs: usize, alpha: f32, accumulate: bool) {
        let (m, k, n) = (a.rows, self.k, self.n);
        let panels = n.div_ceil(NR);
        let base = a.data.as_ptr().add(a.offset);
        let mut apack = [MaybeUninit::<u32>::uninit(); KC * MR];
        let layout = if a.cs == 1 { RUNS } else { INTERLEAVED };
        let mut at = 0;
        for k0 in (0..k).step_by(2 * KC) {
            let kk = (k - k0).min(2 * KC);
            let kp = kk.div_ceil(2);
            let block = &self.data[at..at + kp * NR * panels];
            at += block.len();
            let acc = accumulate || k0 > 0;
            for i0 in (0..m).step_by(MR) {
                let rows = (m - i0).min(MR);
                let src = base.add(i0 * a.rs + k0 * a.cs);
                match a.cs {
                    1 => pack_rows(src, a.rs, rows, kk, &mut apack),
                    _ => pack::<MR>(src, a.rs, a.cs, rows, kk, &mut apack),
                }
                for j in 0..panels {
                    let cols = (n - j * NR).min(NR);
                    let out = dst.add(i0 * drs + j * NR);
                    micro_kernel(
                        kp,
                        apack.as_ptr().cast(),
                        layout,
                        block[j * kp * NR..].as_ptr(),
                        out,
                        drs,
                        (rows, cols),
                        alpha,
                        acc,
                    );
                }
            }
        }
    }
}

/// `dst ← [dst +] alpha · a · b` with `a`, `b` rounded to bf16 and the products summed in f32, on
/// the calling thread (the attention kernel parallelises over its tiles).
///
/// # Panics
/// On mismatched sizes, views outside their slices, or a CPU without AVX512-BF16 ([`supported`]).
pub(crate) fn matmul(dst: MatMut, a: Mat, b: Mat, alpha: f32, accumulate: bool) {
    check_product(&dst, &a, &b);
    assert!(supported(), "bf16 matmul on a CPU without AVX512-BF16");
    if dst.rows == 0 || dst.cols == 0 {
        return;
    }
    if a.cols == 0 {
        return super::f32::matmul(dst, a, b, alpha, accumulate); // nothing to multiply: zeros or dst
    }
    // SAFETY: the checks above established the CPU features and that every element read (`a`, `b`) or
    // written (`dst`, rows `rs ≥ cols` apart) lies inside its slice; `dst` is borrowed mutably.
    unsafe {
        let packed = PackedB::new(b, false);
        packed.times(a, dst.data.as_mut_ptr().add(dst.offset), dst.rs, alpha, accumulate);
    }
}

/// The most rows of the destination per parallel task in [`par_matmul`].
const ROWS_PER_TASK: usize = 16 * MR;

/// `dst ← a · b` (`dst` row-major and contiguous, `[a.rows, b.cols]`) as [`matmul`], in parallel
/// over blocks of rows, B packed once for all of them.
///
/// # Panics
/// As [`matmul`].
pub(crate) fn par_matmul(dst: &mut [MaybeUninit<f32>], a: Mat, b: Mat) {
    let (m, n, k) = (a.rows, b.cols, a.cols);
    assert!(a.cols == b.rows && dst.len() == m * n, "matmul: {} values ← [{m}, {k}] · [{}, {n}]", dst.len(), b.rows);
    assert!(a.in_bounds() && b.in_bounds(), "matmul: operand view out of bounds");
    assert!(supported(), "bf16 matmul on a CPU without AVX512-BF16");
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        dst.fill(MaybeUninit::new(0.0));
        return;
    }
    // Enough tasks for every thread to get several (a weight gradient has only d_out rows).
    let rows = m.div_ceil(4 * rayon::current_num_threads()).next_multiple_of(MR).clamp(MR, ROWS_PER_TASK);
    // SAFETY: as in `matmul`; each task writes only its own rows of `dst` (`chunks_mut`), and
    // without `accumulate` the kernel stores every element of them without reading any.
    let packed = unsafe { PackedB::new(b, true) };
    dst.par_chunks_mut(rows * n).enumerate().for_each(|(t, out)| {
        let a = Mat { offset: a.offset + t * rows * a.rs, rows: out.len() / n, ..a };
        unsafe { packed.times(a, out.as_mut_ptr().cast(), n, 1.0, false) };
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// f32 products of the bf16-rounded operands, summed in f64: what the kernel computes, up to
    /// the order of its f32 sums.
    fn oracle(
        m: usize,
        n: usize,
        k: usize,
        a: &[f32],
        (ars, acs): (usize, usize),
        b: &[f32],
        (brs, bcs): (usize, usize),
    ) -> Vec<f64> {
        let mut out = vec![0f64; m * n];
        for i in 0..m {
            for j in 0..n {
                out[i * n + j] = (0..k)
                    .map(|q| round_bf16(a[i * ars + q * acs]) as f64 * round_bf16(b[q * brs + j * bcs]) as f64)
                    .sum();
            }
        }
        out
    }

    fn par(a: Mat, b: Mat) -> Vec<f32> {
        let mut v = vec![MaybeUninit::new(f32::NAN); a.rows * b.cols];
        par_matmul(&mut v, a, b);
        v.into_iter().map(|x| unsafe { x.assume_init() }).collect()
    }

    fn values(len: usize, seed: u32) -> Vec<f32> {
        let mut s = seed.wrapping_mul(2_654_435_761).wrapping_add(1);
        (0..len)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 17;
                s ^= s << 5;
                (s as f32 / u32::MAX as f32) * 2.0 - 1.0
            })
            .collect()
    }

    #[test]
    fn rounding_is_nearest_even() {
        assert_eq!(round_bf16(1.0), 1.0);
        // 1 + 2⁻⁸ is halfway between 1 and 1 + 2⁻⁷: ties go to the even mantissa (1).
        assert_eq!(round_bf16(1.0 + 1.0 / 256.0), 1.0);
        assert_eq!(round_bf16(1.0 + 3.0 / 256.0), 1.0 + 4.0 / 256.0);
        assert_eq!(round_bf16(-1.0 - 3.0 / 512.0), -1.0 - 1.0 / 128.0);
        assert!(round_bf16(f32::NAN).is_nan());
        assert_eq!(round_bf16(f32::INFINITY), f32::INFINITY);
        assert_eq!(round_bf16(1e-40), 0.0);
    }

    #[test]
    fn matches_the_oracle_for_every_layout_and_edge() {
        if !supported() {
            eprintln!("SKIPPED: this CPU has no AVX512-BF16");
            return;
        }
        // Sizes around the panel edges (MR = 8, NR = 32), odd K, K past one block (2·KC = 256).
        for &(m, n, k) in &[(1, 1, 1), (8, 32, 2), (9, 33, 3), (17, 70, 31), (64, 64, 32), (13, 40, 301), (3, 5, 600)] {
            let a = values(m * k, (m * 7 + k) as u32);
            let b = values(k * n, (n * 11 + k) as u32);
            let c0 = values(m * n, 5);
            // Row-major, column-major and strided-by-two views of the same values.
            for (ars, acs) in [(k, 1), (1, m)] {
                for (brs, bcs) in [(n, 1), (1, k)] {
                    let want = oracle(m, n, k, &a, (ars, acs), &b, (brs, bcs));
                    let scale: f64 = (k as f64).sqrt().max(1.0);
                    for accumulate in [false, true] {
                        let mut c = c0.clone();
                        let av = Mat { data: &a, offset: 0, rows: m, cols: k, rs: ars, cs: acs };
                        let bv = Mat { data: &b, offset: 0, rows: k, cols: n, rs: brs, cs: bcs };
                        matmul(MatMut { data: &mut c, offset: 0, rows: m, cols: n, rs: n }, av, bv, 0.5, accumulate);
                        for (idx, (&got, &w)) in c.iter().zip(&want).enumerate() {
                            let w = 0.5 * w + if accumulate { c0[idx] as f64 } else { 0.0 };
                            assert!(
                                (got as f64 - w).abs() < 1e-5 * scale,
                                "[{m},{n},{k}] a({ars},{acs}) b({brs},{bcs}) acc {accumulate} at {idx}: {got} vs {w}"
                            );
                        }
                    }
                }
            }
            // A general stride (neither unit) takes the scalar packing path.
            let a2: Vec<f32> = a.iter().flat_map(|&v| [v, 9.0]).collect();
            let want = oracle(m, n, k, &a, (k, 1), &b, (n, 1));
            let av = Mat { data: &a2, offset: 0, rows: m, cols: k, rs: 2 * k, cs: 2 };
            let bv = Mat { data: &b, offset: 0, rows: k, cols: n, rs: n, cs: 1 };
            let c = par(av, bv);
            for (&got, &w) in c.iter().zip(&want) {
                assert!((got as f64 - w).abs() < 1e-5 * (k as f64).sqrt(), "strided: {got} vs {w}");
            }
        }
    }

    #[test]
    fn parallel_rows_match_the_single_threaded_product() {
        if !supported() {
            eprintln!("SKIPPED: this CPU has no AVX512-BF16");
            return;
        }
        let (m, n, k) = (1000, 96, 130);
        let a = values(m * k, 1);
        let b = values(k * n, 2);
        let av = Mat { data: &a, offset: 0, rows: m, cols: k, rs: k, cs: 1 };
        let bv = Mat { data: &b, offset: 0, rows: k, cols: n, rs: 1, cs: k };
        let mut one = vec![0f32; m * n];
        matmul(MatMut { data: &mut one, offset: 0, rows: m, cols: n, rs: n }, av, bv, 1.0, false);
        assert_eq!(one, par(av, bv), "the same sums in the same order");
    }
}

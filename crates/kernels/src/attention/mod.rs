//! Bidirectional multi-head attention for the TSSR hourglass (method.md §3).
//!
//! One entry point, [`attention`], serves every attention of the network: self-attention at the
//! token (length S = 9N), vertex (S/3) and face (S/9) levels, cross-attention between neighbouring
//! levels, and cross-attention to the point-cloud latents. Two implementations sit behind it:
//!
//! * [`plain_attention`]: candle ops only, `softmax(Q Kᵀ · scale + mask) V` with the full
//!   `[B, H, Sq, Sk]` score tensor materialised. Runs on every device and dtype and is the test
//!   oracle for the fused kernel.
//! * [`fused_attention`]: a FlashAttention-2 CPU kernel (Dao 2023, "FlashAttention-2: Faster
//!   Attention with Better Parallelism and Work Partitioning"): tiles of queries × keys, online
//!   softmax, the score matrix never stored, backward recomputing it tile by tile from the saved
//!   per-row logsumexp. Multi-threaded with rayon; key tiles outside a [`Window`] band or made only
//!   of padding are skipped, so windowed attention costs O(S · window) instead of O(S²).
//!
//! [`attention`] picks the fused kernel for f32 tensors on the CPU and the plain path elsewhere
//! (CUDA, half precision). The environment variable `TSSR_ATTENTION=plain|fused|auto` (read once)
//! forces a path, e.g. to compare end-to-end training speed or to debug. The fused kernel's row
//! loops are compiled for AVX-512, AVX2 + FMA and the baseline target and picked at run time;
//! `TSSR_SIMD=avx2|baseline` caps that choice (to test the fallbacks).
//!
//! Masking semantics, shared by both paths: a key is visible to a query when its key-mask entry is
//! non-zero and it lies inside the query's window. A query that sees no key at all (a padded query
//! whose whole window is padding) gets an all-zero output row and zero gradients, never NaN.

mod fused;
mod plain;

use std::sync::OnceLock;

use candle_core::{DType, Device, Result, Tensor};

pub use fused::fused_attention;
pub use plain::plain_attention;

/// A local attention window measured in faces, as in Meshtron.
///
/// Query position `i` belongs to face `f = i / q_per_face`; it may attend the keys whose face
/// `g = j / k_per_face` satisfies `|f − g| ≤ faces`, i.e. key positions
/// `[(f − faces) · k_per_face, (f + faces + 1) · k_per_face)` clipped to the key length.
/// `q_per_face` / `k_per_face` are 9 at the token level, 3 at the vertex level and 1 at the face
/// level; for cross-attention between levels they differ (e.g. 9 / 3).
///
/// A causal window (the autoregressive baseline) also hides every key after the query's own
/// position: query `i` sees `[max(0, i − faces), i]` with one position per face.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Window {
    /// Half-width of the window in faces (0 = only the query's own face; `usize::MAX`: unbounded).
    pub faces: usize,
    /// Query positions per face at the query's level.
    pub q_per_face: usize,
    /// Key positions per face at the key's level.
    pub k_per_face: usize,
    /// Hide keys after the query's position (self-attention only: `q_per_face == k_per_face`).
    pub causal: bool,
}

impl Window {
    /// A window of `faces` faces either side, for queries and keys at levels with the given number
    /// of positions per face.
    pub fn new(faces: usize, q_per_face: usize, k_per_face: usize) -> Self {
        Self { faces, q_per_face, k_per_face, causal: false }
    }

    /// Causal self-attention over the last `faces` positions and the query's own
    /// (`usize::MAX`: every earlier position).
    pub fn causal(faces: usize) -> Self {
        Self { faces, q_per_face: 1, k_per_face: 1, causal: true }
    }

    /// The key positions `[lo, hi)` visible to query position `i`, clipped to `sk` keys
    /// (`lo ≥ hi` when the window lies past the last key).
    pub fn key_range(&self, i: usize, sk: usize) -> (usize, usize) {
        let f = i / self.q_per_face;
        let lo = f.saturating_sub(self.faces).saturating_mul(self.k_per_face);
        let mut hi = f.saturating_add(self.faces).saturating_add(1).saturating_mul(self.k_per_face);
        if self.causal {
            hi = hi.min(i + 1);
        }
        (lo.min(sk), hi.min(sk))
    }

    /// The query positions `[lo, hi)` that see key position `j`, clipped to `sq` queries. The
    /// window relation is symmetric in faces, so this is [`Window::key_range`] with the roles swapped
    /// (and, when causal, only the queries at or after `j`).
    pub fn query_range(&self, j: usize, sq: usize) -> (usize, usize) {
        let (lo, hi) = Window::new(self.faces, self.k_per_face, self.q_per_face).key_range(j, sq);
        if self.causal {
            (lo.max(j).min(sq), hi)
        } else {
            (lo, hi)
        }
    }

    fn validate(&self) -> Result<()> {
        if self.q_per_face == 0 || self.k_per_face == 0 {
            candle_core::bail!("attention window: q_per_face and k_per_face must be positive, got {self:?}");
        }
        if self.causal && self.q_per_face != self.k_per_face {
            candle_core::bail!("attention window: a causal window needs q_per_face == k_per_face, got {self:?}");
        }
        Ok(())
    }
}

/// What an attention call may see and how scores are scaled.
#[derive(Clone, Copy, Debug)]
pub struct AttnSpec<'a> {
    /// Key-padding mask `[B, Sk]`, dtype u8: 1 = real key, 0 = padding. `None`: every key is real.
    pub key_mask: Option<&'a Tensor>,
    /// Local window in faces; `None` = full attention.
    pub window: Option<Window>,
    /// Multiplier of `Q Kᵀ`, usually `1 / sqrt(head_dim)`.
    pub scale: f64,
}

impl<'a> AttnSpec<'a> {
    /// Full attention without padding, scale `1 / sqrt(head_dim)`.
    pub fn new(head_dim: usize) -> Self {
        Self { key_mask: None, window: None, scale: 1.0 / (head_dim as f64).sqrt() }
    }

    /// Sets the key-padding mask (`[B, Sk]` u8, 1 = real key).
    pub fn with_key_mask(self, key_mask: Option<&'a Tensor>) -> Self {
        Self { key_mask, ..self }
    }

    /// Sets the local window (`None` = full attention).
    pub fn with_window(self, window: Option<Window>) -> Self {
        Self { window, ..self }
    }
}

/// Which implementation [`attention`] runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// Fused kernel for f32 on the CPU, plain candle ops otherwise.
    Auto,
    /// Always [`plain_attention`].
    Plain,
    /// Always [`fused_attention`] (an error where it does not apply).
    Fused,
}

impl Backend {
    /// The backend chosen by `TSSR_ATTENTION` (`plain`, `fused`, `auto`; unset or unknown: auto),
    /// read once per process.
    pub fn from_env() -> Backend {
        static BACKEND: OnceLock<Backend> = OnceLock::new();
        *BACKEND.get_or_init(|| match std::env::var("TSSR_ATTENTION").as_deref() {
            Ok("plain") => Backend::Plain,
            Ok("fused") => Backend::Fused,
            _ => Backend::Auto,
        })
    }

    /// Whether this backend runs the fused kernel for a query tensor like `q`.
    fn uses_fused(self, q: &Tensor) -> bool {
        match self {
            Backend::Plain => false,
            Backend::Fused => true,
            Backend::Auto => matches!(q.device(), Device::Cpu) && q.dtype() == DType::F32,
        }
    }
}

/// Multi-head attention, `softmax(Q Kᵀ · scale + mask) V`.
///
/// `q`: `[B, H, Sq, D]`, `k`, `v`: `[B, H, Sk, D]`, all of one dtype and device → `[B, H, Sq, D]`.
/// Runs the fused FlashAttention-2 kernel for f32 on the CPU and plain candle ops otherwise
/// (overridable with `TSSR_ATTENTION`, see [`Backend::from_env`]). Differentiable in `q`, `k`, `v`.
pub fn attention(q: &Tensor, k: &Tensor, v: &Tensor, spec: &AttnSpec) -> Result<Tensor> {
    attention_with(Backend::from_env(), q, k, v, spec)
}

/// [`attention`] with an explicit [`Backend`].
pub fn attention_with(backend: Backend, q: &Tensor, k: &Tensor, v: &Tensor, spec: &AttnSpec) -> Result<Tensor> {
    if backend.uses_fused(q) {
        fused_attention(q, k, v, spec)
    } else {
        plain_attention(q, k, v, spec)
    }
}

/// Sizes of one attention call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Dims {
    b: usize,
    h: usize,
    sq: usize,
    sk: usize,
    d: usize,
}

/// Checks ranks, shapes, dtypes and devices shared by both implementations.
fn check_inputs(q: &Tensor, k: &Tensor, v: &Tensor, spec: &AttnSpec) -> Result<Dims> {
    let (b, h, sq, d) = q.dims4().map_err(|e| e.context("attention: q must be [B, H, Sq, D]"))?;
    let (kb, kh, sk, kd) = k.dims4().map_err(|e| e.context("attention: k must be [B, H, Sk, D]"))?;
    if (kb, kh, kd) != (b, h, d) {
        candle_core::bail!("attention: q is {:?} but k is {:?} (want [B, H, *, D] for both)", q.dims(), k.dims());
    }
    if d == 0 || sk == 0 {
        candle_core::bail!("attention: needs a positive head dim and at least one key, got D = {d}, Sk = {sk}");
    }
    if v.dims() != k.dims() {
        candle_core::bail!("attention: k is {:?} but v is {:?} (want equal shapes)", k.dims(), v.dims());
    }
    if k.dtype() != q.dtype() || v.dtype() != q.dtype() {
        candle_core::bail!("attention: dtypes differ: q {:?}, k {:?}, v {:?}", q.dtype(), k.dtype(), v.dtype());
    }
    if !k.device().same_device(q.device()) || !v.device().same_device(q.device()) {
        candle_core::bail!("attention: q, k and v must be on one device");
    }
    if let Some(mask) = spec.key_mask {
        if mask.dims() != [b, sk] {
            candle_core::bail!("attention: key mask is {:?}, want [B, Sk] = [{b}, {sk}]", mask.dims());
        }
        if mask.dtype() != DType::U8 {
            candle_core::bail!("attention: key mask must be u8 (1 = real key), got {:?}", mask.dtype());
        }
        if !mask.device().same_device(q.device()) {
            candle_core::bail!("attention: key mask must be on the device of q");
        }
    }
    if let Some(window) = spec.window {
        window.validate()?;
    }
    if !spec.scale.is_finite() {
        candle_core::bail!("attention: scale must be finite, got {}", spec.scale);
    }
    Ok(Dims { b, h, sq, sk, d })
}

#[cfg(test)]
mod tests;

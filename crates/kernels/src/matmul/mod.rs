//! Matrix products, in one of two precisions chosen once per process ([`set_precision`]):
//!
//! - [`Precision::F32`] (the default, and the oracle): the `gemm` crate's f32 kernels, single-threaded
//!   per tile in the attention kernel, in parallel for the linear layers ([`linear`]; weight
//!   gradients split into blocks over rayon's pool, the rest with gemm's own threading).
//! - [`Precision::Bf16`], on CPUs with AVX512-BF16 (AMD Zen 4 and later, Intel Cooper Lake, Sapphire
//!   Rapids and later): both operands rounded to bf16, products summed in f32, results in f32 —
//!   the mixed precision of PyTorch's `torch.autocast("cpu", dtype=torch.bfloat16)` for matmuls,
//!   with f32 master weights, gradients and optimiser state. Forward and backward products of the
//!   linear layers ([`linear`]) and the attention kernel's tile products both use it; everything
//!   else (norms, softmax, losses, AdamW) stays f32.

mod f32;
mod view;

#[cfg(target_arch = "x86_64")]
mod bf16;

use std::fmt;
use std::str::FromStr;
use std::sync::atomic::{AtomicU8, Ordering};

use candle_core::{CpuStorage, CustomOp2, DType, Device, Layout, Shape, Tensor};

pub(crate) use view::{Mat, MatMut};

/// The precision of the network's matrix products.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Precision {
    /// f32 operands and sums.
    #[default]
    F32,
    /// bf16 operands, f32 sums and results (AVX512-BF16).
    Bf16,
}

impl FromStr for Precision {
    type Err = String;
    fn from_str(s: &str) -> Result<Precision, String> {
        match s {
            "f32" => Ok(Precision::F32),
            "bf16" => Ok(Precision::Bf16),
            _ => Err(format!("unknown precision {s:?} (expected f32 or bf16)")),
        }
    }
}

impl fmt::Display for Precision {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str(match self {
            Precision::F32 => "f32",
            Precision::Bf16 => "bf16",
        })
    }
}

/// A precision the running CPU cannot compute.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Unsupported(pub Precision);

impl fmt::Display for Unsupported {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "{} matrix products need a CPU with AVX512-BF16 (with AVX-512F/BW/VL); this one has none", self.0)
    }
}

impl std::error::Error for Unsupported {}

/// Whether this CPU runs [`Precision::Bf16`].
pub fn bf16_supported() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        bf16::supported()
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

static PRECISION: AtomicU8 = AtomicU8::new(0);

/// Sets the precision of every later matrix product in this process (all threads), or says why
/// this CPU cannot.
pub fn set_precision(p: Precision) -> Result<(), Unsupported> {
    if p == Precision::Bf16 && !bf16_supported() {
        return Err(Unsupported(p));
    }
    PRECISION.store(p as u8, Ordering::Relaxed);
    Ok(())
}

/// The precision set by [`set_precision`] ([`Precision::F32`] until then).
pub fn precision() -> Precision {
    match PRECISION.load(Ordering::Relaxed) {
        0 => Precision::F32,
        _ => Precision::Bf16,
    }
}

/// `dst ← [dst +] alpha · a · b` on the calling thread, in the process's [`precision`].
pub(crate) fn matmul(dst: MatMut, a: Mat, b: Mat, alpha: f32, accumulate: bool) {
    #[cfg(target_arch = "x86_64")]
    if precision() == Precision::Bf16 {
        return bf16::matmul(dst, a, b, alpha, accumulate);
    }
    f32::matmul(dst, a, b, alpha, accumulate)
}

/// `x · wᵀ` for `x` `[rows, d_in]` and `w` `[d_out, d_in]`: a linear layer's product. On the CPU,
/// [`Linear`] in the process's [`precision`], with its own backward (both of whose products are in
/// that precision too); elsewhere (CUDA, other dtypes or ranks), candle's matmul and its backward.
pub fn linear(x: &Tensor, w: &Tensor) -> candle_core::Result<Tensor> {
    let own = matches!(x.device(), Device::Cpu)
        && x.dtype() == DType::F32
        && w.dtype() == DType::F32
        && x.rank() == 2
        && w.rank() == 2;
    if own {
        return x.apply_op2(w, Linear(precision()));
    }
    x.matmul(&w.t()?)
}

/// A rank-2 strided view of a CPU f32 tensor's storage.
fn mat<'a>(s: &'a CpuStorage, l: &Layout) -> candle_core::Result<Mat<'a>> {
    let data = s.as_slice::<f32>()?;
    let (&[rows, cols], &[rs, cs]) = (l.dims(), l.stride()) else {
        candle_core::bail!("linear: expected a matrix, got shape {:?}", l.dims())
    };
    Ok(Mat { data, offset: l.start_offset(), rows, cols, rs, cs })
}

/// `a · b` as a new row-major `[a.rows, b.cols]` vector, in parallel, in precision `p`.
fn product(p: Precision, a: Mat, b: Mat) -> candle_core::Result<Vec<f32>> {
    if a.cols != b.rows {
        candle_core::bail!("linear: [{}, {}] · [{}, {}]", a.rows, a.cols, b.rows, b.cols);
    }
    if !a.in_bounds() || !b.in_bounds() {
        candle_core::bail!("linear: an operand view reaches outside its storage");
    }
    let len = a.rows * b.cols;
    let mut v: Vec<f32> = Vec::with_capacity(len);
    let dst = &mut v.spare_capacity_mut()[..len];
    match p {
        Precision::F32 => f32::par_matmul(dst, a, b),
        #[cfg(target_arch = "x86_64")]
        Precision::Bf16 => bf16::par_matmul(dst, a, b),
        #[cfg(not(target_arch = "x86_64"))]
        Precision::Bf16 => candle_core::bail!("bf16 matrix products need x86-64"),
    }
    // SAFETY: both `par_matmul`s write all `len` values (they store every element of their
    // destination).
    unsafe { v.set_len(len) };
    Ok(v)
}

/// `y = x wᵀ` in precision `.0` (bf16: operands rounded, f32 sums); backward `dx = dy w`,
/// `dw = dyᵀ x`, both the same way. Owning the backward puts the weight gradient on [`product`]'s
/// split and writes it in `w`'s layout, where candle's matmul backward computes `(xᵀ dy)ᵀ` and
/// copies it out of the transposed layout.
struct Linear(Precision);

impl CustomOp2 for Linear {
    fn name(&self) -> &'static str {
        match self.0 {
            Precision::F32 => "tssr-linear-f32",
            Precision::Bf16 => "tssr-linear-bf16",
        }
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (x, w) = (mat(s1, l1)?, mat(s2, l2)?);
        Ok((CpuStorage::F32(product(self.0, x, w.t())?), Shape::from((x.rows, w.rows))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _y: &Tensor,
        dy: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let dy = dy.contiguous()?;
        let (gs, gl) = dy.storage_and_layout();
        let (xs, xl) = x.storage_and_layout();
        let (ws, wl) = w.storage_and_layout();
        let (candle_core::Storage::Cpu(gs), candle_core::Storage::Cpu(xs), candle_core::Storage::Cpu(ws)) =
            (&*gs, &*xs, &*ws)
        else {
            candle_core::bail!("linear: backward off the CPU")
        };
        let (g, xm, wm) = (mat(gs, gl)?, mat(xs, xl)?, mat(ws, wl)?);
        let dx = product(self.0, g, wm)?; // [rows, d_out] · [d_out, d_in]
        let dw = product(self.0, g.t(), xm)?; // [d_out, rows] · [rows, d_in]
        let dev = x.device();
        let dx = Tensor::from_vec(dx, (xm.rows, xm.cols), dev)?;
        let dw = Tensor::from_vec(dw, (wm.rows, wm.cols), dev)?;
        Ok((Some(dx), Some(dw)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{max_abs, max_abs_diff};
    use candle_core::Var;

    /// `Linear(p)` on `x` `[rows, d_in]` (contiguous, then a transposed view) and `w` `[d_out, d_in]`:
    /// its forward against `want(x, w)` within `fwd_tol`, both gradients against those of candle's
    /// f32 matmul within `grad_tol` of the largest.
    fn check_linear(
        p: Precision,
        (rows, d_in, d_out): (usize, usize, usize),
        want: impl Fn(&Tensor, &Tensor) -> Tensor,
        fwd_tol: f32,
        grad_tol: f32,
    ) {
        let dev = Device::Cpu;
        for transposed in [false, true] {
            let x = Tensor::randn(0f32, 1.0, (rows, d_in), &dev).unwrap();
            let x = if transposed { x.t().unwrap().contiguous().unwrap().t().unwrap() } else { x };
            let x = Var::from_tensor(&x).unwrap();
            let w = Var::from_tensor(&Tensor::randn(0f32, 1.0, (d_out, d_in), &dev).unwrap()).unwrap();
            let dy = Tensor::randn(0f32, 1.0, (rows, d_out), &dev).unwrap();

            let y = x.apply_op2(&w, Linear(p)).unwrap();
            let diff = max_abs_diff(&y, &want(&x, &w));
            assert!(diff < fwd_tol, "{p} forward: {diff}");

            let g = (&y * &dy).unwrap().sum_all().unwrap().backward().unwrap();
            let y32 = x.matmul(&w.t().unwrap()).unwrap();
            let g32 = (&y32 * &dy).unwrap().sum_all().unwrap().backward().unwrap();
            for (v, what) in [(&x, "dx"), (&w, "dw")] {
                let (a, b) = (g.get(v).unwrap(), g32.get(v).unwrap());
                let (diff, scale) = (max_abs_diff(a, b), max_abs(b));
                assert!(diff < grad_tol * scale, "{p} {what}: {diff} (largest {scale})");
                assert_eq!(a.dims(), b.dims(), "{what}");
            }
        }
    }

    /// The bf16 op: the forward equals the f32 product of the bf16-rounded operands up to
    /// summation order; both gradients are the f32 ones within bf16's rounding (2⁻⁹ relative per
    /// operand).
    #[test]
    fn bf16_linear_matches_f32_forward_and_gradients() {
        if !bf16_supported() {
            eprintln!("SKIPPED: this CPU has no AVX512-BF16");
            return;
        }
        let round = |t: &Tensor| t.to_dtype(DType::BF16).unwrap().to_dtype(DType::F32).unwrap();
        let want = |x: &Tensor, w: &Tensor| round(x).matmul(&round(w).t().unwrap()).unwrap();
        check_linear(Precision::Bf16, (301, 96, 40), want, 1e-4, 2e-2);
    }

    /// The f32 op against candle's matmul: forward and both gradients agree to f32 rounding, at
    /// shapes large enough for the weight gradient to be split into blocks.
    #[test]
    fn f32_linear_matches_candle_forward_and_gradients() {
        let want = |x: &Tensor, w: &Tensor| x.matmul(&w.t().unwrap()).unwrap();
        check_linear(Precision::F32, (1001, 96, 200), want, 1e-4, 1e-5);
        check_linear(Precision::F32, (3000, 200, 96), want, 1e-4, 1e-5);
    }

    #[test]
    fn precision_parses_and_refuses_what_the_cpu_lacks() {
        assert_eq!("bf16".parse::<Precision>(), Ok(Precision::Bf16));
        assert_eq!("f32".parse::<Precision>(), Ok(Precision::F32));
        assert!("fp16".parse::<Precision>().is_err());
        assert_eq!(precision(), Precision::F32, "f32 until set");
        if !bf16_supported() {
            let e = set_precision(Precision::Bf16).unwrap_err();
            assert!(e.to_string().contains("AVX512-BF16"), "{e}");
            assert_eq!(precision(), Precision::F32);
        }
    }
}

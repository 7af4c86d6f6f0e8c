//! f32 matmul at the shapes of the `tiny` network's linear layers (rows = tokens of a batch, `k` → `n`
//! features): GFLOP/s per shape of the forward (`x·Wᵀ`) and the two backward products (`dy·W`,
//! `dyᵀ·x`), median of 20, through candle's matmul (gemm's own threading; `dW` as candle's backward
//! computes it, `(xᵀ·dy)ᵀ` made contiguous) and through [`tssr_kernels::matmul::linear`] (what the
//! network runs: `dW` split into blocks over rayon, the rest on gemm's threading).
//! `bench_matmul_torch.py` next to this file runs the same shapes in PyTorch. Where the CPU has
//! AVX512-BF16, a second table: [`tssr_kernels::matmul::linear`] in f32 and in bf16, alternating,
//! on each of the three products alone (forward `x·Wᵀ`, `dx = dy·W`, `dW = dyᵀ·x`, the operand
//! layouts its backward uses) and forward + backward through candle's graph (a product with `dy`, a
//! sum and `backward`: that harness costs as much as the products at 9,000 rows).
//!
//! ```text
//! cargo run --release -p tssr-kernels --example bench_matmul [-- ROWS,ROWS,...]
//! ```

use std::time::Instant;

use candle_core::{Device, Result, Tensor, Var};
use tssr_kernels::matmul::{bf16_supported, linear, set_precision, Precision};

fn median_ms(mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    f()?;
    let mut t = Vec::new();
    for _ in 0..20 {
        let s = Instant::now();
        f()?;
        t.push(s.elapsed().as_secs_f64() * 1e3);
    }
    t.sort_by(f64::total_cmp);
    Ok(t[t.len() / 2])
}

fn main() -> Result<()> {
    let rows: Vec<usize> = match std::env::args().nth(1) {
        Some(list) => list.split(',').map(|s| s.parse().expect("rows: R1,R2,...")).collect(),
        None => vec![200, 600, 1800],
    };
    let dev = Device::Cpu;
    println!(
        "{:>6} {:>5} {:>5} | {:>23} {:>23} {:>23} | GF/s: candle / linear",
        "rows", "k", "n", "fwd x·Wᵀ", "dx = dy·W", "dW"
    );
    for &m in &rows {
        for (k, n) in [(128, 128), (128, 512), (512, 128), (128, 128 * 3)] {
            let x = Tensor::randn(0f32, 1.0, (m, k), &dev)?;
            let w = Tensor::randn(0f32, 1.0, (n, k), &dev)?;
            let dy = Tensor::randn(0f32, 1.0, (m, n), &dev)?;
            let (wt, dyt, xt) = (w.t()?, dy.t()?, x.t()?);
            // candle's matmul (gemm's own threading): the forward, `dx`, and `dW` as candle's
            // backward of `x·Wᵀ` computes it (the gradient of the `Wᵀ` view, `xᵀ·dy` `[k, n]`,
            // copied into W's `[n, k]` layout); then the same three through `linear` (f32), which
            // is what the network runs. Alternating, product by product.
            let runs: [[&dyn Fn() -> Result<()>; 2]; 3] = [
                [&|| x.matmul(&wt).map(|_| ()), &|| linear(&x, &w).map(|_| ())],
                [&|| dy.matmul(&w).map(|_| ()), &|| linear(&dy, &wt).map(|_| ())],
                [&|| xt.matmul(&dy)?.t()?.contiguous().map(|_| ()), &|| linear(&dyt, &xt).map(|_| ())],
            ];
            let gf = |ms: f64| 2.0 * (m * k * n) as f64 / ms / 1e6;
            let mut cols = Vec::new();
            for [candle, ours] in &runs {
                let (a, b) = (median_ms(candle)?, median_ms(ours)?);
                cols.push(format!("{:>6.1} / {:>6.1} ({:.2}x)", gf(a), gf(b), a / b));
            }
            println!("{m:>6} {k:>5} {n:>5} | {}", cols.join(" "));
        }
    }
    if !bf16_supported() {
        println!("(no AVX512-BF16 on this CPU: no bf16 table)");
        return Ok(());
    }
    println!(
        "\n{:>6} {:>5} {:>5} | {:>17} {:>17} {:>17} {:>17} | speed-up fwd, dx, dW, fwd+bwd",
        "rows", "k", "n", "fwd ms f32 / bf16", "dx", "dW", "fwd+bwd"
    );
    for &m in &rows {
        for (k, n) in [(128, 128), (128, 512), (512, 128), (128, 128 * 3)] {
            let x = Var::from_tensor(&Tensor::randn(0f32, 1.0, (m, k), &dev)?)?;
            let w = Var::from_tensor(&Tensor::randn(0f32, 1.0, (n, k), &dev)?)?;
            let dy = Tensor::randn(0f32, 1.0, (m, n), &dev)?;
            let (wt, dyt, xt) = (w.t()?, dy.t()?, x.t()?);
            let runs: [&dyn Fn() -> Result<()>; 4] = [
                &|| linear(&x, &w).map(|_| ()),    // x·Wᵀ
                &|| linear(&dy, &wt).map(|_| ()),  // dy·W
                &|| linear(&dyt, &xt).map(|_| ()), // dyᵀ·x
                &|| (linear(&x, &w)? * &dy)?.sum_all()?.backward().map(|_| ()),
            ];
            let mut t = [[0.0; 2]; 4]; // [product][f32, bf16]
            for p in [Precision::F32, Precision::Bf16] {
                set_precision(p).expect("checked above");
                for (t, run) in t.iter_mut().zip(&runs) {
                    t[p as usize] = median_ms(run)?;
                }
            }
            set_precision(Precision::F32).expect("f32");
            let ms: Vec<String> = t.iter().map(|[a, b]| format!("{a:>7.3} / {b:>7.3}")).collect();
            let up: Vec<String> = t.iter().map(|[a, b]| format!("{:.2}x", a / b)).collect();
            println!("{m:>6} {k:>5} {n:>5} | {} | {}", ms.join(" "), up.join(" "));
        }
    }
    Ok(())
}

//! Plain (candle ops) versus fused (FlashAttention-2 CPU kernel) attention: forward and
//! forward + backward wall time and GFLOP/s, in one run.
//!
//! ```text
//! cargo run --release -p tssr-kernels --example bench_attention [-- S1,S2,... [B H D [window_faces]]]
//! ```
//! Defaults: B = 2, H = 4, D = 64, S ∈ {1024, 4608, 18000} tokens, full attention and a window of
//! 8 faces at the token level (9 positions per face). The plain path is skipped where its
//! `[B, H, S, S]` scores would not fit comfortably in memory, and with `FUSED_ONLY=1` (to profile the
//! fused kernel). Where the CPU has AVX512-BF16, every size runs twice, with f32 and then bf16 tile
//! products ([`set_precision`]; the plain path in f32 only). GFLOP/s count the useful work of the
//! visible (query, key) pairs: forward 4·D per pair, backward 2.5× that (the FlashAttention-2
//! paper's convention); the GF/s columns are the fused kernel's. "f+b floor" is the same
//! forward + backward harness (fresh variables, `Σ out ⊙ w`, candle's backprop and its gradient
//! accumulation) around a trivial op, `q + k + v`: the part of "f+b" that is not attention.
//!
//! Every candle op allocates its result, and first-touch page faults on fresh memory are costly
//! (more so with several threads, and under memory-cgroup accounting): with glibc, run with
//! `GLIBC_TUNABLES=glibc.malloc.hugetlb=1` so large allocations use transparent huge pages; on the
//! development machine that made windowed attention at S = 18000 3× faster end to end. `bench_attention_torch.py` next to
//! this file measures PyTorch's `scaled_dot_product_attention` at the same sizes.

use std::time::{Duration, Instant};

use candle_core::{Device, Result, Tensor, Var};
use tssr_kernels::attention::{fused_attention, plain_attention, AttnSpec, Window};
use tssr_kernels::matmul::{bf16_supported, set_precision, Precision};

type AttnFn = fn(&Tensor, &Tensor, &Tensor, &AttnSpec) -> Result<Tensor>;

/// Largest `[B, H, S, S]` f32 score tensor, in bytes, the plain path may build (it keeps several alive).
const PLAIN_SCORES_LIMIT: usize = 1 << 30;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let lengths: Vec<usize> = match args.first() {
        Some(list) => list.split(',').map(|s| s.parse().expect("sequence lengths: S1,S2,...")).collect(),
        None => vec![1024, 4608, 18000],
    };
    let num = |i: usize, default: usize| args.get(i).map_or(default, |s| s.parse().expect("a number"));
    let (b, h, d, faces) = (num(1, 2), num(2, 4), num(3, 64), num(4, 8));
    println!("B={b} H={h} D={d}, threads={}, times: best of ≥ 3 runs, ms", rayon::current_num_threads());
    println!(
        "{:>4} {:>6} {:>9} | {:>10} {:>10} {:>8} | {:>10} {:>10} {:>8} {:>9} | {:>7} {:>7} | {:>9}",
        "mm",
        "S",
        "window",
        "plain fwd",
        "fused fwd",
        "speedup",
        "plain f+b",
        "fused f+b",
        "speedup",
        "f+b floor",
        "GF/s f",
        "GF/s fb",
        "max diff"
    );
    for &s in &lengths {
        for window in [None, Some(Window::new(faces, 9, 9))] {
            for precision in [Precision::F32, Precision::Bf16] {
                if precision == Precision::Bf16 && !bf16_supported() {
                    continue;
                }
                set_precision(precision).expect("supported");
                bench(b, h, s, d, window, precision)?;
            }
        }
    }
    Ok(())
}

fn bench(b: usize, h: usize, s: usize, d: usize, window: Option<Window>, precision: Precision) -> Result<()> {
    let dev = Device::Cpu;
    let q = Tensor::randn(0f32, 1.0, (b, h, s, d), &dev)?; // [B, H, S, D]
    let k = Tensor::randn(0f32, 1.0, (b, h, s, d), &dev)?;
    let v = Tensor::randn(0f32, 1.0, (b, h, s, d), &dev)?;
    let spec = AttnSpec::new(d).with_window(window);
    let pairs: usize = match window {
        None => s * s,
        Some(w) => (0..s).map(|i| w.key_range(i, s)).map(|(lo, hi)| hi - lo).sum(),
    };
    let fwd_flop = (4 * b * h * pairs * d) as f64;
    let fb_flop = fwd_flop * 3.5;

    let plain_fits = precision == Precision::F32
        && b * h * s * s * 4 <= PLAIN_SCORES_LIMIT
        && std::env::var_os("FUSED_ONLY").is_none();
    // The fused path first: the plain path's multi-GB score tensors leave the allocator and the
    // kernel's page reclaim busy for a while, which would slow down whatever is timed next.
    let fused_fwd = time(|| forward(fused_attention, &q, &k, &v, &spec))?;
    let fused_fb = time(|| fwd_bwd(fused_attention, &q, &k, &v, &spec))?;
    let floor = time(|| fwd_bwd(|q, k, v, _| (q + k)? + v, &q, &k, &v, &spec))?;
    let fused_out = fused_attention(&q, &k, &v, &spec)?;
    let (plain_fwd, plain_fb, diff) = if plain_fits {
        let plain_out = plain_attention(&q, &k, &v, &spec)?;
        let diff = (&plain_out - &fused_out)?.abs()?.flatten_all()?.max(0)?.to_scalar::<f32>()?;
        (
            Some(time(|| forward(plain_attention, &q, &k, &v, &spec))?),
            Some(time(|| fwd_bwd(plain_attention, &q, &k, &v, &spec))?),
            Some(diff),
        )
    } else {
        (None, None, None)
    };

    let ms = |t: Option<Duration>| t.map_or("—".to_string(), |t| format!("{:.1}", t.as_secs_f64() * 1e3));
    let ratio = |p: Option<Duration>, f: Duration| {
        p.map_or("—".to_string(), |p| format!("{:.1}×", p.as_secs_f64() / f.as_secs_f64()))
    };
    let window = window.map_or("full".to_string(), |w| format!("{} faces", w.faces));
    println!(
        "{precision:>4} {s:>6} {window:>9} | {:>10} {:>10} {:>8} | {:>10} {:>10} {:>8} {:>9} | {:>7.1} {:>7.1} | {:>9}",
        ms(plain_fwd),
        ms(Some(fused_fwd)),
        ratio(plain_fwd, fused_fwd),
        ms(plain_fb),
        ms(Some(fused_fb)),
        ratio(plain_fb, fused_fb),
        ms(Some(floor)),
        fwd_flop / fused_fwd.as_secs_f64() / 1e9,
        fb_flop / fused_fb.as_secs_f64() / 1e9,
        diff.map_or("—".to_string(), |x| format!("{x:.1e}")),
    );
    Ok(())
}

fn forward(f: AttnFn, q: &Tensor, k: &Tensor, v: &Tensor, spec: &AttnSpec) -> Result<()> {
    f(q, k, v, spec)?;
    Ok(())
}

/// Forward, then backward of `Σ out ⊙ w` into fresh variables `q`, `k`, `v`.
fn fwd_bwd(f: AttnFn, q: &Tensor, k: &Tensor, v: &Tensor, spec: &AttnSpec) -> Result<()> {
    let (q, k, v) = (Var::from_tensor(q)?, Var::from_tensor(k)?, Var::from_tensor(v)?);
    let out = f(&q, &k, &v, spec)?;
    let weights = out.ones_like()?;
    let grads = (out * weights)?.sum_all()?.backward()?;
    assert!(grads.get(&q).is_some() && grads.get(&k).is_some() && grads.get(&v).is_some());
    Ok(())
}

/// Best wall time of `f` after one warm-up, over at least 3 runs and about a second (the minimum,
/// not the median: on a shared machine it is the estimate least disturbed by other processes).
fn time(mut f: impl FnMut() -> Result<()>) -> Result<Duration> {
    f()?;
    let mut times = Vec::new();
    let start = Instant::now();
    while times.len() < 3 || (start.elapsed() < Duration::from_secs(1) && times.len() < 20) {
        let t = Instant::now();
        f()?;
        times.push(t.elapsed());
    }
    Ok(times.into_iter().min().expect("at least one run"))
}

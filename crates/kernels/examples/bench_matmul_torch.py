#!/usr/bin/env python3
"""PyTorch peer of `bench_matmul.rs`: f32 matmul at the `tiny` network's linear-layer shapes, forward
(x·Wᵀ) and the two backward products (dy·W, dyᵀ·x), median of 20, 2 threads by default. With
`--numpy`, the same products through numpy (the BLAS its wheel ships: OpenBLAS; set
OPENBLAS_NUM_THREADS to choose its threads).

    python bench_matmul_torch.py [R1,R2,...] [--threads 2] [--numpy]
"""
import argparse
import statistics
import time

import torch


def median_ms(f):
    f()
    t = []
    for _ in range(20):
        s = time.perf_counter()
        f()
        t.append((time.perf_counter() - s) * 1e3)
    return statistics.median(t)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("rows", nargs="?", default="200,600,1800")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--numpy", action="store_true", help="numpy (its BLAS) instead of torch")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    randn = torch.randn
    if args.numpy:
        import numpy as np

        rng = np.random.default_rng(0)
        randn = lambda *shape: rng.standard_normal(shape, dtype=np.float32)
    print(f"{'rows':>6} {'k':>5} {'n':>5} | {'fwd ms':>9} {'dx ms':>9} {'dW ms':>9} | GF/s fwd, dx, dW")
    for m in map(int, args.rows.split(",")):
        for k, n in [(128, 128), (128, 512), (512, 128), (128, 384)]:
            x, w, dy = randn(m, k), randn(n, k), randn(m, n)
            fwd = median_ms(lambda: x @ w.T)
            dx = median_ms(lambda: dy @ w)
            dw = median_ms(lambda: dy.T @ x)
            gf = lambda ms: 2.0 * m * k * n / ms / 1e6
            print(f"{m:>6} {k:>5} {n:>5} | {fwd:>9.3f} {dx:>9.3f} {dw:>9.3f} | {gf(fwd):>6.1f} {gf(dx):>6.1f} {gf(dw):>6.1f}")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""PyTorch peer of `bench_matmul.rs`: f32 matmul at the `tiny` network's linear-layer shapes, forward
(x·Wᵀ) and the two backward products (dy·W, dyᵀ·x), median of 20, 2 threads by default.

    python bench_matmul_torch.py [R1,R2,...] [--threads 2]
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
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"{'rows':>6} {'k':>5} {'n':>5} | {'fwd ms':>9} {'dx ms':>9} {'dW ms':>9} | GF/s fwd, dx, dW")
    for m in map(int, args.rows.split(",")):
        for k, n in [(128, 128), (128, 512), (512, 128), (128, 384)]:
            x, w, dy = torch.randn(m, k), torch.randn(n, k), torch.randn(m, n)
            fwd = median_ms(lambda: x @ w.t())
            dx = median_ms(lambda: dy @ w)
            dw = median_ms(lambda: dy.t() @ x)
            gf = lambda ms: 2.0 * m * k * n / ms / 1e6
            print(f"{m:>6} {k:>5} {n:>5} | {fwd:>9.3f} {dx:>9.3f} {dw:>9.3f} | {gf(fwd):>6.1f} {gf(dx):>6.1f} {gf(dw):>6.1f}")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""PyTorch peer of `bench_attention.rs`: F.scaled_dot_product_attention forward and forward+backward
at the same sizes (B=2, H=4, D=64, full attention and an 8-face token-level window as a boolean
band mask), best of >= 3 runs (~1 s) in ms, 2 threads by default.

    python bench_attention_torch.py [S1,S2,...] [--threads 2] [--head-dim 64]
"""
import argparse
import time

import torch
import torch.nn.functional as F


def band(s, faces, per_face=9):
    f = torch.arange(s) // per_face
    return (f[:, None] - f[None, :]).abs() <= faces  # [S, S] bool, True = visible


def best_ms(fn):
    fn()
    times = []
    start = time.perf_counter()
    while len(times) < 3 or (time.perf_counter() - start < 1.0 and len(times) < 20):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times) * 1e3


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("lengths", nargs="?", default="1024,4608,18000")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--faces", type=int, default=8)
    ap.add_argument("--head-dim", type=int, default=64)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    b, h, d = 2, 4, args.head_dim
    print(f"torch {torch.__version__}, threads={torch.get_num_threads()}, B={b} H={h} D={d}, best-of ms")
    print(f"{'S':>6} {'window':>9} | {'sdpa fwd':>9} {'sdpa f+b':>9} | {'GF/s f':>7} {'GF/s fb':>7}")
    for s in [int(x) for x in args.lengths.split(",")]:
        q, k, v = (torch.randn(b, h, s, d) for _ in range(3))
        for faces in [None, args.faces]:
            mask = None if faces is None else band(s, faces)
            pairs = s * s if mask is None else int(mask.sum())
            fwd_flop = 4 * b * h * pairs * d

            def fwd():
                with torch.no_grad():
                    F.scaled_dot_product_attention(q, k, v, attn_mask=mask)

            def fwd_bwd():
                qq, kk, vv = (t.clone().requires_grad_() for t in (q, k, v))
                F.scaled_dot_product_attention(qq, kk, vv, attn_mask=mask).sum().backward()

            tf, tfb = best_ms(fwd), best_ms(fwd_bwd)
            name = "full" if faces is None else f"{faces} faces"
            print(f"{s:>6} {name:>9} | {tf:>9.1f} {tfb:>9.1f} | {fwd_flop / tf / 1e6:>7.1f} "
                  f"{3.5 * fwd_flop / tfb / 1e6:>7.1f}", flush=True)


if __name__ == "__main__":
    main()

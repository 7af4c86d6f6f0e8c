#!/usr/bin/env bash
# The network's speed against its PyTorch twin (../shared/bench/torch_tssr.py, SDPA everywhere), on
# this machine, in one sitting: for each face count, ROUNDS alternating runs of `tssr bench model`
# on configs/tiny-full.toml (the twin's network: full attention at every level) and of the twin, so
# that a machine whose speed drifts affects both alike. Prints one JSON line per run, then a table of
# the medians over the rounds.
#
#   scripts/bench-torch.sh [FACES (comma-separated, default 100,500)] [ROUNDS (default 3)]
#
# Environment: TSSR_BIN (default target/release/tssr; build it with `cargo build --release`),
# TORCH_PY (default .venv-torch/bin/python: `python3 -m venv .venv-torch && .venv-torch/bin/pip
# install torch numpy`), TWIN (default ../shared/bench/torch_tssr.py), THREADS (default 2),
# BATCH (default 2), REPEATS (timed steps per run, default 5), EXTRA_BIN (a second tssr binary to
# interleave, e.g. an older build, reported as "tssr-extra"), BF16 (1: also run tssr with
# `--matmul bf16` and the twin under `torch.autocast("cpu", dtype=torch.bfloat16)`, as "tssr
# bf16" and "pytorch … bf16"; needs a CPU with AVX512-BF16).
set -euo pipefail
cd "$(dirname "$0")/.."
FACES=${1:-100,500}
ROUNDS=${2:-3}
TSSR_BIN=${TSSR_BIN:-target/release/tssr}
TORCH_PY=${TORCH_PY:-.venv-torch/bin/python}
TWIN=${TWIN:-../shared/bench/torch_tssr.py}
THREADS=${THREADS:-2}
BATCH=${BATCH:-2}
REPEATS=${REPEATS:-5}
EXTRA_BIN=${EXTRA_BIN:-}
BF16=${BF16:-0}

for f in "$TSSR_BIN" "$TORCH_PY" "$TWIN"; do
    [[ -e $f ]] || { echo "bench-torch: $f not found (see the header of $0)" >&2; exit 2; }
done

results=$(mktemp)
trap 'rm -f "$results"' EXIT

tssr_run() { # BIN LABEL FACES [PRECISION]
    "$1" --threads "$THREADS" --matmul "${4:-f32}" bench model --config configs/tiny-full.toml --faces "$3" \
        --batch "$BATCH" --repeats "$REPEATS" --json 2>/dev/null | python3 -c '
import json, sys
d = json.load(sys.stdin); r = d["runs"][0]
print(json.dumps({"impl": sys.argv[1], "round": int(sys.argv[2]), "faces": r["faces"], "forward_ms": r["forward_ms"],
                  "train_step_ms": r["train_step_ms"], "phases_ms": r.get("train_phases_ms"),
                  "matmul_peak_gflops": d["matmul_peak_gflops"], "peak_rss_mib": r["peak_rss_mib"]}))' "$2" "$round"
}

torch_run() { # FACES [--bf16]
    "$TORCH_PY" "$TWIN" ${2:-} --d 128 --heads 4 --depth 2,4,4 --bins 128 --ctx-dim 128 --latents 64 \
        --points 2048 --enc-layers 2 --cond-interval 4 --faces "$1" --batch "$BATCH" \
        --threads "$THREADS" --repeats "$REPEATS" --json 2>/dev/null | python3 -c '
import json, sys
d = json.loads(sys.stdin.read().strip().splitlines()[-1])
print(json.dumps({"impl": "pytorch " + d["torch"] + (" bf16" if d["config"]["bf16"] else ""), "round": int(sys.argv[1]), "faces": d["config"]["faces"],
                  "forward_ms": d["forward_ms"], "train_step_ms": d["train_step_ms"],
                  "peak_rss_mib": d["peak_rss_mb"] / 1.048576}))' "$round"
}

for round in $(seq "$ROUNDS"); do
    for n in ${FACES//,/ }; do
        tssr_run "$TSSR_BIN" tssr "$n" | tee -a "$results"
        torch_run "$n" | tee -a "$results"
        if [[ -n $EXTRA_BIN ]]; then tssr_run "$EXTRA_BIN" tssr-extra "$n" | tee -a "$results"; fi
        if [[ $BF16 == 1 ]]; then
            tssr_run "$TSSR_BIN" "tssr bf16" "$n" bf16 | tee -a "$results"
            torch_run "$n" --bf16 | tee -a "$results"
        fi
    done
done

python3 - "$results" "$ROUNDS" <<'EOF'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
print(f"\nmedians over {sys.argv[2]} rounds (ms; each run itself a median of its timed steps); the last")
print("columns: each round's train step over the same round's PyTorch fp32 step, over PyTorch bf16's and")
print("over tssr f32's (the inverse of bf16's speed-up)")
print("| faces | impl | forward | train step | step / PyTorch's | per round | per round / PyTorch bf16 | per round / tssr f32 |")
print("|---:|---|---:|---:|---:|---|---|---|")
def is_torch(impl, bf16):
    return impl.startswith("pytorch") and impl.endswith(" bf16") == bf16
for n in sorted({r["faces"] for r in rows}):
    at = [r for r in rows if r["faces"] == n]
    base = {r["round"]: r["train_step_ms"] for r in at if is_torch(r["impl"], False)}
    base16 = {r["round"]: r["train_step_ms"] for r in at if is_torch(r["impl"], True)}
    ours = {r["round"]: r["train_step_ms"] for r in at if r["impl"] == "tssr"}
    torch = statistics.median(base.values()) if base else None
    for impl in sorted({r["impl"] for r in at}):
        rs = [r for r in at if r["impl"] == impl]
        f = statistics.median(r["forward_ms"] for r in rs)
        t = statistics.median(r["train_step_ms"] for r in rs)
        ratio = f"{t / torch:.2f}" if torch else "—"
        per = lambda b: " / ".join(f"{r['train_step_ms'] / b[r['round']]:.2f}" for r in rs if r["round"] in b) or "—"
        print(f"| {n} | {impl} | {f:.0f} | {t:.0f} | {ratio} | {per(base)} | {per(base16)} | {per(ours)} |")
EOF

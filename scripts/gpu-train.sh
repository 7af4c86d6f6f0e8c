#!/usr/bin/env bash
# The one command to run on a GPU machine (a driver, CUDA 13 libraries from its PyTorch install, no
# Rust, no network), with the CUDA binary built beforehand by scripts/build-cuda.sh:
#
#   scripts/gpu-train.sh OUT_DIR MINUTES
#
# 1. finds the CUDA 13 libraries (cuBLAS, cuBLASLt, cuRAND, cudart) and puts them on LD_LIBRARY_PATH;
# 2. `tssr bench device`: GPU against CPU on a few ops and one forward pass (max abs difference), and a
#    train step timed on each;
# 3. trains a model from the procedural generator for MINUTES (checkpoints every 200 steps);
# 4. exports it (f16 weights, about 9 MB for tiny-v64) and evaluates it on 100 held-out test shapes;
# and leaves in OUT_DIR 8 files of at most 16 MB: model.safetensors, log.jsonl, loss.png, train.log,
# device-check.json, report.json, report.md and summary.json. Budget: about MINUTES + 2 minutes.
#
# Environment: TSSR_BIN (default: target/cuda/tssr, or target/cuda/tssr.gz unpacked, both written by
# scripts/build-cuda.sh; the gzip travels in a 64 MB working tree), DEVICE (default cuda; `DEVICE=cpu` checks
# the whole script on a machine without a GPU), CONFIG (default configs/tiny-v64.toml), BATCH (16),
# MAX_FACES (100), LR (5e-4), SEED (1), EVAL_SHAPES (100), CUDA_LIB (a directory with the libraries).
set -euo pipefail
out=${1:?usage: scripts/gpu-train.sh OUT_DIR MINUTES}
minutes=${2:?usage: scripts/gpu-train.sh OUT_DIR MINUTES}
root=$(cd "$(dirname "$0")/.." && pwd)
device=${DEVICE:-cuda}
config=${CONFIG:-$root/configs/tiny-v64.toml}
say() { echo "gpu-train: $*" >&2; }
fail() { say "error: $*"; exit 1; }
python3 -c 'import sys; sys.exit(0 if float(sys.argv[1]) > 0 else 1)' "$minutes" 2>/dev/null || fail "MINUTES must be a positive number, got $minutes"
mkdir -p "$out"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
bin=${TSSR_BIN:-$root/target/cuda/tssr}
if [ -z "${TSSR_BIN:-}" ] && [ ! -x "$bin" ] && [ -f "$bin.gz" ]; then
  gunzip -c "$bin.gz" > "$work/tssr" && chmod +x "$work/tssr" && bin=$work/tssr
fi
[ -x "$bin" ] || fail "no tssr binary at $bin (build it with scripts/build-cuda.sh where a registry is reachable; it travels built)"

# 1. CUDA 13 libraries: CUDA_LIB, else a PyTorch install's nvidia wheels, else a system toolkit.
if [ "$device" != cpu ]; then
  dirs=()
  [ -n "${CUDA_LIB:-}" ] && dirs+=("$CUDA_LIB")
  while IFS= read -r d; do dirs+=("$d"); done < <(python3 - <<'PY' 2>/dev/null || true
import site, sys, glob, os
roots = site.getsitepackages() + [site.getusersitepackages()] + [p for p in sys.path if p.endswith("site-packages")]
seen = set()
for r in roots:
    for lib in glob.glob(os.path.join(r, "nvidia", "**", "lib*.so.*"), recursive=True):
        d = os.path.dirname(lib)
        if d not in seen:
            seen.add(d)
            print(d)
PY
)
  dirs+=(/usr/local/cuda/lib64 /usr/local/cuda/lib /usr/lib/x86_64-linux-gnu)
  path=""
  for lib in libcublas.so.13 libcublasLt.so.13 libcurand.so.10 libcudart.so.13; do
    found=""
    for d in "${dirs[@]}"; do
      case "$d" in *stubs*) continue ;; esac # never the link-time stub
      if [ -e "$d/$lib" ]; then found=$d; break; fi
    done
    [ -n "$found" ] || fail "$lib not found (set CUDA_LIB to a directory holding the CUDA 13 libraries)"
    case ":$path:" in *":$found:"*) ;; *) path=${path:+$path:}$found ;; esac
  done
  export LD_LIBRARY_PATH=$path${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
  say "CUDA libraries: $path"
  command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader >&2 || true
fi

# 2. The device against the CPU.
say "checking $device against the CPU"
"$bin" bench device --device "$device" --config "$config" --faces 100 --batch 8 --steps 3 > "$work/device-check.json" \
  || fail "tssr bench device failed (see above)"
cp "$work/device-check.json" "$out/"

# 3. Training for MINUTES.
say "training $(basename "$config" .toml) for $minutes minutes on $device"
"$bin" train --device "$device" --out "$work/run" --config "$config" --data procedural --seed "${SEED:-1}" \
  --batch "${BATCH:-16}" --max-faces "${MAX_FACES:-100}" --curriculum 40:2000 --lr "${LR:-5e-4}" --warmup 300 \
  --steps 100000000 --minutes "$minutes" --checkpoint-every 200 --snapshot-every 0 --val-every 250 --log-every 50 \
  2> "$work/train.log" || { cp "$work/train.log" "$out/"; tail -5 "$work/train.log" >&2; fail "training failed (see train.log)"; }
cp "$work/train.log" "$work/run/log.jsonl" "$work/run/loss.png" "$out/"

# 4. Export and evaluate.
"$bin" export "$work/run/checkpoint.safetensors" --out "$out/model.safetensors" --precision f16 \
  || fail "export failed"
"$bin" eval --device "$device" --checkpoint "$out/model.safetensors" --data "procedural:${EVAL_SHAPES:-100}" \
  --out "$work/eval" --no-renders > /dev/null 2> "$work/eval.log" || { tail -5 "$work/eval.log" >&2; fail "eval failed"; }
cp "$work/eval/report.json" "$work/eval/report.md" "$out/"

python3 - "$out" "$device" "$minutes" <<'PY'
import json, sys
out, device, minutes = sys.argv[1], sys.argv[2], float(sys.argv[3])
check = json.load(open(f"{out}/device-check.json"))
log = [json.loads(l) for l in open(f"{out}/log.jsonl")]
val = [l for l in log if "val_masked_accuracy" in l]
rate = [l["tokens_per_s"] for l in log[len(log) // 2:] if "tokens_per_s" in l]
summary = {
    "device": device, "minutes": minutes, "steps": log[-1]["step"] if log else 0,
    "train_wall_s": log[-1]["wall_s"] if log else 0,
    "tokens_per_s_median": sorted(rate)[len(rate) // 2] if rate else None,
    "held_out_masked_accuracy": val[-1]["val_masked_accuracy"] if val else None,
    "device_check": {k: check[k] for k in ("forward_max_abs_diff", "forward_max_abs_logit", "train_step_s", "cpu_over_device", "ops_max_abs_diff")},
    "test": json.load(open(f"{out}/report.json"))["summary"],
}
json.dump(summary, open(f"{out}/summary.json", "w"), indent=2)
print(json.dumps(summary, indent=2))
PY
ls -la "$out" >&2

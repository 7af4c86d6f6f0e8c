#!/usr/bin/env bash
# Sampler settings measured on held-out *validation* shapes (never the test shapes):
#
#   scripts/tune-sampler.sh CKPT N_SHAPES OUT_DIR "FLAGS" ["FLAGS" ...]
#   e.g. scripts/tune-sampler.sh weights/tssr-tiny-v64.safetensors 24 tune "--steps 10 --temperature 1" "--steps 20"
#
# One `tssr eval --data validation:N` per flag set; prints (and writes OUT_DIR/tune.csv):
#   flags,median_f1,mean_f1,mean_cd_l1,mean_nc,clean,empty,s_per_mesh
set -euo pipefail
ckpt=${1:?usage: scripts/tune-sampler.sh CKPT N_SHAPES OUT_DIR FLAGS...}
n=${2:?N_SHAPES}
out=${3:?OUT_DIR}
shift 3
tssr=${TSSR:-target/release/tssr}
[ -x "$tssr" ] || { echo "error: $tssr not built (cargo build --release -p tssr-cli)" >&2; exit 1; }
command -v python3 >/dev/null || { echo "error: python3 is needed to read the JSON reports" >&2; exit 1; }
mkdir -p "$out"
echo "flags,median_f1,mean_f1,mean_cd_l1,mean_nc,clean,empty,s_per_mesh" > "$out/tune.csv.tmp"
i=0
for flags in "$@"; do
  i=$((i + 1))
  rep="$out/run-$i"
  # shellcheck disable=SC2086 # flag sets are word-split on purpose
  "$tssr" eval --checkpoint "$ckpt" --data "validation:$n" --out "$rep" --no-renders --metric-points 4000 $flags >/dev/null 2>"$rep.log" \
    || { echo "error: eval with '$flags' failed, see $rep.log" >&2; exit 1; }
  python3 - "$rep" "$flags" >> "$out/tune.csv.tmp" <<'PY'
import json, sys
s = json.load(open(f"{sys.argv[1]}/report.json"))["summary"]
print(f'"{sys.argv[2]}",{s["median"]["f1"]:.4f},{s["mean"]["f1"]:.4f},{s["mean"]["cd_l1"]:.4f},{s["mean"]["nc"]:.4f},{s["clean"]:.2f},{s["empty"]},{s["seconds_per_mesh"]:.2f}')
PY
  tail -1 "$out/tune.csv.tmp"
done
mv "$out/tune.csv.tmp" "$out/tune.csv"

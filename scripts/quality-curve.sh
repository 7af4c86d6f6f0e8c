#!/usr/bin/env bash
# Quality against training time: evaluate every snapshot of a run on held-out *validation* shapes.
#
#   scripts/quality-curve.sh RUN_DIR [N_SHAPES] [extra `tssr eval` flags...]
#
# Writes RUN_DIR/curve/step-*/ (eval reports; a snapshot measured before is not measured again, so
# use CURVE_DIR=... for other flags) and prints RUN_DIR/curve/curve.csv:
#   step,train_wall_s,median_f1,mean_f1,mean_cd_l1,mean_nc,clean,empty
set -euo pipefail
run=${1:?usage: scripts/quality-curve.sh RUN_DIR [N_SHAPES] [eval flags...]}
n=${2:-16}
shift $(( $# >= 2 ? 2 : 1 ))
tssr=${TSSR:-target/release/tssr}
[ -x "$tssr" ] || { echo "error: $tssr not built (cargo build --release -p tssr-cli)" >&2; exit 1; }
command -v python3 >/dev/null || { echo "error: python3 is needed to read the JSON reports" >&2; exit 1; }
out=${CURVE_DIR:-$run/curve}
mkdir -p "$out"
csv="$out/curve.csv"
echo "step,train_wall_s,median_f1,mean_f1,mean_cd_l1,mean_nc,clean,empty" > "$csv.tmp"
for snap in "$run"/snapshots/step-*.safetensors; do
  [ -e "$snap" ] || { echo "error: no snapshots in $run/snapshots" >&2; exit 1; }
  name=$(basename "$snap" .safetensors)
  rep="$out/$name"
  # Snapshots already measured are kept (use another CURVE_DIR for other flags).
  if [ ! -s "$rep/report.json" ] || [ ! -s "$rep/info.json" ]; then
    "$tssr" eval --checkpoint "$snap" --data "validation:$n" --out "$rep" --no-renders --metric-points 4000 "$@" \
      >/dev/null 2>"$rep.log" || { echo "error: eval of $snap failed, see $rep.log" >&2; exit 1; }
    "$tssr" info --checkpoint "$snap" --json > "$rep/info.json"
  fi
  python3 - "$rep" >> "$csv.tmp" <<'PY'
import json, sys
rep = sys.argv[1]
r = json.load(open(f"{rep}/report.json"))
md = json.load(open(f"{rep}/info.json"))["checkpoint"]["metadata"]
s = r["summary"]
print(f'{md.get("step")},{md.get("train_wall_s")},{s["median"]["f1"]:.4f},{s["mean"]["f1"]:.4f},{s["mean"]["cd_l1"]:.4f},{s["mean"]["nc"]:.4f},{s["clean"]:.2f},{s["empty"]}')
PY
done
mv "$csv.tmp" "$csv"
cat "$csv"

#!/usr/bin/env bash
# Ablations at equal training budget (paper Tables 4-5 at small scale), then one results table.
#
#   scripts/ablations.sh OUT_DIR STEPS [N_TEST]
#
# Trains six models from scratch with the same seed, data, batch and steps:
#   full          TSSR as shipped (configs/tiny-v64.toml)
#   mask-only     no refiner pass, no L_uniform, no L_phi (sampled with --method mask-only)
#   no-conn       no connection loss
#   no-level-xa   no level cross-attention (config switch)
#   rope-1d       1-D RoPE instead of multi-level RoPE (config switch)
#   ar            the autoregressive baseline sized to the same parameter count (--model ar)
# then evaluates each on the same N_TEST held-out procedural test shapes (default 50) with
# strategy S1, and TSSR full also with S2 and S3. Writes OUT_DIR/<name>/ (runs and reports) and
# OUT_DIR/results.md + results.csv. Knobs (environment): MAX_FACES (default 40), BATCH (4), SEED (1),
# LR (5e-4), WARMUP (100), TSSR (the binary), THREADS (CPU threads per run; default all),
# ONLY (space-separated run names: train and evaluate only those, no table; e.g. two instances with
# THREADS=1 on disjoint ONLY lists use two cores, then one plain call writes the table).
# A run already finished is not trained again, an interrupted one resumes, a report is not redone.
set -euo pipefail
out=${1:?usage: scripts/ablations.sh OUT_DIR STEPS [N_TEST]}
steps=${2:?STEPS}
ntest=${3:-50}
max_faces=${MAX_FACES:-40}
batch=${BATCH:-4}
seed=${SEED:-1}
lr=${LR:-5e-4}
warmup=${WARMUP:-100}
tssr=${TSSR:-target/release/tssr}
only=${ONLY:-}
threads=${THREADS:+--threads $THREADS}
root=$(cd "$(dirname "$0")/.." && pwd)
[ -x "$tssr" ] || { echo "error: $tssr not built (cargo build --release -p tssr-cli)" >&2; exit 1; }
command -v python3 >/dev/null || { echo "error: python3 is needed to read the JSON reports" >&2; exit 1; }
mkdir -p "$out/configs"
base="$root/configs/tiny-v64.toml"
sed 's/^level_cross_attention = true/level_cross_attention = false/; s/^name = .*/name = "tiny-v64-no-level-xa"/' "$base" > "$out/configs/no-level-xa.toml"
sed 's/^rope = "multi_level"/rope = "one_d"/; s/^name = .*/name = "tiny-v64-rope-1d"/' "$base" > "$out/configs/rope-1d.toml"
grep -q 'level_cross_attention = false' "$out/configs/no-level-xa.toml" && grep -q 'rope = "one_d"' "$out/configs/rope-1d.toml" \
  || { echo "error: could not derive the ablation configs from $base" >&2; exit 1; }

# name | train flags | eval flags
runs=(
  "full|--config $base|"
  "mask-only|--config $base --no-refiner|--method mask-only"
  "no-conn|--config $base --no-connection-loss|"
  "no-level-xa|--config $out/configs/no-level-xa.toml|"
  "rope-1d|--config $out/configs/rope-1d.toml|"
  "ar|--config $base --model ar|"
)
common="--data procedural --seed $seed --batch $batch --max-faces $max_faces --lr $lr --warmup $warmup"
evals=()
for r in "${runs[@]}"; do
  IFS='|' read -r name train_flags eval_flags <<< "$r"
  if [ -n "$only" ] && [[ " $only " != *" $name "* ]]; then
    continue
  fi
  dir="$out/$name"
  if [ -s "$dir/run/done" ]; then
    echo "$name: trained before"
  else
    echo "$name: training $steps steps"
    resume=""
    [ -e "$dir/run/checkpoint.safetensors" ] && resume="--resume"
    mkdir -p "$dir"
    # shellcheck disable=SC2086 # flag lists are word-split on purpose
    if [ -n "$resume" ]; then
      "$tssr" $threads train --out "$dir/run" --resume --steps "$steps" --snapshot-every 0 --val-every 0 --checkpoint-every 50 2>"$dir/train.log"
    else
      "$tssr" $threads train --out "$dir/run" --steps "$steps" --snapshot-every 0 --val-every 0 --checkpoint-every 50 $common $train_flags 2>"$dir/train.log"
    fi || { echo "error: training $name failed, see $dir/train.log" >&2; exit 1; }
    echo "$steps" > "$dir/run/done"
  fi
  strategies="s1"
  [ "$name" = full ] && strategies="s1 s2 s3"
  for s in $strategies; do
    rep="$dir/eval-$s"
    if [ ! -s "$rep/report.json" ]; then
      # shellcheck disable=SC2086
      "$tssr" $threads eval --checkpoint "$dir/run/checkpoint.safetensors" --data "procedural:$ntest" --strategy "$s" \
        --out "$rep" --no-renders --label "$name" $eval_flags >/dev/null 2>"$rep.log" \
        || { echo "error: eval of $name ($s) failed, see $rep.log" >&2; exit 1; }
    fi
    evals+=("$name|$s|$rep|$dir/run/run.json")
  done
done

[ -n "$only" ] && exit 0
python3 - "$out" "$steps" "$ntest" "$max_faces" "$batch" "$seed" "${evals[@]}" <<'PY'
import json, sys
out, steps, ntest, max_faces, batch, seed = sys.argv[1:7]
rows = []
for spec in sys.argv[7:]:
    name, strategy, rep, runjson = spec.split("|")
    r = json.load(open(f"{rep}/report.json"))
    s = r["summary"]
    log = [json.loads(l) for l in open(runjson.replace("run.json", "log.jsonl"))]
    wall = log[-1]["wall_s"] if log else float("nan")
    rows.append(dict(name=name, strategy=strategy, hd=s["mean"]["hd"], cd_l1=s["mean"]["cd_l1"],
                     cd_l2=s["mean"]["cd_l2"], nc=s["mean"]["nc"], f1=s["mean"]["f1"],
                     f1_median=s["median"]["f1"], watertight=s["watertight"], clean=s["clean"],
                     faces_ratio=s["faces_out_over_asked"], s_per_mesh=s["seconds_per_mesh"],
                     empty=s["empty"], train_wall_s=wall))
keys = list(rows[0].keys())
with open(f"{out}/results.csv", "w") as f:
    f.write(",".join(keys) + "\n")
    for r in rows:
        f.write(",".join(f"{r[k]:.4f}" if isinstance(r[k], float) else str(r[k]) for k in keys) + "\n")
with open(f"{out}/results.md", "w") as f:
    f.write(f"Ablations: {steps} steps each, seed {seed}, batch {batch}, procedural shapes of at most {max_faces} faces; "
            f"{ntest} held-out test shapes. Means (F1 also median); CD-L2 x 1e-3.\n\n")
    f.write("| model | strategy | HD | CD-L1 | CD-L2 | NC | F1 | F1 median | clean | watertight | out/asked | s/mesh | train s |\n")
    f.write("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n")
    for r in rows:
        f.write(f"| {r['name']} | {r['strategy'].upper()} | {r['hd']:.3f} | {r['cd_l1']:.3f} | {r['cd_l2']:.1f} | {r['nc']:.3f} | "
                f"{r['f1']:.3f} | {r['f1_median']:.3f} | {100*r['clean']:.0f}% | {100*r['watertight']:.0f}% | "
                f"{r['faces_ratio']:.2f} | {r['s_per_mesh']:.2f} | {r['train_wall_s']:.0f} |\n")
print(open(f"{out}/results.md").read())
PY

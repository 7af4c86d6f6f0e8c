#!/usr/bin/env bash
# Build tssr with CUDA (sm_90: H100 / H200) on a machine without a GPU or a CUDA toolkit, following
# ../shared/docs/cuda-build.md:
#
#   scripts/build-cuda.sh   → target/cuda/release/tssr, and target/cuda/tssr (stripped) + tssr.gz
#                             (~8 min cold on 2 idle cores, 35 min measured beside other jobs; ~1.2 GB
#                             of wheels; the gzip, ~14 MB, is what travels to a GPU machine, see
#                             scripts/gpu-train.sh)
#
# 1. the pinned CUDA 13.0 wheels (nvcc, headers, cudart, cuBLAS, cuRAND, NVRTC) into .cuda/site (ignored);
# 2. unversioned symlinks and lib64 -> lib in their shared tree (CU = .cuda/site/nvidia/cu13);
# 3. a link-time-only stub libcuda.so (soname libcuda.so.1) from the cu* functions cudarc declares,
#    in CU/lib/stubs: the real one comes with the GPU machine's driver (never ship the stub);
# 4. cargo build --release --features cuda into target/cuda (its own target dir: the CPU build in
#    target/release is not rebuilt).
# Idempotent: finished steps are checked and skipped. Environment: CUDA_DIR (default .cuda),
# CUDA_COMPUTE_CAP (default 90). On a machine with a CUDA toolkit, `cargo build --release --features
# cuda` is the whole build (README).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
dir=${CUDA_DIR:-$root/.cuda}
cap=${CUDA_COMPUTE_CAP:-90}
say() { echo "build-cuda: $*" >&2; }
fail() { say "error: $*"; exit 1; }

wheels=(
  nvidia-cuda-nvcc==13.0.88 nvidia-cuda-crt==13.0.88 nvidia-nvvm==13.0.88 nvidia-cuda-runtime==13.0.96
  nvidia-cuda-cccl==13.0.85 nvidia-cuda-nvrtc==13.0.88 nvidia-cublas==13.0.2.14 nvidia-curand==10.4.0.35
)
site=$dir/site
cu=$site/nvidia/cu13
marker=$dir/wheels.txt

# 1. Wheels (pinned: the cudarc of candle 0.11.1 supports CUDA <= 13.4; nvcc 13.5 breaks its build).
if [ -x "$cu/bin/nvcc" ] && [ -f "$marker" ] && [ "$(cat "$marker")" = "${wheels[*]}" ]; then
  say "1/4 CUDA 13.0 wheels: present in $site"
else
  command -v python3 >/dev/null || fail "python3 with pip is needed to fetch the CUDA wheels"
  say "1/4 installing the CUDA 13.0 wheels into $site (~1.2 GB)"
  mkdir -p "$site"
  python3 -m pip install --quiet --disable-pip-version-check --no-deps --upgrade --target "$site" "${wheels[@]}" \
    || fail "pip could not install the CUDA wheels (is PyPI reachable?)"
  [ -x "$cu/bin/nvcc" ] || fail "the wheels installed but $cu/bin/nvcc is missing (did the wheel layout change?)"
  echo "${wheels[*]}" > "$marker"
fi

# 2. Unversioned names for the linker, and lib64 -> lib.
say "2/4 library symlinks in $cu/lib"
for pair in libcudart.so:libcudart.so.13 libcublas.so:libcublas.so.13 libcublasLt.so:libcublasLt.so.13 \
  libcurand.so:libcurand.so.10 libnvrtc.so:libnvrtc.so.13; do
  link=${pair%%:*}
  target=${pair##*:}
  [ -e "$cu/lib/$target" ] || fail "$cu/lib/$target is missing"
  ln -sfn "$target" "$cu/lib/$link"
done
[ -e "$cu/lib64" ] || ln -sfn lib "$cu/lib64"

# 3. The link-time stub of the driver library.
stub=$cu/lib/stubs/libcuda.so
if [ -f "$stub" ]; then
  say "3/4 link-time stub libcuda.so: present"
else
  say "3/4 building the link-time stub libcuda.so"
  command -v gcc >/dev/null || fail "gcc is needed to build the stub"
  cargo fetch --locked >/dev/null 2>&1 || fail "cargo fetch failed (is crates.io reachable?)"
  cudarc=$(cargo metadata --locked --format-version 1 --features tssr-cli/cuda 2>/dev/null \
    | python3 -c 'import json,sys; print(next(p["manifest_path"] for p in json.load(sys.stdin)["packages"] if p["name"]=="cudarc").rsplit("/",1)[0])') \
    || fail "could not locate the cudarc sources (cargo metadata --features tssr-cli/cuda)"
  names=$(grep -rhoE "pub (unsafe )?fn cu[A-Za-z0-9_]+" "$cudarc/src/driver/sys" | awk '{print $NF}' | sort -u)
  [ "$(echo "$names" | wc -l)" -gt 100 ] || fail "found too few cu* functions in $cudarc/src/driver/sys"
  mkdir -p "$cu/lib/stubs"
  c=$(mktemp --suffix=.c)
  # Every driver entry point answers CUDA_ERROR_NO_DEVICE (100): linking only, never loaded.
  for n in $names; do echo "int $n(void) { return 100; }"; done > "$c"
  gcc -shared -fPIC -Wl,-soname,libcuda.so.1 -o "$stub.tmp" "$c" || fail "gcc could not build the stub"
  mv "$stub.tmp" "$stub"
  rm -f "$c"
fi

# 4. The build.
say "4/4 cargo build --release --features cuda (sm_$cap) into target/cuda"
export PATH=$cu/bin:$PATH CUDA_HOME=$cu CUDA_PATH=$cu CUDA_ROOT=$cu CUDA_COMPUTE_CAP=$cap
export LIBRARY_PATH=$cu/lib:$cu/lib/stubs${LIBRARY_PATH:+:$LIBRARY_PATH}
CARGO_TARGET_DIR=$root/target/cuda cargo build --release --locked -p tssr-cli --features cuda \
  || fail "cargo build --features cuda failed (see above)"
bin=$root/target/cuda/release/tssr
[ -x "$bin" ] || fail "no binary at $bin"
# The stub must not be on the binary's run-time search path.
if readelf -d "$bin" | grep -E "RPATH|RUNPATH" | grep -q stubs; then
  fail "$bin has the stub directory in its run-time path"
fi
readelf -d "$bin" | grep -q "libcuda.so.1" || fail "$bin does not link libcuda.so.1: not a CUDA build?"
# What travels: without debug info, and gzipped (a GPU machine's working tree is limited in size).
strip -o "$root/target/cuda/tssr.tmp" "$bin" && mv "$root/target/cuda/tssr.tmp" "$root/target/cuda/tssr"
gzip -9 -c "$root/target/cuda/tssr" > "$root/target/cuda/tssr.gz.tmp" && mv "$root/target/cuda/tssr.gz.tmp" "$root/target/cuda/tssr.gz"
say "done: $bin; stripped target/cuda/tssr ($(du -h "$root/target/cuda/tssr" | cut -f1)), target/cuda/tssr.gz ($(du -h "$root/target/cuda/tssr.gz" | cut -f1))"
say "on a GPU machine: scripts/gpu-train.sh OUT_DIR MINUTES"

#!/usr/bin/env bash
# The GPU measurement, prepared for a machine with a GPU: one call measures the GPU backend
# against the CPU backend on the same machine and checks their parity, writing its tables
# under $OUT.
#
#   cargo build --release && strip -o ulag-bin target/release/ulag
#   OUT=/tmp/gpu-out benches/gpu_device.sh ./ulag-bin
#
# Steps (each writes one file under $OUT; a failing step is recorded, and the rest still run):
#   env.txt         the machine: CPU, GPU (nvidia-smi where present), Vulkan loader and ICDs
#   adapters.txt    `ulag adapters`
#   kernels.txt     `ulag bench kernels --backend all`: rays, particle updates and ICP
#                   correspondences per second, CPU then GPU, at each batch size
#   bench_grid.txt  `ulag bench grid --backend all`: the paper's cells as one batch per size
#   grid_times.txt  the full paper grid, `--backend cpu` then `--backend gpu`, wall and CPU time
#   parity.txt      `ulag compare` of the two full-grid runs (exact on lavapipe; within
#                   --rel-tol elsewhere, and a hardware GPU may differ past it: recorded)
#   bench_stream.txt `ulag bench grid --backend all` on a 30 Hz stream with log-normal
#                   latencies, every-frame updates: the capture load streaming multiplies
#   stream_parity.txt a small stream grid (2 latency specs x both update policies x 10 seeds,
#                   2 % drops) on each backend, and `ulag compare` of the two
# SIZES (default 1000,10000,100000) and REPS (default 3) set the benchmarks' batch sizes and
# repetitions.
#
# Vulkan on a bare machine: where no libvulkan is installed, the loader packages may travel in
# .gl/*.deb (downloaded beforehand with apt-get download libvulkan1 …); they are unpacked here.
# Where the NVIDIA ICD is installed outside the loader's search path, VK_DRIVER_FILES points at
# it.
set -uo pipefail
ULAG="${1:-target/release/ulag}"
OUT="${OUT:?set OUT to the folder the tables go to}"
SIZES="${SIZES:-1000,10000,100000}"
REPS="${REPS:-3}"
mkdir -p "$OUT"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
[ -x "$ULAG" ] || { echo "$ULAG: no ulag binary there (build it: cargo build --release)" >&2; exit 2; }

if ! ldconfig -p 2>/dev/null | grep -q libvulkan && compgen -G ".gl/*.deb" >/dev/null; then
  for f in .gl/*.deb; do dpkg -x "$f" /; done
  ldconfig
fi
nvidia_icd=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
if [ -z "${VK_DRIVER_FILES:-}" ] && [ -f "$nvidia_icd" ]; then
  export VK_DRIVER_FILES="$nvidia_icd"
fi
export NODEVICE_SELECT=1

# step NAME FILE COMMAND…: run COMMAND, its output and exit status into $OUT/FILE.
step() {
  local name="$1" file="$OUT/$2"
  shift 2
  echo "== $name: $*" | tee -a "$file"
  "$@" >>"$file" 2>&1
  local rc=$?
  echo "== $name: exit $rc" | tee -a "$file"
}

{
  date -u
  uname -a
  lscpu 2>/dev/null | grep -E 'Model name|^CPU\(s\)'
  command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv
  ldconfig -p 2>/dev/null | grep libvulkan
  echo "VK_DRIVER_FILES=${VK_DRIVER_FILES:-}"
  ls /usr/share/vulkan/icd.d /etc/vulkan/icd.d 2>/dev/null
  "$ULAG" --version
} >"$OUT/env.txt" 2>&1

step adapters adapters.txt "$ULAG" adapters
step kernels kernels.txt "$ULAG" bench kernels --backend all --sizes "$SIZES" --reps "$REPS"
step "bench grid" bench_grid.txt "$ULAG" bench grid --backend all --sizes "$SIZES" --reps "$REPS"
for b in cpu gpu; do
  step "grid $b" grid_times.txt /usr/bin/time -f "$b: %e s wall, %U+%S CPU-s, %M KB peak" \
    "$ULAG" grid --out "$work/$b" --backend "$b" --quiet
done
step parity parity.txt "$ULAG" compare "$work/gpu" "$work/cpu"
stream=(--period-ms 33.3 --latencies lognormal:100:0.5 --updates every-frame --drop-prob 0.02)
step "bench stream" bench_stream.txt "$ULAG" bench grid --backend all --sizes "$SIZES" \
  --reps "$REPS" "${stream[@]}"
for b in cpu gpu; do
  step "stream grid $b" stream_parity.txt "$ULAG" grid --out "$work/stream-$b" --backend "$b" \
    --quiet --period-ms 33.3 --latencies fixed:66,lognormal:100:0.5 --updates once,every-frame \
    --drop-prob 0.02 --seeds 10
done
step "stream parity" stream_parity.txt "$ULAG" compare "$work/stream-gpu" "$work/stream-cpu"
ls -l "$OUT"

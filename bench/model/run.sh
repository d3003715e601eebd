#!/usr/bin/env bash
# Benchmarks the Rust model (burn 0.22; the flex CPU backend, and others in BACKENDS) beside its PyTorch peer, in the same
# job, with the same thread count: a training step (batch 32, P = 3, K = 4, paper dims,
# forward + backward + Adam) and inference (batch 1 and 32). Prints a Markdown table.
#
#   bench/model/run.sh [VARIANT] [THREADS] [REPS]
#
# Needs PyTorch in bench/.venv (python3 -m venv bench/.venv && bench/.venv/bin/pip install torch).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
variant="${1:-full}"
threads="${2:-$(nproc)}"
reps="${3:-5}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
py="${PYTHON:-$root/bench/.venv/bin/python}"

# BACKENDS: burn backends to run, comma-separated (flex, wgpu, tch, cuda); each one other
# than flex is built with its Cargo feature (wgpu needs a Vulkan driver at run time: Debian's
# mesa-vulkan-drivers gives lavapipe on a CPU).
backends="${BACKENDS:-flex}"
features="$(echo "$backends" | tr ',' '\n' | grep -v '^flex$' | paste -sd, || true)"
cargo build --release -q -p vehpose-model --example bench --manifest-path "$root/Cargo.toml" \
    ${features:+--features "$features"}
rust_jsons=()
for b in ${backends//,/ }; do
    rust_jsons+=("$(RAYON_NUM_THREADS="$threads" "$CARGO_TARGET_DIR/release/examples/bench" "$variant" "$reps" "$b")")
done
torch_json="$(OMP_NUM_THREADS="$threads" MKL_NUM_THREADS="$threads" "$py" "$here/bench_torch.py" "$threads" "$variant" "$reps")"

"$py" - "$torch_json" "$threads" "${rust_jsons[@]}" <<'PY'
import json, sys
t, threads = json.loads(sys.argv[1]), sys.argv[2]
rs = [json.loads(a) for a in sys.argv[3:]]
print(f"variant {rs[0]['variant']}, {threads} threads; parameters: burn {rs[0]['params']}, PyTorch {t['params']}")
for r in rs:
    print(f"({r['impl']}: batch preparation incl. TRPE soft-DTW, batch 32: {r['prepare_b32_s']*1000:.1f} ms, not in the step time)")
names = [r['impl'].replace('burn 0.22 ', 'burn ') for r in rs]
print(f"\n| median seconds | {' | '.join(names)} | {t['impl']} | {' | '.join('ratio ' + n + '/torch' for n in names)} |")
print("| --- |" + " --- |" * (2 * len(rs) + 1))
for key, name in [("train_step_s", "train step (B 32)"), ("infer_b1_s", "inference (B 1)"), ("infer_b32_s", "inference (B 32)")]:
    cells = [f"{r[key]:.4f}" for r in rs] + [f"{t[key]:.4f}"] + [f"{r[key]/t[key]:.2f}" for r in rs]
    print(f"| {name} | " + " | ".join(cells) + " |")
# Achieved rate of a training step: the step's matrix-product FLOP (PyTorch's counter on the
# peer, same architecture) over each one's time, against the peak of the cores used: AVX2
# with two 256-bit FMA units, 2 × 8 f32 lanes × 2 FLOP per cycle, at the clock /proc/cpuinfo
# reports.
gflop = t["train_step_gflop"]
mhz = [float(l.split(":")[1]) for l in open("/proc/cpuinfo") if l.startswith("cpu MHz")]
flags = next((l for l in open("/proc/cpuinfo") if l.startswith("flags")), "")
if mhz and " avx2" in flags and " fma" in flags:
    peak = int(threads) * (sum(mhz) / len(mhz)) / 1000 * 32
    peak_text = f"{peak:.0f} GFLOP/s ({threads} cores × {sum(mhz) / len(mhz) / 1000:.2f} GHz × 32 FLOP per cycle, AVX2 FMA)"
else:
    peak, peak_text = None, "unknown (no AVX2 FMA or no clock in /proc/cpuinfo)"
print(f"\ntraining step: {gflop:.1f} GFLOP of matrix products (forward + backward); peak {peak_text}")
print("\n| training step | seconds | GFLOP/s | of peak |")
print("| --- | --- | --- | --- |")
for name, r in list(zip(names, rs)) + [(t["impl"], t)]:
    rate = gflop / r["train_step_s"]
    share = f"{100 * rate / peak:.1f} %" if peak else "–"
    print(f"| {name} | {r['train_step_s']:.2f} | {rate:.1f} | {share} |")
PY

#!/usr/bin/env bash
# Benchmarks the Rust model (burn 0.22, flex CPU backend) beside its PyTorch peer, in the same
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

cargo build --release -q -p vehpose-model --example bench --manifest-path "$root/Cargo.toml"
rust_json="$(RAYON_NUM_THREADS="$threads" "$CARGO_TARGET_DIR/release/examples/bench" "$variant" "$reps")"
torch_json="$(OMP_NUM_THREADS="$threads" MKL_NUM_THREADS="$threads" "$py" "$here/bench_torch.py" "$threads" "$variant" "$reps")"

"$py" - "$rust_json" "$torch_json" "$threads" <<'PY'
import json, sys
r, t, threads = json.loads(sys.argv[1]), json.loads(sys.argv[2]), sys.argv[3]
print(f"variant {r['variant']}, {threads} threads; parameters: burn {r['params']}, PyTorch {t['params']}")
print(f"(burn batch preparation incl. TRPE soft-DTW, batch 32: {r['prepare_b32_s']*1000:.1f} ms, not in the step time)\n")
print(f"| {'median seconds':<24} | {'burn ' + 'flex':>10} | {t['impl']:>16} | ratio burn/torch |")
print("| --- | --- | --- | --- |")
for key, name in [("train_step_s", "train step (B 32)"), ("infer_b1_s", "inference (B 1)"), ("infer_b32_s", "inference (B 32)")]:
    print(f"| {name:<24} | {r[key]:>10.4f} | {t[key]:>16.4f} | {r[key]/t[key]:>16.2f} |")
PY

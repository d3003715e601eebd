#!/usr/bin/env bash
# TRPE preparation of one training batch (B 32, P 3, K 4, the paper's 50 observed frames
# and 40 windows of 11 frames): vehpose's Rust against the TBIFormer reference's way (soft-DTW
# in Python loops every batch; and with a numba-jitted soft-DTW when numba is installed), same
# trajectories, in one job. Checks that every implementation gives the same buckets
# (checksum) and prints a Markdown table.
#
#   bench/trpe/run.sh [B] [P] [K]
#
# PYTHON: an interpreter (numba optional); default python3.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
b="${1:-32}"; p="${2:-3}"; k="${3:-4}"
py="${PYTHON:-python3}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
cargo build --release -q -p vehpose-model --example trpe_bench --manifest-path "$root/Cargo.toml"
jsons=("$("$CARGO_TARGET_DIR/release/examples/trpe_bench" "$b" "$p" "$k" 20)")
jsons+=("$("$py" "$here/reference_trpe.py" "$b" "$p" "$k" 3)")
if "$py" -c "import numba" 2>/dev/null; then
    jsons+=("$("$py" "$here/reference_trpe.py" "$b" "$p" "$k" 5 --numba)")
fi
"$py" - "${jsons[@]}" <<'PY'
import json, sys
rows = [json.loads(a) for a in sys.argv[1:]]
ours = rows[0]
print(f"TRPE of one batch: B {ours['batch']}, P {ours['persons']}, K {ours['vehicles']}, {ours['windows']} windows; median seconds\n")
print("| implementation | seconds per batch | vehpose is faster by | buckets checksum |")
print("| --- | --- | --- | --- |")
for r in rows:
    same = "same" if r["checksum"] == ours["checksum"] else f"DIFFERENT ({r['checksum']})"
    print(f"| {r['impl']} | {r['seconds']:.4f} | {r['seconds'] / ours['seconds']:.0f}× | {same} |")
print(f"\nvehpose bucketed {100 * ours['bounded']:.1f} % of the windows from the hard-DTW bounds "
      "(the rest by the full soft-DTW, as the reference does all of them)")
if any(r["checksum"] != ours["checksum"] for r in rows):
    sys.exit("the implementations disagree on the buckets")
PY

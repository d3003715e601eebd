#!/usr/bin/env bash
# The vehicle-conditioned networks against a non-neural peer on the same samples, in one job:
# `vehpose compare` trains (or reuses) the networks over three seeds, `peer.py` fits
# LightGBM with and without vehicle features, once with the squared error (the conditional
# mean) and once with the absolute error (the conditional median, the kind of forecast the
# networks' MPJPE loss makes), `table.py` prints the pelvis errors side by side.
#
#   bench/vehicles/run.sh DEMO_OUT [COMPARE_OUT] [SEEDS]
#
# DEMO_OUT is the folder of `vehpose demo` (its samples/, demo.toml, demo-paper-form.toml);
# COMPARE_OUT defaults to DEMO_OUT/compare, SEEDS to 1,2,3. Needs bench/vehicles/.venv
# (see README.md) and a release build of vehpose.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
demo="${1:?usage: run.sh DEMO_OUT [COMPARE_OUT] [SEEDS]}"
out="${2:-$demo/compare}"
seeds="${3:-1,2,3}"
vehpose="${VEHPOSE:-$root/target/release/vehpose}"
python="${PYTHON:-$here/.venv/bin/python}"
[ -x "$vehpose" ] || { echo "build vehpose first: cargo build --release" >&2; exit 1; }
[ -x "$python" ] || { echo "make the venv first (bench/vehicles/README.md)" >&2; exit 1; }
"$vehpose" compare --samples "$demo/samples" --condition 1,2 --seeds "$seeds" \
    --arm "tbiformer=tbiformer:$demo/demo.toml" \
    --arm "full=full:$demo/demo.toml" \
    --arm "paper-form=full:$demo/demo-paper-form.toml" \
    --out "$out"
(cd "$here" && "$python" peer.py "$demo/samples" --condition 1,2 --json "$out/peer.json")
(cd "$here" && "$python" peer.py "$demo/samples" --condition 1,2 --objective l1 \
    --json "$out/peer-l1.json")
echo
"$python" "$here/table.py" "$out/compare.json" "$out/peer.json" "$out/peer-l1.json"

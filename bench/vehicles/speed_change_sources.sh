#!/usr/bin/env bash
# How many of the speed-change windows the vehicles cause: the demo's street (64 scenes of
# 17 s, 70 % crossers, 0.3 vehicles per lane and second, native 10 Hz windows every 0.5 s)
# generated once with its traffic and once with none, same seeds; the share of windows whose
# pedestrian's speed changes by >= 0.5 m/s within the forecast second, per split. The
# difference is what the vehicles add: an upper bound on the share of speed changes a
# vehicle-conditioned network can explain.
#
#   bench/vehicles/speed_change_sources.sh OUT [SEEDS]      (SEEDS default: 7,8,9)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
out="${1:?usage: speed_change_sources.sh OUT [SEEDS]}"
seeds="${2:-7,8,9}"
vehpose="${VEHPOSE:-$root/target/release/vehpose}"
python="${PYTHON:-$here/.venv/bin/python}"
[ -x "$vehpose" ] || { echo "build vehpose first: cargo build --release" >&2; exit 1; }
mkdir -p "$out"
folders=()
for seed in ${seeds//,/ }; do
    for traffic in 0.3 0; do
        d="$out/seed$seed-traffic$traffic"
        "$vehpose" synth --scenes 64 --seed "$seed" --fps 10 --duration 17 --crossers 0.7 \
            --traffic "$traffic" --out "$d/scenes" --overwrite > "$d.synth.log"
        "$vehpose" segment --scenes "$d/scenes" --out "$d/samples" --protocol native10hz \
            --stride 5 --overwrite > "$d.segment.log"
        folders+=("$d/samples")
    done
done
(cd "$here" && "$python" speed_change_rate.py "${folders[@]}")

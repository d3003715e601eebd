#!/usr/bin/env python3
"""Segmentation benchmark: `vehpose segment` against the Python peer, same scenes, same run.

Generates (once, cached) a Waymo-3DSkelMo-scale synthetic scene set with `vehpose synth`,
then runs, each as a child process measured with wait4 (wall time and peak resident memory):

  * `vehpose segment` (the Rust implementation; writes every condition's sample shards),
  * `vehpose segment --counts-only` (the same without writing, the peer's job),
  * `segment_peer.py` (numpy + cKDTree; counts only),

prints wall time, peak memory and the samples per condition (N_p, K) at th = 15 m side by
side, with the speed ratio, and checks that both give the same counts at every threshold.
Exits with status 1 when the counts differ.

Usage (from the repository root, after `cargo build --release -p vehpose-cli`):
    bench/segment/.venv/bin/python bench/segment/bench.py [--scenes 837] [--threads 2]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))


def run_measured(cmd, env=None, capture=False):
    """Runs `cmd`, returns (wall seconds, peak RSS in MB, its stdout when `capture`)."""
    import tempfile
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, env=env, stdout=out if capture else subprocess.DEVNULL,
                                stderr=err, text=True)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            err.seek(0)
            sys.exit(f"{' '.join(cmd)} failed with status {proc.returncode}:\n{err.read()}")
        out.seek(0)
        return wall, usage.ru_maxrss / 1024.0, out.read() if capture else None


def ensure_scenes(args, vehpose):
    """The synthetic scene set, regenerated only when its parameters changed."""
    folder = os.path.join(args.workdir, "scenes")
    params = {"scenes": args.scenes, "duration": args.duration,
              "pedestrians": args.pedestrians, "seed": args.seed}
    stamp = os.path.join(args.workdir, "scenes.params.json")
    if os.path.exists(os.path.join(folder, "manifest.json")) and os.path.exists(stamp):
        with open(stamp) as f:
            if json.load(f) == params:
                return folder, None
    os.makedirs(args.workdir, exist_ok=True)
    cmd = [vehpose, "synth", "--scenes", str(args.scenes), "--duration", str(args.duration),
           "--pedestrians", str(args.pedestrians), "--seed", str(args.seed),
           "--out", folder, "--overwrite"]
    wall, _, _ = run_measured(cmd)
    with open(stamp, "w") as f:
        json.dump(params, f)
    return folder, wall


def rust_counts(report):
    """segmentation.json rows -> {threshold: {"np,k": count summed over the splits}}."""
    out = {}
    for row in report["counts"]:
        th = f"{row['threshold']:g}"
        key = f"{row['np']},{row['k']}"
        out.setdefault(th, {}).setdefault(key, 0)
        out[th][key] += row["count"]
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", type=int, default=837)
    ap.add_argument("--duration", type=float, default=17.0, help="seconds per scene")
    ap.add_argument("--pedestrians", type=float, default=27.0, help="mean per scene")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2, help="threads for the Rust side")
    ap.add_argument("--workdir", default="/tmp/vehpose-bench-segment")
    ap.add_argument("--vehpose", default=os.path.join(REPO, "target", "release", "vehpose"))
    ap.add_argument("--python", default=sys.executable, help="interpreter for the peer")
    ap.add_argument("--skip-peer", action="store_true", help="time the Rust side only")
    args = ap.parse_args()
    if not os.path.exists(args.vehpose):
        sys.exit(f"{args.vehpose} not found: run `cargo build --release -p vehpose-cli`")

    scenes, synth_wall = ensure_scenes(args, args.vehpose)
    if synth_wall is not None:
        print(f"generated {args.scenes} scenes in {synth_wall:.1f} s -> {scenes}")
    samples = os.path.join(args.workdir, "samples")
    shutil.rmtree(samples, ignore_errors=True)

    env = dict(os.environ, RAYON_NUM_THREADS=str(args.threads))
    rust_wall, rust_rss, _ = run_measured(
        [args.vehpose, "segment", "--scenes", scenes, "--out", samples, "--overwrite"], env=env)
    with open(os.path.join(samples, "segmentation.json")) as f:
        rust = rust_counts(json.load(f))
    written = sum(os.path.getsize(os.path.join(d, f))
                  for d, _, files in os.walk(samples) for f in files)
    counted = os.path.join(args.workdir, "counts")
    count_wall, count_rss, _ = run_measured(
        [args.vehpose, "segment", "--scenes", scenes, "--out", counted, "--overwrite",
         "--counts-only"], env=env)
    with open(os.path.join(counted, "segmentation.json")) as f:
        if rust_counts(json.load(f)) != rust:
            sys.exit("vehpose segment --counts-only counted differently from vehpose segment")

    peer = None
    if not args.skip_peer:
        peer_wall, peer_rss, out = run_measured(
            [args.python, os.path.join(HERE, "segment_peer.py"), scenes, "--json"],
            capture=True)
        peer = json.loads(out)

    print(f"\nsegmentation of {args.scenes} scenes x {args.duration:g} s "
          f"(paper protocol: 25 fps, 50 + 25 frames, stride 75), Rust on {args.threads} threads")
    print(f"| {'':<40} | {'wall (s)':>9} | {'peak RSS (MB)':>13} | {'peer / this':>11} |")
    print(f"| {'-' * 40} | {'-' * 9} | {'-' * 13} | {'-' * 11} |")
    rows = [(f"vehpose segment (writes {written / 1e9:.2f} GB)", rust_wall, rust_rss),
            ("vehpose segment --counts-only", count_wall, count_rss)]
    if peer is not None:
        rows.append(("Python peer (counts only)", peer_wall, peer_rss))
    for name, wall, rss in rows:
        ratio = f"{peer_wall / wall:.1f}x" if peer is not None else "-"
        print(f"| {name:<40} | {wall:>9.2f} | {rss:>13.0f} | {ratio:>11} |")
    print("\nsamples per condition at th = 15 m (train + validation + test)")
    print("K \\ N_p " + "".join(f"{n:>10}" for n in range(1, 5)))
    for k in range(5):
        print(f"{k:>7} " + "".join(f"{rust['15'].get(f'{n},{k}', 0):>10}" for n in range(1, 5)))

    if peer is None:
        return 0
    mismatches = [(th, key, n, peer["counts"].get(th, {}).get(key))
                  for th, row in rust.items() for key, n in row.items()
                  if peer["counts"].get(th, {}).get(key) != n]
    checked = sum(len(r) for r in rust.values())
    if mismatches:
        print(f"\nCOUNTS DIFFER in {len(mismatches)} of {checked} (threshold, N_p, K) cells:")
        for th, key, n, m in mismatches[:20]:
            print(f"  th {th} m, (N_p, K) = ({key}): vehpose {n}, peer {m}")
        return 1
    print(f"\ncounts identical in all {checked} (threshold, N_p, K) cells "
          f"(thresholds {', '.join(sorted(rust, key=float))} m)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

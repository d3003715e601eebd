#!/usr/bin/env python3
"""Python peer of vehpose's scene segmentation (paper §2.2, SPEC §4), for benchmarking.

A plain numpy + scipy cKDTree implementation of the same algorithm as the Rust code, scene by
scene, meant to give exactly the same sample counts per condition (N_p, K) and to be timed
against it. It reads a vehpose scene set folder (manifest.json + Parquet tables) whose scenes
are already on the protocol's time base (25 fps by default; no resampling here).

Algorithm, per scene and per window start s = 0, stride, 2*stride, ... with s + W <= n_frames
(W = T_in + T_out):
  * pedestrians and vehicles present at every frame of the window, in file order (order of
    their first row in the table);
  * cKDTree over each pedestrian's mean 3D root (pelvis) position over the window;
  * for N_p = 1 .. min(max_peds, #peds): for each pedestrian i, its N_p nearest (itself
    included; if exact ties push i out of the k nearest, the farthest is replaced by i);
    group = sorted tuple of member indices, deduplicated;
  * R = min over frames of the max over member pairs of the 3D root distance (0 for one
    pedestrian); the group is kept if R < group_radius;
  * for each present vehicle, d = mean over frames of the distance from its 3D box center to
    the nearest group member's root; at threshold th, selected = #{d <= th}, and the group
    counts for (N_p, K) for every K = 0 .. min(max_vehicles, selected).

Usage: segment_peer.py DIR [--json] [options]; see --help.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
from scipy.spatial import cKDTree

ROOT_COLS = ["pelvis_x", "pelvis_y", "pelvis_z"]
CENTER_COLS = ["center_x", "center_y", "center_z"]


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------


def load_manifest(folder):
    with open(os.path.join(folder, "manifest.json")) as f:
        return json.load(f)


def shard_of(manifest, scene):
    """The shard entry of a scene: `shard` is an index into `shards` (or, leniently, a name)."""
    shard = scene.get("shard", 0)
    shards = manifest["shards"]
    if isinstance(shard, int):
        return shards[shard]
    for s in shards:  # a string: match a shard by any of its file paths or its "id"/"name"
        if shard in (s.get("id"), s.get("name")) or shard in s.values():
            return s
    raise KeyError(f"scene {scene['id']!r}: unknown shard {shard!r}")


class ShardReader:
    """Reads one scene's rows from one table of a shard.

    The native writer puts one row group per scene in each of a shard's files (an empty one
    for a scene without rows in that table), so row group `row_group` is read directly. If
    the file's row groups do not line up with the manifest (another writer), or the row group
    holds other scenes' rows, the scene's rows are read with a filter on `scene_id`."""

    def __init__(self, path, n_scenes_in_shard):
        self.path = path
        self.file = pq.ParquetFile(path)
        self.aligned = self.file.num_row_groups == n_scenes_in_shard

    def read(self, scene_id, row_group, columns):
        if self.aligned and row_group is not None and 0 <= row_group < self.file.num_row_groups:
            t = self.file.read_row_group(row_group, columns=columns)
            ids = t.column("scene_id").cast(pa.string())
            if len(t) == 0 or pc.all(pc.equal(ids, scene_id)).as_py():
                return t
        return pq.read_table(self.path, columns=columns, filters=[("scene_id", "=", scene_id)])


def timestamps(table):
    """timestamp_us as int64 microseconds (an Arrow timestamp column is accepted too)."""
    col = table.column("timestamp_us")
    if pa.types.is_timestamp(col.type):
        col = col.cast(pa.timestamp("us")).cast(pa.int64())
    return col.to_numpy().astype(np.int64)


def dense_tracks(table, value_cols, frame_ts):
    """Rows (scene_id, timestamp_us, agent_id, values...) -> (ids, values[A, F, C], present[A, F]).

    Agents are numbered in the order of their first row in the table (file order)."""
    n_frames = len(frame_ts)
    if table is None or len(table) == 0 or n_frames == 0:
        return [], np.zeros((0, n_frames, len(value_cols))), np.zeros((0, n_frames), bool)
    enc = table.column("agent_id").cast(pa.string()).combine_chunks().dictionary_encode()
    ids = enc.dictionary.to_pylist()  # dictionary order = order of first appearance
    agent = enc.indices.to_numpy(zero_copy_only=False).astype(np.int64)
    ts = timestamps(table)
    frame = np.searchsorted(frame_ts, ts)
    frame = np.minimum(frame, n_frames - 1)
    ok = frame_ts[frame] == ts
    if not ok.all():
        bad = int((~ok).sum())
        print(f"warning: {bad} rows with a timestamp outside the scene's time base, skipped",
              file=sys.stderr)
    vals = np.column_stack([table.column(c).to_numpy().astype(np.float64) for c in value_cols])
    values = np.full((len(ids), n_frames, len(value_cols)), np.nan)
    present = np.zeros((len(ids), n_frames), bool)
    values[agent[ok], frame[ok]] = vals[ok]
    present[agent[ok], frame[ok]] = True
    return ids, values, present


def read_scene(folder, manifest, scene, readers):
    """One scene as dense arrays: roots[P, F, 3], ped_present[P, F], centers[V, F, 3], veh_present."""
    shard_index = scene.get("shard", 0)
    shard = shard_of(manifest, scene)
    rg = scene.get("row_group")
    sid = scene["id"]

    def read(kind, columns):
        if not shard.get(kind):  # a shard may lack a table (ShardFiles fields are optional)
            return None
        path = os.path.join(folder, shard[kind])
        if path not in readers:
            n = sum(1 for sc in manifest["scenes"] if sc.get("shard", 0) == shard_index)
            readers[path] = ShardReader(path, n)
        return readers[path].read(sid, rg, columns)

    key = ["scene_id", "timestamp_us", "agent_id"]
    peds = read("pedestrians", key + ROOT_COLS)
    vehs = read("vehicles", key + CENTER_COLS)
    frames = read("frames", ["scene_id", "timestamp_us"])
    if frames is not None:
        frame_ts = np.sort(timestamps(frames))
    else:  # no frames table: the time base is every timestamp where some agent is present
        frame_ts = np.unique(np.concatenate(
            [timestamps(t) for t in (peds, vehs) if t is not None] + [np.zeros(0, np.int64)]))
    _, roots, ped_present = dense_tracks(peds, ROOT_COLS, frame_ts)
    _, centers, veh_present = dense_tracks(vehs, CENTER_COLS, frame_ts)
    return roots, ped_present, centers, veh_present


# --------------------------------------------------------------------------------------------
# Segmentation
# --------------------------------------------------------------------------------------------


def neighbour_groups(tree, means, n_p):
    """Deduplicated groups of each pedestrian and its n_p - 1 nearest (sorted index tuples)."""
    _, idx = tree.query(means, k=list(range(1, n_p + 1)))  # always [n, n_p], nearest first
    groups = set()
    for i in range(len(means)):
        members = list(idx[i])
        if i not in members:  # exact ties put another pedestrian in i's place
            members[-1] = i
        groups.add(tuple(sorted(int(j) for j in members)))
    return groups


def group_radius(roots_w):
    """R = min over t of max over pairs of ||r_i(t) - r_j(t)||; roots_w is [m, W, 3]."""
    m = roots_w.shape[0]
    if m < 2:
        return 0.0
    diff = roots_w[:, None, :, :] - roots_w[None, :, :, :]  # [m, m, W, 3]
    dist = np.sqrt((diff ** 2).sum(axis=-1))  # [m, m, W]
    return float(dist.reshape(m * m, -1).max(axis=0).min())


def vehicle_distances(roots_w, centers_w):
    """d_v = mean over t of min over members of ||r_j(t) - c_v(t)||; [m, W, 3], [V, W, 3] -> [V]."""
    if centers_w.shape[0] == 0:
        return np.zeros(0)
    diff = roots_w[:, None, :, :] - centers_w[None, :, :, :]  # [m, V, W, 3]
    dist = np.sqrt((diff ** 2).sum(axis=-1))  # [m, V, W]
    return dist.min(axis=0).mean(axis=1)


def segment_scene(roots, ped_present, centers, veh_present, args, thresholds, counts, stats):
    w = args.t_in + args.t_out
    n_frames = roots.shape[1]
    for s in range(0, n_frames - w + 1, args.stride):
        stats["windows"] += 1
        peds = np.flatnonzero(ped_present[:, s:s + w].all(axis=1))
        if len(peds) == 0:
            continue
        vehs = np.flatnonzero(veh_present[:, s:s + w].all(axis=1))
        r = roots[peds, s:s + w]  # [P, W, 3]
        c = centers[vehs, s:s + w]  # [V, W, 3]
        means = r.mean(axis=1)
        tree = cKDTree(means)
        for n_p in range(1, min(args.max_peds, len(peds)) + 1):
            for g in neighbour_groups(tree, means, n_p):
                rg = r[list(g)]
                if group_radius(rg) >= args.group_radius:
                    continue
                d = vehicle_distances(rg, c)
                selected = (d[None, :] <= thresholds[:, None]).sum(axis=1)  # per threshold
                for ti, n_sel in enumerate(selected):
                    # the group is a sample of (n_p, K) for every K = 0 .. min(max_vehicles, n_sel)
                    counts[ti, n_p - 1, :min(args.max_vehicles, int(n_sel)) + 1] += 1


def run(args):
    t0 = time.perf_counter()
    manifest = load_manifest(args.dir)
    thresholds = np.array(sorted(set([args.vehicle_radius] + list(args.thresholds))))
    counts = np.zeros((len(thresholds), args.max_peds, args.max_vehicles + 1), np.int64)
    stats = {"windows": 0}
    readers = {}
    read_s = 0.0
    scenes = manifest["scenes"]
    for scene in scenes:
        t = time.perf_counter()
        arrays = read_scene(args.dir, manifest, scene, readers)
        read_s += time.perf_counter() - t
        segment_scene(*arrays, args, thresholds, counts, stats)
    wall = time.perf_counter() - t0
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux
    return {
        "counts": {fmt_th(th): {f"{n_p},{k}": int(counts[ti, n_p - 1, k])
                                for n_p in range(1, args.max_peds + 1)
                                for k in range(args.max_vehicles + 1)}
                   for ti, th in enumerate(thresholds)},
        "wall_s": wall,
        "read_s": read_s,
        "peak_rss_mb": peak_mb,
        "scenes": len(scenes),
        "windows": stats["windows"],
        "params": {
            "t_in": args.t_in, "t_out": args.t_out, "stride": args.stride,
            "group_radius": args.group_radius, "vehicle_radius": args.vehicle_radius,
            "max_peds": args.max_peds, "max_vehicles": args.max_vehicles,
            "thresholds": [float(t) for t in thresholds],
        },
    }


def fmt_th(th):
    return f"{th:g}"


def print_table(result):
    p = result["params"]
    print(f"{result['scenes']} scenes, {result['windows']} windows "
          f"(T_in {p['t_in']}, T_out {p['t_out']}, stride {p['stride']}), "
          f"group radius {p['group_radius']:g} m")
    main_th = fmt_th(p["vehicle_radius"])
    order = [main_th] + [fmt_th(t) for t in p["thresholds"] if fmt_th(t) != main_th]
    for th in order:
        c = result["counts"][th]
        print(f"\nsamples per condition, vehicles within {th} m"
              + (" (Table 1)" if th == main_th else ""))
        print("K \\ N_p " + "".join(f"{n:>9}" for n in range(1, p["max_peds"] + 1)))
        for k in range(0, p["max_vehicles"] + 1):
            print(f"{k:>7} " + "".join(f"{c[f'{n},{k}']:>9}" for n in range(1, p["max_peds"] + 1)))
    print(f"\nwall {result['wall_s']:.3f} s (reading {result['read_s']:.3f} s), "
          f"peak RSS {result['peak_rss_mb']:.1f} MB")


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("dir", help="scene set folder (manifest.json + Parquet tables)")
    ap.add_argument("--t-in", type=int, default=50, help="observed frames")
    ap.add_argument("--t-out", type=int, default=25, help="predicted frames")
    ap.add_argument("--stride", type=int, default=None, help="window stride (default T_in+T_out)")
    ap.add_argument("--group-radius", type=float, default=18.0, help="keep a group if R < this (m)")
    ap.add_argument("--vehicle-radius", type=float, default=15.0,
                    help="vehicle selection threshold th for Table 1 (m)")
    ap.add_argument("--max-peds", type=int, default=4, help="largest N_p")
    ap.add_argument("--max-vehicles", type=int, default=4, help="largest K")
    ap.add_argument("--thresholds", type=lambda s: [float(x) for x in s.split(",") if x],
                    default=[5.0, 10.0, 15.0, 20.0, 25.0, 30.0],
                    help="comma-separated thresholds for Figure 3 (m)")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    args = ap.parse_args(argv)
    if args.stride is None:
        args.stride = args.t_in + args.t_out
    if args.stride < 1 or args.t_in < 1 or args.t_out < 0 or args.max_peds < 1 or args.max_vehicles < 0:
        ap.error("stride, t_in, max_peds must be >= 1; t_out, max_vehicles >= 0")
    return args


def main(argv=None):
    args = parse_args(argv)
    result = run(args)
    if args.json:
        json.dump(result, sys.stdout, indent=1)
        print()
    else:
        print_table(result)


if __name__ == "__main__":
    main()

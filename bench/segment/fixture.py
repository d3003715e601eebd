"""A small writer of vehpose scene sets (manifest.json + Parquet tables) for the peer's tests.

It follows the native layout: one shard, one row group per scene in each table (an empty one for
a scene without rows in a table; optionally none, so that the row groups do not line up).
"""

from __future__ import annotations

import json
import os

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

JOINT_NAMES = [
    "pelvis", "left_hip", "left_knee", "left_ankle", "right_hip", "right_knee", "right_ankle",
    "neck", "head_top", "left_shoulder", "left_elbow", "left_wrist", "right_shoulder",
    "right_elbow", "right_wrist",
]
JOINT_COLS = [f"{j}_{a}" for j in JOINT_NAMES for a in "xyz"]
# Fixed offsets of every joint from the pelvis (a rough standing pose), metres.
OFFSETS = np.array([
    [0, 0, 0], [0, 0.1, -0.05], [0, 0.1, -0.45], [0, 0.1, -0.85], [0, -0.1, -0.05],
    [0, -0.1, -0.45], [0, -0.1, -0.85], [0, 0, 0.5], [0, 0, 0.8], [0, 0.2, 0.45],
    [0, 0.3, 0.2], [0, 0.3, -0.05], [0, -0.2, 0.45], [0, -0.3, 0.2], [0, -0.3, -0.05],
], dtype=np.float64)

PED_SCHEMA = pa.schema(
    [("scene_id", pa.string()), ("timestamp_us", pa.int64()), ("agent_id", pa.string())]
    + [(c, pa.float64()) for c in JOINT_COLS])
VEH_SCHEMA = pa.schema(
    [("scene_id", pa.string()), ("timestamp_us", pa.int64()), ("agent_id", pa.string()),
     ("category", pa.string())]
    + [(c, pa.float64()) for c in
       ["center_x", "center_y", "center_z", "length", "width", "height", "heading"]])
FRAME_SCHEMA = pa.schema([("scene_id", pa.string()), ("timestamp_us", pa.int64())])


def track(n_frames, positions):
    """A track [F, 3] from {frame: (x, y, z)} (absent frames NaN); or pass `frames, xyz`."""
    out = np.full((n_frames, 3), np.nan)
    for f, p in positions.items():
        out[f] = p
    return out


def static(n_frames, xyz, frames=None):
    """A track at a fixed position over `frames` (default: all)."""
    frames = range(n_frames) if frames is None else frames
    return track(n_frames, {f: xyz for f in frames})


def write_set(folder, scenes, fps=25.0, empty_row_groups=True):
    """scenes: list of dicts {id, n_frames, peds: [(agent_id, roots[F,3])], vehs: [(id, centers[F,3])]}.

    Rows are ordered by track, then time (as vehpose's writer does). With `empty_row_groups`
    (the native format), a scene without rows in a table gets an empty row group there;
    without, it gets none and the row groups no longer line up with the manifest."""
    os.makedirs(os.path.join(folder, "pedestrians"), exist_ok=True)
    os.makedirs(os.path.join(folder, "vehicles"), exist_ok=True)
    os.makedirs(os.path.join(folder, "frames"), exist_ok=True)
    name = "part-00000.parquet"
    pw = pq.ParquetWriter(os.path.join(folder, "pedestrians", name), PED_SCHEMA)
    vw = pq.ParquetWriter(os.path.join(folder, "vehicles", name), VEH_SCHEMA)
    fw = pq.ParquetWriter(os.path.join(folder, "frames", name), FRAME_SCHEMA)
    manifest_scenes = []
    dt_us = int(round(1e6 / fps))
    for rg, sc in enumerate(scenes):
        n = sc["n_frames"]
        ts = np.arange(n, dtype=np.int64) * dt_us + 1_000_000_000
        ped_rows = {c: [] for c in PED_SCHEMA.names}
        veh_rows = {c: [] for c in VEH_SCHEMA.names}
        for aid, roots in sc.get("peds", []):
            for f in range(n):
                if np.isnan(roots[f]).any():
                    continue
                joints = roots[f][None, :] + OFFSETS
                ped_rows["scene_id"].append(sc["id"])
                ped_rows["timestamp_us"].append(int(ts[f]))
                ped_rows["agent_id"].append(aid)
                for c, v in zip(JOINT_COLS, joints.reshape(-1)):
                    ped_rows[c].append(float(v))
        for aid, centers in sc.get("vehs", []):
            for f in range(n):
                if np.isnan(centers[f]).any():
                    continue
                veh_rows["scene_id"].append(sc["id"])
                veh_rows["timestamp_us"].append(int(ts[f]))
                veh_rows["agent_id"].append(aid)
                veh_rows["category"].append("car")
                x, y, z = centers[f]
                for c, v in zip(["center_x", "center_y", "center_z", "length", "width",
                                 "height", "heading"], [x, y, z, 4.5, 1.8, 1.5, 0.0]):
                    veh_rows[c].append(float(v))
        for w, rows, schema in ((pw, ped_rows, PED_SCHEMA), (vw, veh_rows, VEH_SCHEMA)):
            if rows["scene_id"] or empty_row_groups:
                w.write_table(pa.table(rows, schema=schema), row_group_size=1 << 30)
        fw.write_table(pa.table({"scene_id": [sc["id"]] * n, "timestamp_us": ts},
                                schema=FRAME_SCHEMA), row_group_size=1 << 30)
        manifest_scenes.append({
            "id": sc["id"], "shard": 0, "row_group": rg, "frames": n,
            "source": "fixture", "split": "train",
            "pedestrians": len(sc.get("peds", [])), "vehicles": len(sc.get("vehs", [])),
        })
    pw.close()
    vw.close()
    fw.close()
    manifest = {
        "format": "vehpose-scenes", "version": 1, "fps": fps,
        "scenes": manifest_scenes,
        "shards": [{"pedestrians": f"pedestrians/{name}", "vehicles": f"vehicles/{name}",
                    "frames": f"frames/{name}"}],
    }
    with open(os.path.join(folder, "manifest.json"), "w") as f:
        json.dump(manifest, f, indent=1)
    return manifest

"""Reads a vehpose sample folder (written by `vehpose segment`) with numpy alone.

An independent reader of the format documented in `crates/vehpose-data/src/samples.rs`:
the window store of a split (memory-mapped safetensors shards of poses and boxes relative
to each window's origin) and the references of one condition into it. Samples come out
normalised exactly as vehpose builds them (translated by the stored offset), with the box
corners computed in the Waymo order (SPEC §1).
"""

import json
import os
import struct

import numpy as np

_DTYPES = {"F32": np.float32, "F64": np.float64, "U32": np.uint32}


def read_safetensors(path):
    """All tensors of a safetensors file, as numpy arrays (absent empty tensors are absent)."""
    with open(path, "rb") as f:
        raw = f.read()
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8 : 8 + n])
    base = 8 + n
    out = {}
    for name, meta in header.items():
        if name == "__metadata__":
            continue
        a, b = meta["data_offsets"]
        arr = np.frombuffer(raw[base + a : base + b], dtype=_DTYPES[meta["dtype"]])
        out[name] = arr.reshape(meta["shape"])
    return out


def box_corners(boxes):
    """`[..., 7]` boxes (center xyz, length, width, height, heading) → `[..., 8, 3]` corners:
    bottom face first, then top, each counter-clockwise from the front-left corner."""
    c = boxes[..., 0:3].astype(np.float64)
    l, w, h, yaw = (boxes[..., i].astype(np.float64) for i in range(3, 7))
    sx = np.array([1, -1, -1, 1, 1, -1, -1, 1], dtype=np.float64) * 0.5
    sy = np.array([1, 1, -1, -1, 1, 1, -1, -1], dtype=np.float64) * 0.5
    sz = np.array([-1, -1, -1, -1, 1, 1, 1, 1], dtype=np.float64) * 0.5
    lx = l[..., None] * sx
    ly = w[..., None] * sy
    lz = h[..., None] * sz
    cs, sn = np.cos(yaw)[..., None], np.sin(yaw)[..., None]
    x = cs * lx - sn * ly + c[..., 0:1]
    y = sn * lx + cs * ly + c[..., 1:2]
    z = lz + c[..., 2:3]
    return np.stack([x, y, z], axis=-1)


class SampleSet:
    """Samples of one condition `(np, k)` and split, normalised as vehpose builds them.

    Attributes after construction: `poses` `[n, N_p, T, 15, 3]` and `corners`
    `[n, K, T, 8, 3]` (float64), `boxes` `[n, K, T, 7]`, `keys` (scene, start, agent ids).
    """

    def __init__(self, root, np_, k, split):
        cdir = os.path.join(root, f"np{np_}_k{k}", split)
        with open(os.path.join(cdir, "index.json")) as f:
            self.index = json.load(f)
        refs = read_safetensors(os.path.join(cdir, self.index["file"]))
        store = os.path.join(root, self.index["windows"])
        with open(os.path.join(store, "index.json")) as f:
            windex = json.load(f)
        t = windex["frames"]
        n = self.index["count"]
        self.frames = t
        poses_rows, boxes_rows, origins, pfirst, vfirst, keys = [], [], [], [], [], []
        prow, vrow = 0, 0
        for shard in windex["shards"]:
            st = read_safetensors(os.path.join(store, shard["file"]))
            poses_rows.append(st.get("poses", np.zeros((0, t, 15, 3), np.float32)))
            boxes_rows.append(st.get("boxes", np.zeros((0, t, 7), np.float32)))
            origins.append(st["origin"])
            pfirst.append(st["pedestrian_first"][:-1].astype(np.int64) + prow)
            vfirst.append(st["vehicle_first"][:-1].astype(np.int64) + vrow)
            prow += shard["pedestrian_rows"]
            vrow += shard["vehicle_rows"]
            with open(os.path.join(store, shard["keys"])) as f:
                keys.extend(json.load(f))
        poses_rows = np.concatenate(poses_rows)
        boxes_rows = np.concatenate(boxes_rows)
        origins = np.concatenate(origins)
        pfirst = np.concatenate(pfirst)
        vfirst = np.concatenate(vfirst)
        win = refs["window"].astype(np.int64) if n else np.zeros(0, np.int64)
        peds = refs.get("pedestrians", np.zeros((n, np_), np.uint32)).astype(np.int64)
        vehs = refs.get("vehicles", np.zeros((n, k), np.uint32)).astype(np.int64)
        offset = refs.get("offset", np.zeros((n, 3)))
        delta = origins[win] - offset  # [n, 3]
        self.poses = (
            poses_rows[pfirst[win][:, None] + peds].astype(np.float64)
            + delta[:, None, None, None, :]
        )
        boxes = boxes_rows[vfirst[win][:, None] + vehs].astype(np.float64)  # [n, K, T, 7]
        boxes[..., 0:3] += delta[:, None, None, :]
        self.boxes = boxes
        self.corners = box_corners(boxes)
        self.offset = offset
        self.keys = [
            {
                "scene": keys[w]["scene"],
                "start": keys[w]["start"],
                "pedestrians": [keys[w]["pedestrians"][p] for p in peds[i]],
                "vehicles": [keys[w]["vehicles"][v] for v in vehs[i]],
            }
            for i, w in enumerate(win)
        ]
        self.protocol = self.index["protocol"]

    def __len__(self):
        return len(self.poses)

"""A non-neural peer of vehpose's forecasting networks: gradient-boosted trees (LightGBM)
predicting the pelvis's position at each horizon as a residual over constant velocity, in
the pedestrian's own frame, from hand-made features of its own history and (optionally) of
the vehicles of the sample.

It answers two questions on the same samples and split the networks use:
- how much of the pedestrian's next second is predictable from its own past (features
  `own`), and how much more the vehicles add (features `own+vehicles`);
- whether vehpose's networks use their inputs at least as well as a simple learner with
  good features: the pedestrian-only network should beat `own`, the vehicle-conditioned one
  `own+vehicles`.

The pedestrian frame: origin at the pedestrian's pelvis at the last observed frame, x axis
its facing direction then (the horizontal normal of the hip and shoulder lines, pointing
forward), z up. Everything (velocities, vehicle positions and headings) is expressed in it,
so the trees need not learn rotation invariance. Targets are the pelvis residuals (x, y in
that frame, and z) over constant velocity (the last observed displacement carried on) at each
horizon frame, and the vertical residual. One regressor per (horizon, axis), early
stopping on the validation split, scored on the test split.

Usage:
    peer.py SAMPLES [--condition 1,2] [--json OUT.json] [--seed 0]
"""

import argparse
import json
import sys
import time

import numpy as np

from samples import SampleSet

# Joints of the MRT order (SPEC §1).
PELVIS, LHIP, RHIP, LSHO, RSHO = 0, 1, 4, 9, 12


def facing(pose):
    """`[..., 15, 3]` → unit horizontal facing vectors `[..., 2]`: (left − right) × z of
    the hips and shoulders, averaged."""
    across = (pose[..., LHIP, :2] - pose[..., RHIP, :2]) + (
        pose[..., LSHO, :2] - pose[..., RSHO, :2]
    )
    fwd = np.stack([across[..., 1], -across[..., 0]], axis=-1)
    n = np.linalg.norm(fwd, axis=-1, keepdims=True)
    return fwd / np.maximum(n, 1e-9)


def to_frame(v, fwd):
    """Horizontal vectors `[n, ..., 2]` into the frame whose x axis is `fwd` `[n, 2]`."""
    shape = (len(fwd),) + (1,) * (v.ndim - 2)
    c, s = fwd[:, 0].reshape(shape), fwd[:, 1].reshape(shape)
    x, y = v[..., 0], v[..., 1]
    return np.stack([c * x + s * y, -s * x + c * y], axis=-1)


def own_features(obs, fps):
    """Features of each sample's first pedestrian's own history `[n, T_in, 15, 3]`."""
    pel = obs[:, :, PELVIS, :]
    fwd = facing(obs[:, -1])
    t_in = obs.shape[1]
    feats, names = [], []

    def add(name, v):
        feats.append(v)
        names.append(name)

    for lag in (1, 2, 3, 5, 10, t_in - 1):
        if lag >= t_in:
            continue
        v = (pel[:, -1, :2] - pel[:, -1 - lag, :2]) * fps / lag
        vf = to_frame(v[:, None, :], fwd)[:, 0]
        add(f"vx_{lag}", vf[:, 0])
        add(f"vy_{lag}", vf[:, 1])
        add(f"speed_{lag}", np.linalg.norm(v, axis=1))
        add(f"vz_{lag}", (pel[:, -1, 2] - pel[:, -1 - lag, 2]) * fps / lag)
    step = np.linalg.norm(np.diff(pel[:, :, :2], axis=1), axis=2) * fps  # [n, T-1]
    add("speed_mean", step.mean(1))
    add("speed_max", step.max(1))
    add("speed_min", step.min(1))
    add("speed_std", step.std(1))
    # Acceleration along and across the facing over the last 0.5 s.
    h = max(2, int(round(0.5 * fps)))
    v_now = (pel[:, -1, :2] - pel[:, -2, :2]) * fps
    v_then = (pel[:, -h, :2] - pel[:, -h - 1, :2]) * fps
    a = to_frame(((v_now - v_then) / (h - 1) * fps)[:, None, :], fwd)[:, 0]
    add("ax", a[:, 0])
    add("ay", a[:, 1])
    # Frames since the pedestrian last moved faster than 0.3 m/s (standing time).
    moving = step > 0.3
    last_moving = np.where(moving.any(1), t_in - 2 - np.argmax(moving[:, ::-1], axis=1), -1)
    add("frames_still", (t_in - 2 - last_moving).astype(np.float64))
    # Facing change over the window and facing of the first frame in today's frame.
    f0 = to_frame(facing(obs[:, 0])[:, None, :], fwd)[:, 0]
    add("facing0_x", f0[:, 0])
    add("facing0_y", f0[:, 1])
    # Where the pelvis was 1 s and 2 s ago.
    for lag in (int(round(fps)), t_in - 1):
        p = to_frame((pel[:, -1 - lag, :2] - pel[:, -1, :2])[:, None, :], fwd)[:, 0]
        add(f"past_x_{lag}", p[:, 0])
        add(f"past_y_{lag}", p[:, 1])
    add("pelvis_height", pel[:, -1, 2] - obs[:, -1, [3, 6], 2].min(1))
    # Body: head and wrists relative to the pelvis, in the pedestrian frame.
    for j, name in ((8, "head"), (11, "lwrist"), (14, "rwrist"), (3, "lankle"), (6, "rankle")):
        r = to_frame((obs[:, -1, j, :2] - pel[:, -1, :2])[:, None, :], fwd)[:, 0]
        add(f"{name}_x", r[:, 0])
        add(f"{name}_y", r[:, 1])
    return np.stack(feats, axis=1), names, fwd


def vehicle_features(obs, corners, fwd, fps):
    """Features of every vehicle (nearest first, as the sample orders them) relative to the
    first pedestrian, in its frame."""
    n, k = corners.shape[:2]
    pel = obs[:, -1, PELVIS, :2]
    pel_v = (obs[:, -1, PELVIS, :2] - obs[:, -2, PELVIS, :2]) * fps
    feats, names = [], []

    def add(name, v):
        feats.append(v)
        names.append(name)

    for i in range(k):
        c = corners[:, i]  # [n, T, 8, 3]
        center = c[:, :, :, :2].mean(2)  # [n, T, 2]
        front = (c[:, :, 0, :2] + c[:, :, 3, :2] + c[:, :, 4, :2] + c[:, :, 7, :2]) / 4
        heading = front - center
        heading /= np.maximum(np.linalg.norm(heading, axis=-1, keepdims=True), 1e-9)
        rel = to_frame((center[:, -1] - pel)[:, None, :], fwd)[:, 0]
        v = (center[:, -1] - center[:, -2]) * fps
        h = max(2, int(round(fps)))
        v_then = (center[:, -h] - center[:, -h - 1]) * fps
        vf = to_frame(v[:, None, :], fwd)[:, 0]
        hf = to_frame(heading[:, -1][:, None, :], fwd)[:, 0]
        speed = np.linalg.norm(v, axis=1)
        add(f"v{i}_x", rel[:, 0])
        add(f"v{i}_y", rel[:, 1])
        add(f"v{i}_dist", np.linalg.norm(rel, axis=1))
        add(f"v{i}_vx", vf[:, 0])
        add(f"v{i}_vy", vf[:, 1])
        add(f"v{i}_speed", speed)
        add(f"v{i}_dspeed", speed - np.linalg.norm(v_then, axis=1))
        add(f"v{i}_hx", hf[:, 0])
        add(f"v{i}_hy", hf[:, 1])
        # Along-track and lateral offset of the pedestrian from the vehicle.
        hd = heading[:, -1]
        d = pel - center[:, -1]
        add(f"v{i}_along", (d * hd).sum(1))
        add(f"v{i}_lateral", d[:, 0] * -hd[:, 1] + d[:, 1] * hd[:, 0])
        # Closest approach of the two at constant velocity, within the next 3 s.
        dv = v - pel_v
        dp = center[:, -1] - pel
        tca = np.clip(-(dp * dv).sum(1) / np.maximum((dv * dv).sum(1), 1e-9), 0.0, 3.0)
        add(f"v{i}_tca", tca)
        add(f"v{i}_dca", np.linalg.norm(dp + dv * tca[:, None], axis=1))
        # Distance to the box footprint (its bottom face) now.
        add(f"v{i}_gap", footprint_distance(c[:, -1, :4, :2], pel))
        add(f"v{i}_length", np.linalg.norm(c[:, -1, 0, :2] - c[:, -1, 1, :2], axis=1))
    return np.stack(feats, axis=1), names


def footprint_distance(quad, p):
    """Horizontal distance from points `p` `[n, 2]` to rectangles `quad` `[n, 4, 2]` (0
    inside)."""
    center = quad.mean(1)
    ex = (quad[:, 0] - quad[:, 1]) / 2  # along the length
    ey = (quad[:, 0] - quad[:, 3]) / 2  # along the width
    lx, ly = np.linalg.norm(ex, axis=1), np.linalg.norm(ey, axis=1)
    d = p - center
    u = np.abs((d * ex).sum(1) / np.maximum(lx, 1e-9)) - lx
    w = np.abs((d * ey).sum(1) / np.maximum(ly, 1e-9)) - ly
    return np.hypot(np.maximum(u, 0), np.maximum(w, 0))


def constant_velocity(obs, t_out):
    """`[n, T_in, 15, 3]` → pelvis positions `[n, T_out, 3]` carrying the last displacement."""
    last = obs[:, -1, PELVIS]
    d = obs[:, -1, PELVIS] - obs[:, -2, PELVIS]
    steps = np.arange(1, t_out + 1)[None, :, None]
    return last[:, None, :] + d[:, None, :] * steps


def split_data(ds, t_in, t_out, fps, with_vehicles):
    obs = ds.poses[:, 0, :t_in]
    fut = ds.poses[:, 0, t_in:, PELVIS]
    x, names, fwd = own_features(obs, fps)
    if with_vehicles and ds.corners.shape[1] > 0:
        xv, nv = vehicle_features(obs, ds.corners[:, :, :t_in], fwd, fps)
        x = np.concatenate([x, xv], axis=1)
        names = names + nv
    cv = constant_velocity(obs, t_out)
    d = fut - cv
    resid = np.concatenate([to_frame(d[:, :, :2], fwd), d[:, :, 2:]], axis=-1)  # [n, T_out, 3]
    return x, names, fwd, cv, resid, fut


def speed_change(ds, t_in, t_out, fps):
    """|mean horizontal pelvis speed over the last 0.5 s of the forecast − over the last
    0.5 s observed| (m/s), the largest over the sample's pedestrians — the definition of
    vehpose's `speed-change` subset."""
    n = max(2, int(round(0.5 * fps)))
    pel = ds.poses[:, :, :, PELVIS, :2]

    def speed(track):
        return np.linalg.norm(track[:, :, -1] - track[:, :, -n], axis=-1) * fps / (n - 1)

    return np.abs(speed(pel[:, :, t_in:]) - speed(pel[:, :, :t_in])).max(1)


def near_vehicle(ds, t_in, radius=5.0):
    """Whether any vehicle's footprint is within `radius` m of any pedestrian's pelvis at the
    last observed frame — the definition of vehpose's `near-vehicle` subset."""
    n, k = ds.corners.shape[:2]
    near = np.zeros(n, bool)
    for i in range(k):
        for p in range(ds.poses.shape[1]):
            d = footprint_distance(ds.corners[:, i, t_in - 1, :4, :2], ds.poses[:, p, t_in - 1, PELVIS, :2])
            near |= d <= radius
    return near


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("samples")
    ap.add_argument("--condition", default="1,2")
    ap.add_argument("--json")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument(
        "--objective",
        default="regression",
        choices=["regression", "l1", "huber"],
        help="LightGBM's loss: regression (squared error, the conditional mean), l1 (the "
        "conditional median, like the networks' MPJPE), huber",
    )
    args = ap.parse_args()
    import lightgbm as lgb

    np_, k = (int(x) for x in args.condition.split(","))
    if np_ != 1:
        sys.exit("the peer forecasts one pedestrian per sample: use a condition with N_p = 1")
    t0 = time.time()
    sets = {s: SampleSet(args.samples, np_, k, s) for s in ("train", "validation", "test")}
    proto = sets["test"].protocol
    t_in, t_out, fps = proto["t_in"], proto["t_out"], proto["fps"]
    horizons = proto["horizons"]
    test = sets["test"]
    subsets = {
        "all": np.ones(len(test), bool),
        "speed-change": speed_change(test, t_in, t_out, fps) >= 0.5,
        "near-vehicle": near_vehicle(test, t_in),
    }
    report = {
        "samples": {s: len(v) for s, v in sets.items()},
        "condition": [np_, k],
        "objective": args.objective,
        "horizons": horizons,
        "fps": fps,
        "subsets": {name: int(m.sum()) for name, m in subsets.items()},
        "read_s": time.time() - t0,
        "models": {},
    }
    for with_v, label in ((False, "own"), (True, "own+vehicles")):
        t1 = time.time()
        data = {s: split_data(v, t_in, t_out, fps, with_v) for s, v in sets.items()}
        xtr, names, _, _, rtr, _ = data["train"]
        xva, _, _, _, rva, _ = data["validation"]
        xte, _, fwd, cv, _, fut = data["test"]
        pred = np.zeros((len(xte), len(horizons), 3))
        for hi, h in enumerate(horizons):
            for axis in range(3):
                params = {
                    "objective": args.objective,
                    "learning_rate": 0.03,
                    "num_leaves": 31,
                    "min_data_in_leaf": 20,
                    "bagging_fraction": 0.8,
                    "bagging_freq": 1,
                    "feature_fraction": 0.8,
                    "seed": args.seed,
                    "num_threads": args.threads,
                    "verbosity": -1,
                }
                train = lgb.Dataset(xtr, rtr[:, h - 1, axis])
                valid = lgb.Dataset(xva, rva[:, h - 1, axis], reference=train)
                model = lgb.train(
                    params,
                    train,
                    num_boost_round=2000,
                    valid_sets=[valid],
                    callbacks=[lgb.early_stopping(100, verbose=False)],
                )
                pred[:, hi, axis] = model.predict(xte, num_iteration=model.best_iteration)
        # Back to the sample frame: residual rotated by the facing, added to constant velocity.
        c, s = fwd[:, 0:1], fwd[:, 1:2]
        world = np.stack([c * pred[..., 0] - s * pred[..., 1], s * pred[..., 0] + c * pred[..., 1]], -1)
        est = cv[:, [h - 1 for h in horizons], :].copy()
        est[..., :2] += world
        est[..., 2] += pred[..., 2]
        err = np.linalg.norm(est - fut[:, [h - 1 for h in horizons]], axis=-1) * 1000  # mm
        report["models"][label] = {
            "features": len(names),
            "seconds": time.time() - t1,
            "pelvis_error_mm": {
                name: [float(err[m, hi].mean()) for hi in range(len(horizons))]
                for name, m in subsets.items()
            },
            "per_sample_last_mm": err[:, -1].tolist(),
        }
    cv_err = np.linalg.norm(cv[:, [h - 1 for h in horizons]] - fut[:, [h - 1 for h in horizons]], axis=-1) * 1000
    report["models"]["constant velocity"] = {
        "features": 0,
        "seconds": 0.0,
        "pelvis_error_mm": {
            name: [float(cv_err[m, hi].mean()) for hi in range(len(horizons))]
            for name, m in subsets.items()
        },
        "per_sample_last_mm": cv_err[:, -1].tolist(),
    }
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f)
    last = f"{horizons[-1] / fps:.1f} s"
    print(
        f"pelvis error at {last} (mm), test split of {args.samples} N_p={np_} K={k}, "
        f"LightGBM objective {args.objective}"
    )
    print("| model | " + " | ".join(f"{n} ({report['subsets'][n]})" for n in subsets) + " |")
    print("| --- |" + " --- |" * len(subsets))
    for label, m in report["models"].items():
        print(f"| {label} | " + " | ".join(f"{m['pelvis_error_mm'][n][-1]:.1f}" for n in subsets) + " |")


if __name__ == "__main__":
    main()

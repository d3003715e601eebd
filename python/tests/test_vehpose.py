"""The Python package against the Rust library and the command line: scene sets round trip,
samples equal the scenes they were cut from and the CLI's export, forecasts equal
`vehpose predict`, evaluation equals `vehpose eval`, metrics equal their definitions."""

import json
import pathlib
import subprocess
import threading
import time

import numpy as np
import pytest

import vehpose
from vehpose import metrics


def same_scene(a, b):
    assert a["id"] == b["id"] and a["split"] == b["split"] and a["source"] == b["source"]
    np.testing.assert_array_equal(a["timestamps_us"], b["timestamps_us"])
    for table, values in (("pedestrians", "joints"), ("vehicles", "boxes"), ("box_tracks", "boxes")):
        assert a[table]["ids"] == b[table]["ids"], table
        np.testing.assert_array_equal(a[table][values], b[table][values])
    for table in ("vehicles", "box_tracks"):
        assert a[table]["categories"] == b[table]["categories"]


# ---------------------------------------------------------------------------------------
# Scene sets


def test_scene_set_round_trip(scenes, tmp_path):
    originals = list(scenes)
    assert len(originals) == len(scenes) == 8
    assert [s["id"] for s in originals] == scenes.ids
    first = originals[0]
    p, t = first["pedestrians"]["joints"].shape[:2]
    assert first["pedestrians"]["joints"].shape == (p, t, vehpose.JOINTS, 3)
    assert first["timestamps_us"].dtype == np.int64 and first["timestamps_us"].shape == (t,)
    assert first["vehicles"]["boxes"].shape[1:] == (t, 7)
    # Absent frames are NaN, whole poses at a time.
    absent = np.isnan(first["pedestrians"]["joints"]).all(axis=(2, 3))
    assert absent.any() and (~absent).any()
    np.testing.assert_array_equal(
        np.isnan(first["pedestrians"]["joints"]).any(axis=(2, 3)), absent
    )

    copy = vehpose.write_scenes(tmp_path / "copy", originals, scenes_per_shard=3)
    assert len(copy) == len(originals)
    for a, b in zip(originals, copy):
        same_scene(a, b)
    assert copy[-1]["id"] == originals[-1]["id"]
    with pytest.raises(IndexError):
        copy[len(copy)]


def test_a_scene_made_in_numpy_round_trips(tmp_path):
    t = 30
    joints = np.random.default_rng(0).normal(size=(2, t, 15, 3)).astype(np.float32)
    joints[1, 5:8] = np.nan  # pedestrian 1 absent for three frames
    boxes = np.zeros((1, t, 7))
    boxes[0, :, 0] = np.linspace(-10, 10, t)
    boxes[0, :, 3:6] = (4.5, 1.9, 1.6)
    scene = {
        "id": "hand-made",
        "split": "test",
        "timestamps_us": np.arange(t) * 100_000,
        "pedestrians": {"ids": ["a", "b"], "joints": joints},
        "vehicles": {"ids": ["car"], "categories": ["car"], "boxes": boxes},
    }
    back = vehpose.write_scenes(tmp_path / "hand", [scene])[0]
    assert back["split"] == "test" and back["source"] == "python"
    np.testing.assert_array_equal(back["pedestrians"]["joints"], joints.astype(np.float64))
    np.testing.assert_array_equal(back["vehicles"]["boxes"], boxes)
    assert back["box_tracks"]["ids"] == []

    # Bad scenes are refused with the scene, the track and the frame named, and no set left.
    broken = dict(scene, pedestrians={"ids": ["a", "b"], "joints": joints.copy()})
    broken["pedestrians"]["joints"][0, 3, 4, 1] = np.nan
    with pytest.raises(ValueError, match=r"scene 0 \(\"hand-made\"\) pedestrian \"a\" frame 3"):
        vehpose.write_scenes(tmp_path / "broken", [broken])
    assert not (tmp_path / "broken").exists()
    backwards = dict(scene, timestamps_us=np.arange(t)[::-1] * 100_000)
    with pytest.raises(ValueError, match="scene 0"):
        vehpose.write_scenes(tmp_path / "backwards", [backwards])
    with pytest.raises(ValueError, match=r"joints: shape \[2, 30, 15, 3\], expected \[2, 31, 15, 3\]"):
        vehpose.write_scenes(tmp_path / "short", [dict(scene, timestamps_us=np.arange(t + 1))])


def test_import_mrt_arrays_and_name_the_bad_record(tmp_path):
    rng = np.random.default_rng(2)
    arrays = rng.normal(size=(2, 3, 40, 45))  # scenes, persons, frames, 15 joints × xyz (y up)
    arrays[1, 2, 10:] = 0.0  # person 2 of scene 1 leaves: zero padding is "absent"
    np.save(tmp_path / "mupots.npy", arrays)
    imported = vehpose.import_mrt([tmp_path / "mupots.npy"], tmp_path / "scenes", fps=25.0)
    assert imported.ids == ["mupots-00000", "mupots-00001"]
    scene = imported[1]
    assert scene["pedestrians"]["ids"] == ["p0", "p1", "p2"]
    joints = scene["pedestrians"]["joints"]
    assert np.isnan(joints[2, 10:]).all() and not np.isnan(joints[2, :10]).any()
    # y up → z up: (x, y, z) → (x, -z, y), SPEC §2.
    np.testing.assert_allclose(joints[0, 0, 0], arrays[1, 0, 0, [0, 2, 1]] * [1, -1, 1])
    np.testing.assert_array_equal(np.diff(scene["timestamps_us"]), 40_000)
    arrays[0, 1, 7, 5] = np.nan
    np.save(tmp_path / "bad.npy", arrays)
    with pytest.raises(vehpose.VehposeError, match=r"bad\.npy.*frame 7"):
        vehpose.import_mrt([tmp_path / "bad.npy"], tmp_path / "bad-scenes", fps=25.0)
    assert not (tmp_path / "bad-scenes").exists()


def test_box_corners_follow_the_spec():
    box = np.array([10.0, 5.0, 1.0, 4.0, 2.0, 1.5, np.pi / 2])
    c = vehpose.box_corners(box)
    assert c.shape == (8, 3)
    # Front-left bottom corner: (+l/2, +w/2, -h/2) rotated by 90° about z, then moved.
    np.testing.assert_allclose(c[0], [10.0 - 1.0, 5.0 + 2.0, 1.0 - 0.75], atol=1e-12)
    assert vehpose.box_corners(np.zeros((3, 4, 7))).shape == (3, 4, 8, 3)
    with pytest.raises(ValueError, match=r"expected \[\.\.\., 7\]"):
        vehpose.box_corners(np.zeros((3, 6)))


# ---------------------------------------------------------------------------------------
# Sample sets


def test_samples_are_the_scenes_they_were_cut_from(scenes, samples_dir):
    ss = vehpose.open_samples(samples_dir, condition=(1, 2), split="test")
    assert len(ss) > 0 and ss.condition == (1, 2) and ss.split == "test"
    assert ss.frames == ss.t_in + ss.t_out == 75 and ss.fps == 25.0
    by_id = {s["id"]: s for s in scenes}
    for i in range(0, len(ss), max(1, len(ss) // 10)):
        s = ss[i]
        assert s["poses"].shape == (1, 75, 15, 3) and s["poses"].dtype == np.float32
        assert s["corners"].shape == (2, 75, 8, 3)
        scene = by_id[s["scene"]]
        frames = slice(s["start"], s["start"] + ss.frames)
        p = scene["pedestrians"]["ids"].index(s["pedestrians"][0])
        world = scene["pedestrians"]["joints"][p, frames]
        np.testing.assert_allclose(s["poses"][0] + s["offset"], world, atol=1e-4)
        for k, vid in enumerate(s["vehicles"]):
            v = scene["vehicles"]["ids"].index(vid)
            corners = vehpose.box_corners(scene["vehicles"]["boxes"][v, frames])
            np.testing.assert_allclose(s["corners"][k] + s["offset"], corners, atol=1e-4)


def test_synthetic_samples_carry_their_vehicle_effect(samples_dir):
    ss = vehpose.open_samples(samples_dir, condition=(1, 2), split="test")
    effects = [ss[i]["vehicle_effect"] for i in range(len(ss))]
    assert all(e.shape == (1, ss.t_out, 3) and e.dtype == np.float32 for e in effects)
    assert all(len(ss[i]["effect_causes"]) == 1 for i in range(0, len(ss), 7))
    moved = np.array([np.linalg.norm(e[0, -1]) for e in effects])
    assert np.isfinite(moved).all() and (moved > 0).any() and (moved == 0).any()


def test_batches_stack_samples_in_a_seeded_order(samples_dir):
    ss = vehpose.open_samples(samples_dir, (1, 2), "train")
    b = ss.batch([0, 2, -1])
    assert b["poses"].shape == (3, 1, 75, 15, 3) and b["offsets"].shape == (3, 3)
    np.testing.assert_array_equal(b["poses"][2], ss[len(ss) - 1]["poses"])
    seen = []
    batches = ss.batches(16, shuffle=True, seed=4, progress=lambda done, total: seen.append((done, total)))
    assert len(batches) == -(-len(ss) // 16)
    stacked = np.concatenate([x["poses"] for x in batches])
    assert stacked.shape[0] == len(ss)
    assert seen[-1] == (len(batches), len(batches))
    again = np.concatenate([x["poses"] for x in ss.batches(16, shuffle=True, seed=4)])
    np.testing.assert_array_equal(stacked, again)
    in_order = np.concatenate([x["poses"] for x in ss.batches(16)])
    assert not np.array_equal(stacked, in_order)
    assert sum(len(x["poses"]) for x in ss.batches(16, drop_last=True)) == len(ss) // 16 * 16
    # A tqdm bar where tqdm is installed (python/test.sh installs it).
    pytest.importorskip("tqdm")
    assert sum(1 for _ in ss.batches(32, progress=True)) == -(-len(ss) // 32)


def test_the_window_store_is_viewed_without_a_copy(samples_dir):
    ss = vehpose.open_samples(samples_dir, (1, 2), "test")
    store = ss.window_store()
    refs = store["sample_windows"], store["sample_pedestrians"], store["sample_offsets"]
    shards = store["shards"]
    del ss  # the views keep the set (and its memory map) alive
    ss = vehpose.open_samples(samples_dir, (1, 2), "test")
    starts = [s["first_window"] for s in shards]
    for i in range(0, len(ss), max(1, len(ss) // 10)):
        w = int(refs[0][i])
        k = int(np.searchsorted(starts, w, side="right")) - 1
        shard, local = shards[k], w - starts[k]
        row = shard["pedestrian_first"][local] + refs[1][i, 0]
        poses = shard["poses"][row] + (shard["origin"][local] - refs[2][i])
        np.testing.assert_allclose(poses, ss[i]["poses"][0], atol=1e-4)
    poses = shards[0]["poses"]
    assert poses.dtype == np.float32 and poses.shape[1:] == (75, 15, 3)
    assert not poses.flags.writeable and not poses.flags.owndata
    with pytest.raises(ValueError):
        poses[0, 0, 0, 0] = 1.0


def test_samples_equal_the_cli_export(samples_dir, cli, tmp_path):
    out = tmp_path / "export"
    done = subprocess.run(
        [cli, "export", "tbiformer", "--samples", str(samples_dir), "--condition", "1,2", "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    ss = vehpose.open_samples(samples_dir, (1, 2), "test")
    exported = np.load(out / "test_1_75_15.npy")
    assert exported.shape == (len(ss), 1, 75, 45)
    poses = ss.batch(list(range(len(ss))))["poses"].astype(np.float64)
    # Their transform (SPEC §2a): centred on the mean pelvis, lifted 0.9 m, y and z swapped.
    centred = poses - poses[:, :, :, :1].mean(axis=(1, 2), keepdims=True)
    centred[..., 2] += 0.9
    theirs = centred[..., [0, 2, 1]].reshape(len(ss), 1, 75, 45)
    np.testing.assert_allclose(exported, theirs, atol=1e-4)


# ---------------------------------------------------------------------------------------
# Runs


def world_windows(ss, indices, t_in):
    b = ss.batch(indices)
    offsets = b["offsets"][:, None, None, None, :]
    peds = b["poses"][:, :, :t_in].astype(np.float64) + offsets
    cars = b["corners"][:, :, :t_in].astype(np.float64) + offsets
    truth = b["poses"][:, :, t_in:].astype(np.float64) + offsets
    return peds, cars, truth


def test_predict_equals_the_cli(run, samples_dir, cli, tmp_path):
    assert run.variant == "full" and run.condition == (1, 2) and run.checkpoint == "best"
    ss = vehpose.open_samples(samples_dir, (1, 2), "test")
    idx = list(range(min(len(ss), 12)))
    peds, cars, _ = world_windows(ss, idx, run.t_in)
    ours = run.predict(peds, cars)
    assert ours.shape == (len(idx), 1, run.t_out, 15, 3)
    windows = tmp_path / "windows.json"
    windows.write_text(json.dumps({"windows": [
        {"pedestrians": p.tolist(), "vehicles": v.tolist()} for p, v in zip(peds, cars)
    ]}))
    out = tmp_path / "forecast.json"
    done = subprocess.run(
        [cli, "predict", "--run", str(run.path), "--input", str(windows), "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    theirs = np.array(json.loads(out.read_text())["forecasts"])
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-9)
    # The vehicles reach the forecast: moving them changes it.
    moved = run.predict(peds, cars + np.array([3.0, 0.0, 0.0]))
    assert np.abs(moved - ours).max() > 1e-6


def test_predict_scenes_cuts_windows_as_the_run_was_trained(run, scenes):
    out = run.predict_scenes(scenes.path)
    forecasts, sources = out["forecasts"], out["sources"]
    assert forecasts.shape[0] == len(sources) > 0
    assert forecasts.shape[1:] == (1, run.t_out, 15, 3)
    assert {s["scene"] for s in sources} <= set(scenes.ids)


def test_evaluate_equals_the_cli(run, samples_dir, cli):
    ss = vehpose.open_samples(samples_dir, (1, 2), "test")
    ours = run.evaluate(ss)
    assert ours["split"] == "test" and "JPE" in ours["markdown"]
    done = subprocess.run([cli, "eval", "--run", str(run.path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    theirs = json.loads((run.path / "eval-test.json").read_text())
    for key in ("evaluation", "reliance", "condition", "variant", "protocol", "checkpoint"):
        assert ours[key] == theirs[key], key
    seen = []
    quick = run.evaluate(ss, horizons=[25], reliance=False, progress=lambda d, t: seen.append((d, t)))
    assert seen[-1] == (len(ss), len(ss)) and len(seen) == -(-len(ss) // 64)
    assert quick["reliance"] is None
    assert [h["frame"] for h in quick["evaluation"]["model"]["horizons"]] == [25]


def test_predict_errors_name_the_window_and_the_shape(run, samples_dir):
    ss = vehpose.open_samples(samples_dir, (1, 2), "test")
    peds, cars, _ = world_windows(ss, [0] * 300, run.t_in)
    peds[280, 0, 3, 2, 1] = np.nan
    with pytest.raises(vehpose.VehposeError, match="window 280: holds a NaN"):
        run.predict(peds, cars)
    with pytest.raises(ValueError, match=r"pedestrians: shape \[1, 1, 49, 15, 3\]"):
        run.predict(peds[:1, :, :49], cars[:1, :, :49])
    with pytest.raises(vehpose.VehposeError, match="trained on N_p = 1, K = 2"):
        run.predict(peds[:2], cars[:2, :1])


def test_predict_releases_the_gil_and_reports_progress(run, samples_dir):
    ss = vehpose.open_samples(samples_dir, (1, 2), "test")
    peds, cars, _ = world_windows(ss, [0] * 1500, run.t_in)
    seen = []
    worker = threading.Thread(
        target=lambda: run.predict(peds, cars, progress=lambda d, t: seen.append((d, t)))
    )
    ticks = 0
    start = time.perf_counter()
    worker.start()
    while worker.is_alive():
        time.sleep(0.005)
        ticks += 1
    elapsed = time.perf_counter() - start
    assert seen[-1] == (1500, 1500) and len(seen) == 6
    # With the GIL held for the whole call this thread could not tick until it ended.
    if elapsed > 0.3:
        assert ticks > 10, (ticks, elapsed)


def test_errors_are_exceptions_with_the_cli_messages(tmp_path, run):
    with pytest.raises(vehpose.VehposeError, match=str(tmp_path / "nothing")):
        vehpose.open_scenes(tmp_path / "nothing")
    # A folder without the condition: the message names the condition and those it holds.
    with pytest.raises(vehpose.VehposeError, match=r"no test samples of condition 1,2 \(N_p=1"):
        vehpose.open_samples(tmp_path, (1, 2), "test")
    with pytest.raises(ValueError, match="is not a split"):
        vehpose.open_samples(tmp_path, (1, 2), "testing")
    with pytest.raises(ValueError, match="is not a backend"):
        vehpose.load_run(run.path, backend="metal")
    if "tch" not in vehpose.backends():
        with pytest.raises(vehpose.VehposeError, match="tch"):
            vehpose.load_run(run.path, backend="tch")
    with pytest.raises(ValueError, match="unknown field \"scene\""):
        vehpose.synth(tmp_path / "s", {"scene": 3})
    assert issubclass(vehpose.VehposeError, Exception)


# ---------------------------------------------------------------------------------------
# Metrics


def reference_errors(pred, truth, frames):
    """SPEC §6 / paper §4.1 in numpy: per sample and frame, means over persons."""
    pred = pred.astype(np.float32).astype(np.float64)
    truth = truth.astype(np.float32).astype(np.float64)
    at = np.array(frames) - 1
    p, t = pred[:, :, at], truth[:, :, at]
    jpe = np.linalg.norm(p - t, axis=-1).mean(axis=-1)
    aligned = (p - p[..., :1, :]) - (t - t[..., :1, :])
    ape = np.linalg.norm(aligned, axis=-1).mean(axis=-1)
    fde = np.linalg.norm(p[..., 0, :] - t[..., 0, :], axis=-1)
    return np.stack([jpe, ape, fde], axis=-1).mean(axis=1)  # [B, H, 3]


def test_metrics_equal_their_definition_and_the_eval_report():
    rng = np.random.default_rng(11)
    pred = rng.normal(size=(7, 3, 25, 15, 3))
    truth = pred + rng.normal(scale=0.2, size=pred.shape)
    frames = [5, 15, 25]
    want = reference_errors(pred, truth, frames)
    np.testing.assert_allclose(metrics.errors(pred, truth, frames), want, rtol=1e-6)
    np.testing.assert_allclose(metrics.jpe(pred, truth, frames), want[:, :, 0].mean(0), rtol=1e-6)
    np.testing.assert_allclose(metrics.ape(pred, truth, frames), want[:, :, 1].mean(0), rtol=1e-6)
    np.testing.assert_allclose(metrics.fde(pred, truth, frames), want[:, :, 2].mean(0), rtol=1e-6)
    report = metrics.report(pred, truth, frames, fps=25.0)
    assert report["samples"] == 7
    for h, row in zip(report["horizons"], want.mean(0)):
        assert h["seconds"] == h["frame"] / 25.0
        np.testing.assert_allclose([h["jpe"], h["ape"], h["fde"]], 1000 * row, rtol=1e-9)
    # One sample without the batch axes.
    np.testing.assert_allclose(metrics.jpe(pred[0, 0], truth[0, 0], [25]), reference_errors(pred[:1, :1], truth[:1, :1], [25])[0, :, 0], rtol=1e-6)
    with pytest.raises(ValueError, match="frame 26 is outside"):
        metrics.jpe(pred, truth, [26])
    with pytest.raises(ValueError, match="truth: shape"):
        metrics.jpe(pred, truth[:, :2], [1])
    bad = truth.copy()
    bad[0, 0, 0, 0, 0] = np.inf
    with pytest.raises(ValueError, match="non-finite"):
        metrics.jpe(pred, bad, [1])


def test_build_real_set_equals_the_cli(tmp_path, cli):
    real = pathlib.Path(__file__).resolve().parents[3] / "shared" / "data" / "real"
    if not real.is_dir():
        pytest.skip(f"the real sample data folder {real} is absent")
    report = vehpose.build_real_set(real, tmp_path / "real")
    ss = vehpose.open_samples(tmp_path / "real" / "samples", (1, 2), "test")
    counts = {(c["np"], c["k"]): c for c in report["samples"]}
    assert len(ss) == counts[(1, 2)]["test"] > 200 and counts[(1, 2)]["train"] == 0
    assert {log["name"] for log in report["logs"]} >= {"637f20cafde22ff8"}
    done = subprocess.run(
        [cli, "real-set", "--real", str(real), "--out", str(tmp_path / "cli")],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    theirs = json.loads((tmp_path / "cli" / "real_set.json").read_text())
    assert theirs["samples"] == report["samples"] and theirs["logs"] == report["logs"]
    with pytest.raises(vehpose.VehposeError, match="exists and is not empty"):
        vehpose.build_real_set(real, tmp_path / "real")

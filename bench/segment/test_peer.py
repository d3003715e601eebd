"""Self-test of the Python segmentation peer on a hand-made 2-scene set, counts worked by hand.

Run: .venv/bin/python -m pytest -p no:cacheprovider test_peer.py   or   .venv/bin/python test_peer.py
Small windows (T_in 4 + T_out 2 = 6 frames, stride 6) keep the hand counts short.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile

import numpy as np
from scipy.spatial import cKDTree

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import segment_peer  # noqa: E402
from fixture import static, track, write_set  # noqa: E402

Z = 0.9  # pelvis height; vehicle centers at the same height unless said otherwise


def scene_a():
    """14 frames: windows start at 0 and 6 (12 would need frames 12..17)."""
    n = 14
    peds = [
        ("p0", static(n, (0, 0, Z))),
        ("p1", static(n, (3, 0, Z))),
        ("p2", static(n, (100, 0, Z), frames=range(9))),  # leaves during window 1
        ("p3", static(n, (1, 0, Z), frames=range(4))),  # leaves mid-window 0: never used
    ]
    vehs = [
        ("v0", static(n, (0, 14.9, Z))),  # 14.9 m from p0: just inside 15
        # 15 m from p0 in the plane but 1 m higher: 3D 15.033 m, just outside 15
        ("v1", static(n, (0, -15, Z + 1))),
        ("v2", static(n, (0, 1, Z), frames=range(3))),  # leaves mid-window 0: never used
        # near p2, 10 m for 3 frames and 22 m for 3: mean 16 (min would be 10)
        ("v3", track(n, {**{f: (100, 10, Z) for f in range(3)},
                         **{f: (100, 22, Z) for f in range(3, 6)}})),
        ("v4", static(n, (13, 0, Z))),  # 13 m from p0, exactly 10 m from p1
    ]
    return {"id": "scene-a", "n_frames": n, "peds": peds, "vehs": vehs}


def scene_b():
    """6 frames, one window, no vehicles."""
    n = 6
    q3 = track(n, {**{f: (70, 0, Z) for f in range(5)}, 5: (45, 0, Z)})
    peds = [
        ("q0", static(n, (0, 0, Z))),
        ("q1", static(n, (18, 0, Z))),  # R(q0, q1) = 18 exactly: not < 18
        ("q2", static(n, (40, 0, Z))),
        ("q3", q3),  # 30 m from q2 except the last frame (5 m): R = 5, kept
    ]
    return {"id": "scene-b", "n_frames": n, "peds": peds, "vehs": []}


def run_peer(folder, *extra):
    args = segment_peer.parse_args(
        [folder, "--t-in", "4", "--t-out", "2", "--thresholds", "10,20", *extra])
    return segment_peer.run(args)


def nonzero(counts):
    return {k: v for k, v in counts.items() if v}


def make_set(tmp, scenes, **kw):
    write_set(tmp, scenes, **kw)
    return tmp


# Window 0 of scene A: peds p0, p1, p2; vehicles v0, v1, v3, v4.
#   N_p=1: {p0} {p1} {p2}.  N_p=2: {p0,p1} (R 3, kept), {p1,p2} (R 97, dropped).
#   N_p=3: {p0,p1,p2} (R 100, dropped).
#   d (m):      v0      v1      v3    v4
#   {p0}       14.9   15.033   ~100   13
#   {p1}      15.199  15.33    ~97    10
#   {p2}      ~101    ~101     16     87
#   {p0,p1}    14.9   15.033   ~97    10
# Window 1: peds p0, p1; vehicles v0, v1, v4: the same rows for {p0}, {p1}, {p0,p1}.
# Scene B: N_p=1 four groups; N_p=2: {q0,q1} R 18 dropped, {q1,q2} R 22 dropped,
#   {q2,q3} R 5 kept; N_p=3: {q0,q1,q2} R 40, {q1,q2,q3} R 27 dropped; N_p=4: R 45 dropped.
EXPECTED = {
    "10": {"1,0": 9, "1,1": 2, "2,0": 3, "2,1": 2},
    "15": {"1,0": 9, "1,1": 4, "1,2": 2, "2,0": 3, "2,1": 2, "2,2": 2},
    "20": {"1,0": 9, "1,1": 5, "1,2": 4, "1,3": 4, "2,0": 3, "2,1": 2, "2,2": 2, "2,3": 2},
}


def test_hand_counts():
    with tempfile.TemporaryDirectory() as tmp:
        res = run_peer(make_set(tmp, [scene_a(), scene_b()]))
        assert res["scenes"] == 2
        assert res["windows"] == 3
        assert set(res["counts"]) == {"10", "15", "20"}
        for th, exp in EXPECTED.items():
            assert nonzero(res["counts"][th]) == exp, th
        # every condition is listed, zeros included
        assert len(res["counts"]["15"]) == 4 * 5


def test_row_groups_that_do_not_line_up():
    # Scene B first, written without its empty vehicles row group: the vehicles file has one
    # row group fewer than the shard has scenes; the reader filters by scene id instead.
    with tempfile.TemporaryDirectory() as tmp:
        res = run_peer(make_set(tmp, [scene_b(), scene_a()], empty_row_groups=False))
        for th, exp in EXPECTED.items():
            assert nonzero(res["counts"][th]) == exp, th


def test_max_vehicles_caps_k():
    with tempfile.TemporaryDirectory() as tmp:
        res = run_peer(make_set(tmp, [scene_a(), scene_b()]), "--max-vehicles", "2")
        assert nonzero(res["counts"]["20"]) == {
            "1,0": 9, "1,1": 5, "1,2": 4, "2,0": 3, "2,1": 2, "2,2": 2}


def test_group_dedup_and_strict_radius():
    # With group radius 100 every group is kept except R >= 100: the K = 0 counts are the
    # numbers of deduplicated groups. Scene A w0: N_p=2 {p0,p1} {p1,p2}; N_p=3 R = 100 exactly,
    # dropped. w1: {p0,p1}. Scene B: N_p=2 {q0,q1} {q1,q2} {q2,q3} (q0 and q1 both pick
    # {q0,q1}); N_p=3 {q0,q1,q2} {q1,q2,q3} (each found twice); N_p=4 once.
    with tempfile.TemporaryDirectory() as tmp:
        res = run_peer(make_set(tmp, [scene_a(), scene_b()]), "--group-radius", "100")
        c = res["counts"]["15"]
        assert [c[f"{n},0"] for n in range(1, 5)] == [9, 6, 2, 1]


def test_stride():
    # Stride 3 on scene A alone: windows 0, 3, 6 (9 would need frame 14).
    # w3 = frames 3..8: p0, p1, p2 present (p2 to frame 8), v3 gone (frames 0..5).
    with tempfile.TemporaryDirectory() as tmp:
        res = run_peer(make_set(tmp, [scene_a()]), "--stride", "3")
        assert res["windows"] == 3
        c = res["counts"]["15"]
        assert c["1,0"] == 3 + 3 + 2
        assert c["2,0"] == 1 + 1 + 1


def test_exact_ties_keep_self():
    # r0 and r1 at the same mean position: each must still be in its own N_p = 1 group.
    means = np.array([[0.0, 0, Z], [0.0, 0, Z], [5.0, 0, Z], [0.0, 0, Z]])
    tree = cKDTree(means)
    assert segment_peer.neighbour_groups(tree, means, 1) == {(0,), (1,), (2,), (3,)}
    assert all(any(i in g for g in segment_peer.neighbour_groups(tree, means, 2))
               for i in range(4))
    n = 6
    with tempfile.TemporaryDirectory() as tmp:
        sc = {"id": "ties", "n_frames": n, "vehs": [],
              "peds": [("r0", static(n, (0, 0, Z))), ("r1", static(n, (0, 0, Z))),
                       ("r2", static(n, (5, 0, Z)))]}
        res = run_peer(make_set(tmp, [sc]))
        # N_p=1: 3; N_p=2: {r0,r1} and one of {r0,r2} / {r1,r2}; N_p=3: 1
        assert nonzero(res["counts"]["15"]) == {"1,0": 3, "2,0": 2, "3,0": 1}


def test_cli_json():
    with tempfile.TemporaryDirectory() as tmp:
        make_set(tmp, [scene_a(), scene_b()])
        out = subprocess.run(
            [sys.executable, os.path.join(HERE, "segment_peer.py"), tmp, "--json",
             "--t-in", "4", "--t-out", "2", "--thresholds", "10,20"],
            check=True, capture_output=True, text=True).stdout
        res = json.loads(out)
        assert nonzero(res["counts"]["15"]) == EXPECTED["15"]
        assert res["wall_s"] >= 0 and res["peak_rss_mb"] > 0
        table = subprocess.run(
            [sys.executable, os.path.join(HERE, "segment_peer.py"), tmp,
             "--t-in", "4", "--t-out", "2"], check=True, capture_output=True, text=True).stdout
        assert "Table 1" in table


if __name__ == "__main__":
    tests = [v for k, v in sorted(globals().items()) if k.startswith("test_") and callable(v)]
    for t in tests:
        t()
        print(f"ok  {t.__name__}")
    print(f"{len(tests)} tests passed")

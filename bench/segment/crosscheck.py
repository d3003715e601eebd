#!/usr/bin/env python3
"""Independent brute-force re-implementation (pure Python loops, no KD-tree, whole tables read
as dicts) used to check segment_peer.py on a real scene set. Very slow; small sets only.

Usage: crosscheck.py DIR [--stride N]   (paper defaults otherwise); exits 1 on a mismatch.
"""
import argparse, itertools, json, math, os, sys

import pyarrow.parquet as pq

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import segment_peer  # noqa: E402


def brute(d, w, stride, ths, group_radius=18.0, max_peds=4, max_vehicles=4):
    man = json.load(open(os.path.join(d, "manifest.json")))
    counts = {th: {} for th in ths}
    for sh_i, sh in enumerate(man["shards"]):
        key = ["scene_id", "timestamp_us", "agent_id"]
        P = pq.read_table(os.path.join(d, sh["pedestrians"]), columns=key + segment_peer.ROOT_COLS).to_pylist()
        V = pq.read_table(os.path.join(d, sh["vehicles"]), columns=key + segment_peer.CENTER_COLS).to_pylist()
        F = pq.read_table(os.path.join(d, sh["frames"])).to_pylist()
        for sc in [s for s in man["scenes"] if s["shard"] == sh_i]:
            sid = sc["id"]
            ts = sorted(r["timestamp_us"] for r in F if r["scene_id"] == sid)
            fi = {t: i for i, t in enumerate(ts)}

            def tracks(rows, cols):
                tr = {}  # dicts keep insertion order: agents in order of their first row
                for r in rows:
                    if r["scene_id"] == sid:
                        tr.setdefault(r["agent_id"], {})[fi[r["timestamp_us"]]] = tuple(r[c] for c in cols)
                return list(tr.values())

            peds = tracks(P, segment_peer.ROOT_COLS)
            vehs = tracks(V, segment_peer.CENTER_COLS)
            for s in range(0, len(ts) - w + 1, stride):
                fr = range(s, s + w)
                pp = [p for p in peds if all(f in p for f in fr)]
                vv = [v for v in vehs if all(f in v for f in fr)]
                means = [tuple(sum(p[f][a] for f in fr) / w for a in range(3)) for p in pp]
                for n_p in range(1, min(max_peds, len(pp)) + 1):
                    groups = set()
                    for i in range(len(pp)):
                        order = sorted(range(len(pp)), key=lambda j: (math.dist(means[i], means[j]), j != i))
                        groups.add(tuple(sorted(order[:n_p])))
                    for g in groups:
                        R = min(max([math.dist(pp[a][f], pp[b][f]) for a, b in itertools.combinations(g, 2)]
                                    or [0.0]) for f in fr)
                        if R >= group_radius:
                            continue
                        dd = [sum(min(math.dist(pp[j][f], v[f]) for j in g) for f in fr) / w for v in vv]
                        for th in ths:
                            sel = sum(x <= th for x in dd)
                            for k in range(min(max_vehicles, sel) + 1):
                                counts[th][f"{n_p},{k}"] = counts[th].get(f"{n_p},{k}", 0) + 1
    return {segment_peer.fmt_th(th): c for th, c in counts.items()}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--stride", type=int, default=75)
    a = ap.parse_args()
    peer = segment_peer.run(segment_peer.parse_args([a.dir, "--stride", str(a.stride)]))
    ths = peer["params"]["thresholds"]
    ref = brute(a.dir, 75, a.stride, ths)
    ok = all({k: v for k, v in peer["counts"][th].items() if v} == ref[th] for th in ref)
    print("match" if ok else "MISMATCH", json.dumps(ref[segment_peer.fmt_th(15.0)]))
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()

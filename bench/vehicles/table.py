"""Side-by-side table of vehpose's networks (a `vehpose compare` report) and the LightGBM
peer (`peer.py --json`) on the same test samples: the pelvis's error at the last horizon
(the networks' FDE there) per subset, networks as mean ± sd over their seeds.

Usage: table.py COMPARE.json PEER.json [PEER.json ...]   (e.g. one per LightGBM objective)
"""

import json
import sys


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    with open(sys.argv[1]) as f:
        cmp = json.load(f)
    peers = []
    for path in sys.argv[2:]:
        with open(path) as f:
            peers.append(json.load(f))
    peer = peers[0]
    subsets = ["all", "speed-change", "near-vehicle"]
    last = cmp["horizons"][-1]
    counts = {s["subset"]: s["samples"] for s in cmp["arms"][0]["subsets"]}
    for p in peers:
        for name in subsets:
            if name in counts and counts[name] != p["subsets"].get(name):
                sys.exit(
                    f"the peer's {name} subset has {p['subsets'].get(name)} samples, "
                    f"vehpose's {counts[name]}: not the same samples or definitions"
                )
    print(f"Pelvis error at {last:.1f} s (mm) on the test split of {cmp['samples']}, "
          f"N_p={cmp['condition']['np']} K={cmp['condition']['k']}; "
          f"networks: mean ± sd over seeds {', '.join(map(str, cmp['seeds']))}")
    print()
    print("| model | sees vehicles | " + " | ".join(f"{s} ({counts.get(s, '?')})" for s in subsets) + " |")
    print("| --- | --- |" + " --- |" * len(subsets))
    for arm in cmp["arms"]:
        by = {s["subset"]: s["fde_last"] for s in arm["subsets"]}
        sees = "no" if arm["variant"] == "tbiformer" else "yes"
        cells = [f"{by[s]['mean']:.1f} ± {by[s]['sd']:.1f}" if s in by else "–" for s in subsets]
        print(f"| {arm['label']} ({arm['variant']}) | {sees} | " + " | ".join(cells) + " |")
    rows = []
    for p in peers:
        objective = p.get("objective", "regression")
        for label, m in p["models"].items():
            if label != "constant velocity":
                sees = "yes" if label == "own+vehicles" else "no"
                rows.append((f"LightGBM ({objective}), {label} features", sees, m))
    rows.append(("constant velocity", "no", peer["models"]["constant velocity"]))
    for name, sees, m in rows:
        cells = [f"{m['pelvis_error_mm'][s][-1]:.1f}" for s in subsets]
        print(f"| {name} | {sees} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()

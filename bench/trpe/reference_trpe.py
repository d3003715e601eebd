"""TRPE preparation of one batch the way the TBIFormer reference does it: every batch, in
Python loops over the samples, the ordered pairs of agents and the windows, a soft-DTW
(gamma 0.1, squared Euclidean cost) by dynamic programming per window, then the piecewise
bucket index (SPEC section 9: "soft-DTW ... computed in Python loops every batch").

The same trajectories, windows, scale and buckets as
`crates/vehpose-model/examples/trpe_bench.rs`, so the bucket checksums must agree. With
numba installed, the soft-DTW DP also runs jitted (`--numba`), still called from the Python
loops over samples, pairs and windows.

Usage: reference_trpe.py [B] [P] [K] [REPS] [--numba]   (prints one JSON line)
"""

import json
import math
import sys
import time

T_IN, KERNEL = 50, 10
GAMMA, THETA, SCALE, BUCKETS = 0.1, 2000.0, 4.0, 10


def trajectory(s, a):
    out = []
    for t in range(T_IN):
        tf = t * 0.04
        out.append(
            (
                1.5 * a + (0.6 + 0.1 * a) * tf * math.cos(0.3 * a + 0.1 * s),
                0.4 * s + (0.5 + 0.05 * s) * tf * math.sin(0.2 * a + 0.07 * s),
                0.9 + 0.02 * math.sin(3.0 * tf + a),
            )
        )
    return out


def soft_dtw(a, b, gamma):
    """R[i][j] = cost(i, j) + softmin_gamma(R[i-1][j-1], R[i-1][j], R[i][j-1])."""
    n, m = len(a), len(b)
    inf = math.inf
    r = [[inf] * (m + 1) for _ in range(n + 1)]
    r[0][0] = 0.0
    for i in range(1, n + 1):
        ai = a[i - 1]
        for j in range(1, m + 1):
            bj = b[j - 1]
            cost = (ai[0] - bj[0]) ** 2 + (ai[1] - bj[1]) ** 2 + (ai[2] - bj[2]) ** 2
            x, y, z = r[i - 1][j - 1], r[i - 1][j], r[i][j - 1]
            lo = min(x, min(y, z))
            if lo == inf:
                soft = inf
            else:
                soft = lo - gamma * math.log(
                    math.exp(-(x - lo) / gamma) + math.exp(-(y - lo) / gamma) + math.exp(-(z - lo) / gamma)
                )
            r[i][j] = cost + soft
    return r[n][m]


def bucket(d):
    top = BUCKETS - 1
    ad = abs(d)
    if ad <= 1.0:
        v = max(round_half_away(d), 0.0)
    else:
        v = min(round_half_away(1.0 + math.log(ad) / math.log(THETA) * (top - 1)), top)
    return int(max(v, 0.0))


def round_half_away(x):
    """Rust's f64::round (half away from zero), not Python's banker's rounding."""
    return math.floor(x + 0.5) if x >= 0 else -math.floor(-x + 0.5)


def window_starts():
    span = T_IN - 1 - KERNEL
    return list(range(span + 1))


def batch_buckets(samples, starts, sdtw):
    """Per sample: the [P, P, L] pedestrian pair buckets (symmetric, 0 on the diagonal),
    then the [P, K, L] pedestrian-vehicle buckets."""
    w = KERNEL + 1
    out = []
    for peds, vehs in samples:
        p_n, l_n = len(peds), len(starts)
        pair = [0] * (p_n * p_n * l_n)
        for a in range(p_n):
            for b in range(p_n):
                if a == b:
                    continue
                for l, s in enumerate(starts):
                    d = sdtw(peds[a][s : s + w], peds[b][s : s + w], GAMMA) / w * SCALE
                    pair[(a * p_n + b) * l_n + l] = bucket(d)
        cross = []
        for a in range(p_n):
            for b in range(len(vehs)):
                for s in starts:
                    d = sdtw(peds[a][s : s + w], vehs[b][s : s + w], GAMMA) / w * SCALE
                    cross.append(bucket(d))
        out.append(pair)
        out.append(cross)
    return out


def checksum(all_buckets):
    i = total = 0
    for v in all_buckets:
        for b in v:
            i += 1
            total = (total + i * b) % (1 << 31)
    return total


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    use_numba = "--numba" in sys.argv
    b, p, k, reps = (int(args[i]) if len(args) > i else d for i, d in enumerate((32, 3, 4, 3)))
    sdtw, name = soft_dtw, "reference's way (Python loops)"
    if use_numba:
        import numba
        import numpy as np

        jitted = numba.njit(cache=False)(soft_dtw)

        def sdtw(a, c, gamma):
            return jitted(np.asarray(a), np.asarray(c), gamma)

        name = "reference's way (Python loops, numba soft-DTW)"
    samples = [
        ([trajectory(s, a) for a in range(p)], [trajectory(s, p + a) for a in range(k)]) for s in range(b)
    ]
    starts = window_starts()
    total = checksum(batch_buckets(samples, starts, sdtw))
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        batch_buckets(samples, starts, sdtw)
        times.append(time.perf_counter() - t0)
    times.sort()
    print(
        json.dumps(
            {
                "impl": name,
                "batch": b,
                "persons": p,
                "vehicles": k,
                "windows": len(starts),
                "seconds": round(times[len(times) // 2], 6),
                "checksum": total,
            }
        )
    )


if __name__ == "__main__":
    main()

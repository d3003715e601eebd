"""Share of windows whose pedestrian's speed changes by >= 0.5 m/s within the forecast second
(vehpose's `speed-change` subset), over every N_p = 1 window of a sample folder (condition
1,0: whatever the vehicles), per split.

Usage: speed_change_rate.py SAMPLES [SAMPLES ...]   (prints one line per folder and split)
"""

import sys

import numpy as np

from samples import SampleSet


def speed_change_share(ds, t_in, fps):
    pel = ds.poses[:, 0, :, 0, :2]
    window = int(round(0.5 * fps))

    def speed(track):
        return (np.linalg.norm(np.diff(track, axis=1), axis=-1) * fps)[:, -window:].mean(1)

    change = speed(pel[:, t_in - 1 :]) - speed(pel[:, :t_in])
    return np.abs(change) >= 0.5, change


def main():
    for root in sys.argv[1:]:
        for split in ("train", "validation", "test"):
            ds = SampleSet(root, 1, 0, split)
            t_in = ds.index["protocol"]["t_in"]
            fps = ds.index["protocol"]["fps"]
            sc, change = speed_change_share(ds, t_in, fps)
            print(
                f"{root}\t{split}\t{len(sc)} windows\tspeed-change {100 * sc.mean():.1f} %"
                f"\t(starts {100 * (change >= 0.5).mean():.1f} %, stops {100 * (change <= -0.5).mean():.1f} %)"
            )


if __name__ == "__main__":
    main()

"""Times the PyTorch peer: a training step (forward + backward + Adam) and inference.

Usage: bench_torch.py THREADS [VARIANT] — prints one JSON line.
"""
import json
import statistics
import sys
import time

import torch

from torch_model import VehPose, mpjpe_displacement_loss, random_inputs


def median_time(f, reps, warmup=2):
    for _ in range(warmup):
        f()
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main():
    threads = int(sys.argv[1])
    variant = sys.argv[2] if len(sys.argv) > 2 else "full"
    reps = int(sys.argv[3]) if len(sys.argv) > 3 else 5
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = VehPose(variant)
    params = sum(p.numel() for p in model.parameters())
    opt = torch.optim.Adam(model.parameters(), lr=2e-5)
    xt = random_inputs(variant, 32, 3, 4)

    def train_step():
        model.train()
        opt.zero_grad(set_to_none=True)
        disp, _ = model(xt)
        loss = mpjpe_displacement_loss(disp, xt["target"])
        loss.backward()
        opt.step()

    # The matrix products of one step (forward + backward; elementwise work and Adam are not
    # counted), as PyTorch's own counter sees them: the step's GFLOP for both implementations,
    # which share the architecture, to set their times against the machine's peak.
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        train_step()
    step_gflop = counter.get_total_flops() / 1e9
    train = median_time(train_step, reps)
    model.eval()
    res = {"impl": "pytorch " + torch.__version__, "variant": variant, "threads": threads, "params": params, "train_step_s": train, "train_step_gflop": step_gflop}
    with torch.inference_mode():
        for b in (1, 32):
            xb = random_inputs(variant, b, 3, 4)
            res[f"infer_b{b}_s"] = median_time(lambda: model(xb), reps if b == 32 else 4 * reps)
    print(json.dumps(res))


if __name__ == "__main__":
    main()

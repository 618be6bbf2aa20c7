#!/usr/bin/env python3
"""PyTorch reference for `aifnav bench models` (optional; needs torch).

Builds the same decoder and classifier as aifnav-nn and prints the same
four key lines, on one thread by default, so the ratio can be measured side
by side on any machine:

    python3 scripts/bench_models_torch.py [--threads 1]
    aifnav bench models [--threads 1]
"""

import argparse
import statistics
import time

import torch
import torch.nn as nn


def decoder():
    layers = [nn.Linear(2, 1024), nn.ReLU(), nn.Linear(1024, 3200), nn.ReLU(), nn.Unflatten(1, (128, 5, 5))]
    for c_in, c_out in [(128, 64), (64, 32), (32, 16)]:
        layers += [
            nn.ConvTranspose2d(c_in, c_out, 4, 2, 1),
            nn.ReLU(),
            nn.Conv2d(c_out, c_out, 3, 1, 1),
            nn.ReLU(),
        ]
    layers += [nn.Dropout(0.1), nn.ConvTranspose2d(16, 3, 4, 2, 1), nn.ReLU()]
    return nn.Sequential(*layers)


def classifier(n=2):
    return nn.Sequential(
        nn.Conv2d(3, 6, 5), nn.ReLU(), nn.MaxPool2d(2),
        nn.Conv2d(6, 12, 5), nn.ReLU(), nn.MaxPool2d(2),
        nn.Conv2d(12, 18, 5), nn.ReLU(), nn.MaxPool2d(2),
        nn.Flatten(), nn.Linear(648, 128), nn.ReLU(), nn.Linear(128, 64), nn.ReLU(), nn.Linear(64, n),
    )


def median_ms(iters, f):
    """Median wall ms of `iters` runs after one warm-up, and the mean
    thread-CPU ms (with one torch thread the ops run on this thread, so on a
    loaded machine this is the fair figure next to `aifnav bench models`'
    cpu column)."""
    f()
    times = []
    cpu0 = time.thread_time()
    for _ in range(max(iters, 1)):
        t = time.perf_counter()
        f()
        times.append((time.perf_counter() - t) * 1e3)
    cpu = (time.thread_time() - cpu0) * 1e3 / max(iters, 1)
    return statistics.median(times), cpu


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=1, help="torch.set_num_threads (default 1)")
    ap.add_argument("--iters", type=int, default=50, help="batch-1 repetitions (median reported)")
    ap.add_argument("--train-iters", type=int, default=5, help="batch-200 step repetitions (median)")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)

    dec = decoder().eval()
    mu1 = torch.rand(1, 2)
    e1 = torch.rand(1, 3, 80, 80)

    def fwd():
        with torch.no_grad():
            dec(mu1)

    def vjp():
        m = mu1.clone().requires_grad_(True)
        (dec(m) * e1).sum().backward()

    fwd1 = median_ms(a.iters, fwd)
    # Exact VJP w.r.t. the input only, as the agent uses it (weights frozen).
    for p in dec.parameters():
        p.requires_grad_(False)
    vjp1 = median_ms(a.iters, vjp)
    for p in dec.parameters():
        p.requires_grad_(True)

    dec.train()
    opt = torch.optim.Adam(dec.parameters(), lr=1e-3)
    mu = torch.rand(200, 2)
    img = torch.rand(200, 3, 80, 80)

    def step():
        opt.zero_grad()
        nn.functional.mse_loss(dec(mu), img).backward()
        opt.step()

    train = median_ms(a.train_iters, step)

    cls = classifier()
    sgd = torch.optim.SGD(cls.parameters(), lr=1e-3, momentum=0.9)
    labels = torch.arange(200) % 2

    def cstep():
        sgd.zero_grad()
        nn.functional.cross_entropy(cls(img), labels).backward()
        sgd.step()

    ctrain = median_ms(a.train_iters, cstep)
    print(
        f"PyTorch {torch.__version__} ({a.threads} thread(s)); wall: median wall time; "
        "cpu: mean time this thread spent on a CPU (1 thread only)"
    )
    rows = [
        ("decoder forward, batch 1", fwd1),
        ("decoder VJP J^T e, batch 1", vjp1),
        ("decoder Adam training step, batch 200", train),
        ("classifier SGD training step, batch 200", ctrain),
    ]
    print(f"{'measurement':<44} {'wall ms':>10} {'cpu ms':>10}")
    for name, (wall, cpu) in rows:
        cpu_s = f"{cpu:.3f}" if a.threads == 1 else "-"
        print(f"{name:<44} {wall:>10.3f} {cpu_s:>10}")
    print(f"forward_b1_ms: {fwd1[0]:.3f}")
    print(f"vjp_b1_ms: {vjp1[0]:.3f}")
    print(f"train_step_b200_ms: {train[0]:.1f}")
    print(f"classifier_train_step_b200_ms: {ctrain[0]:.1f}")


if __name__ == "__main__":
    main()

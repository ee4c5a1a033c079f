"""Milliseconds per forward + backward of the spiking actor, fused STBP op (float32).

    python benchmarks/bench_stbp.py [--repeats N]

Prints ms and achieved GFLOP/s (matmul FLOPs only) for B in {64, 128, 256, 512},
T in {1, 5, 10}, hidden (256, 256), reach's 9 observations -> 2 actions; then, at
B = 256, T = 5, the same network composed from autograd primitives, and PyTorch if
it happens to be installed (never a dependency).
"""

import argparse
import time

import numpy as np

from snnrl.autograd import Tensor
from snnrl.lif import SpikingActor

OBS, ACT, HIDDEN = 9, 2, (256, 256)


def matmul_flops(batch, timesteps, sizes):
    """Forward x W per layer; backward dW per layer and dX for every layer but the first."""
    pairs = list(zip(sizes[:-1], sizes[1:]))
    per_sample = sum(a * b for a, b in pairs) * 2 + sum(a * b for a, b in pairs[1:])
    return 2.0 * batch * timesteps * per_sample


def best_of(fn, repeats):
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def snnrl_step(actor, spikes, grad, fused=True):
    def step():
        for p in actor.parameters():
            p.grad = None
        (actor.run(spikes, fused=fused) * Tensor(grad)).sum().backward()
    return step


def torch_step(batch, timesteps):
    import torch
    torch.set_num_threads(2)

    class Spike(torch.autograd.Function):
        @staticmethod
        def forward(ctx, v):
            ctx.save_for_backward(v)
            return (v > 0.5).float()

        @staticmethod
        def backward(ctx, g):
            (v,) = ctx.saved_tensors
            return g * ((v - 0.5).abs() < 0.5).float()

    sizes = (2 * OBS,) + HIDDEN + (ACT,)
    layers = [torch.nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:])]
    spikes = (torch.rand(timesteps, batch, sizes[0]) < 0.5).float()
    grad = torch.randn(batch, ACT)

    def step():
        for layer in layers:
            layer.zero_grad()
        c = [torch.zeros(batch, n) for n in sizes[1:]]
        v = [torch.zeros(batch, n) for n in sizes[1:]]
        o = [torch.zeros(batch, n) for n in sizes[1:]]
        total = 0
        for t in range(timesteps):  # Tang et al.'s loop: steps outside, layers inside
            x = spikes[t]
            for i, layer in enumerate(layers):
                c[i] = 0.5 * c[i] + layer(x)
                v[i] = 0.75 * v[i] * (1 - o[i]) + c[i]
                o[i] = Spike.apply(v[i])
                x = o[i]
            total = total + x
        ((2 * total / timesteps - 1) * grad).sum().backward()
    return step


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    sizes = (2 * OBS,) + HIDDEN + (ACT,)
    print(f"spiking actor {sizes}, float32, forward + backward, best of {args.repeats}")
    print(f"{'B':>5} {'T':>3} {'ms':>8} {'GFLOP/s':>8}")
    for timesteps in (1, 5, 10):
        for batch in (64, 128, 256, 512):
            actor = SpikingActor(OBS, ACT, HIDDEN, timesteps, rng=rng)
            spikes = actor.encode(rng.uniform(-1, 1, (batch, OBS)))
            grad = rng.standard_normal((batch, ACT)).astype(np.float32)
            seconds = best_of(snnrl_step(actor, spikes, grad), args.repeats)
            gflops = matmul_flops(batch, timesteps, sizes) / seconds / 1e9
            print(f"{batch:>5} {timesteps:>3} {seconds * 1e3:>8.2f} {gflops:>8.1f}")
    batch, timesteps = 256, 5
    actor = SpikingActor(OBS, ACT, HIDDEN, timesteps, rng=rng)
    spikes = actor.encode(rng.uniform(-1, 1, (batch, OBS)))
    grad = rng.standard_normal((batch, ACT)).astype(np.float32)
    fused = best_of(snnrl_step(actor, spikes, grad), args.repeats)
    composed = best_of(snnrl_step(actor, spikes, grad, fused=False), args.repeats)
    print(f"\nB={batch} T={timesteps}: fused {fused * 1e3:.2f} ms, "
          f"composed from primitives {composed * 1e3:.2f} ms ({composed / fused:.1f}x)")
    try:
        import torch  # noqa: F401
    except ImportError:
        print("PyTorch not installed: no comparison")
        return
    reference = best_of(torch_step(batch, timesteps), args.repeats)
    print(f"PyTorch {torch.__version__} (2 threads): {reference * 1e3:.2f} ms; "
          f"snnrl fused is {reference / fused:.2f}x PyTorch's speed")


if __name__ == "__main__":
    main()

"""The FLOP floor of a DDPG update: its matrix products, timed alone at exactly their
shapes on this machine (float32, one BLAS thread), against the update's own time.

    python benchmarks/floor.py [--updates N] [--repeats N] [--rounds N]

An update (DDPG.update, design §6) is one critic step per critic and, every policy_delay
updates, one actor step. Its products, for batch B, critic widths c and actor widths a
(the spiking actor's run on T B rows, one per timestep and sample):

    target     actor forward on s'; each target critic forward on (s', a')
    critic     per critic: forward, dW of every layer, dX of every layer but the first
    actor      actor forward, critic 0 forward and dX of every layer (down to the action),
               actor dW of every layer and dX of every layer but the first

The floor is the sum of those products' times, each the best of --repeats runs of
np.matmul at its shape and layout (a dW is x^T g, a dX is g W^T, as the code runs them);
a product with an inner size of 1 (the critic's last dX, an outer product) is timed as
the broadcast multiply it is. Everything else an update does (LIF passes, Adam, Python)
is what the ratio "update time / FLOP floor" measures. The floor and the updates are
timed in turns, --rounds times, and each is the best of its rounds: a shared machine's
speed comes and goes.
"""

import argparse
import os
import sys
import time
from collections import Counter

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_ddpg import fill  # noqa: E402  (benchmarks/bench_ddpg.py: random transitions)

from snnrl.blas import single_thread  # noqa: E402
from snnrl.experiments import Protocol, make_agent  # noqa: E402
from snnrl.lif import SpikingActor  # noqa: E402
from snnrl.tasks import make_env  # noqa: E402


def widths(net):
    """Layer sizes (in, hidden..., out) of an MLP or a SpikingActor."""
    shapes = [layer.weight.shape for layer in net.layers]
    return [shapes[0][0]] + [s[1] for s in shapes]


def chain(rows, sizes, forward=True, dw=True, dx_first=False, dx=True):
    """The products (m, k, n, layout) of one network pass over `rows` rows: its forward
    x W, its weight gradients x^T g and its input gradients g W^T."""
    pairs = list(zip(sizes[:-1], sizes[1:]))
    out = []
    for i, (a, b) in enumerate(pairs):
        if forward:
            out.append((rows, a, b, "x W"))
        if dw:
            out.append((a, rows, b, "x^T g"))
        if dx and (i > 0 or dx_first):
            out.append((rows, b, a, "g W^T"))
    return out


def update_products(agent):
    """Counter of (m, k, n, layout) -> products per update (the actor step's counted as
    1 / policy_delay)."""
    cfg = agent.config
    B, actor, critics = cfg.batch_size, agent.actor, len(agent.critics)
    rows = B * actor.timesteps if isinstance(actor, SpikingActor) else B
    a_sizes, c_sizes = widths(actor), widths(agent.critics[0])
    per_update, per_actor_step = Counter(), Counter()
    per_update.update(chain(rows, a_sizes, dw=False, dx=False))                       # target actor
    per_update.update(chain(B, c_sizes, dw=False, dx=False) * critics)                # target critics
    per_update.update(chain(B, c_sizes) * critics)                                    # critic steps
    per_actor_step.update(chain(B, c_sizes, dw=False, dx_first=True))                 # Q(s, mu(s))
    per_actor_step.update(chain(rows, a_sizes))                                       # actor
    total = Counter({k: float(v) for k, v in per_update.items()})
    for k, v in per_actor_step.items():
        total[k] += v / cfg.policy_delay
    return total


def time_product(m, k, n, layout, repeats, rng):
    """Best-of-repeats seconds of one product at its shape and layout."""
    if layout == "x W":
        a, b = rng.standard_normal((m, k)), rng.standard_normal((k, n))
    elif layout == "x^T g":
        a, b = rng.standard_normal((k, m)).T, rng.standard_normal((k, n))
    else:
        a, b = rng.standard_normal((m, k)), rng.standard_normal((n, k)).T
    a, b = a.astype(np.float32), b.astype(np.float32)
    out = np.empty((m, n), np.float32)
    if k == 1:   # an outer product: a broadcast multiply does it
        def run():
            np.multiply(a, b, out=out)
    else:
        def run():
            np.matmul(a, b, out=out)
    loops = max(1, int(2e6 / (m * k * n + 1e4)))
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(loops):
            run()
        best = min(best, (time.perf_counter() - start) / loops)
    return best


def floor_seconds(products, repeats=5, rng=None):
    """(seconds, FLOPs) of one update's products at this machine's GEMM rate."""
    rng = rng or np.random.default_rng(0)
    seconds = sum(count * time_product(*shape, repeats, rng) for shape, count in products.items())
    flops = sum(count * 2.0 * m * k * n for (m, k, n, _), count in products.items())
    return seconds, flops


def filled_agent(task, kind, seed=0, steps=2000, protocol=None):
    """An agent of `protocol` (the default's) with `steps` random transitions in its buffer."""
    rng = np.random.default_rng(seed)
    agent = make_agent(task, kind, protocol or Protocol(), rng)
    fill(agent, make_env(task, seed=seed), steps, rng)
    return agent, rng


def update_seconds(agent, rng, updates, repeats=3):
    """Best of `repeats` means over `updates` consecutive updates (a whole number of
    policy_delay cycles), after a few to warm up."""
    n = updates - updates % agent.config.policy_delay or agent.config.policy_delay
    batches = [agent.buffer.sample(agent.config.batch_size, rng) for _ in range(n)]
    for b in batches[:4]:
        agent.update(*b)
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for b in batches:
            agent.update(*b)
        best = min(best, (time.perf_counter() - start) / n)
    return best


@single_thread()
def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=100, help="updates per timing")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    print(f"{'agent':>7} {'MFLOP':>7} {'floor ms':>9} {'GFLOP/s':>8} {'update ms':>10} {'ratio':>6}")
    for kind in ("hybrid", "ddpg"):
        agent, rng = filled_agent("reach", kind)
        products, floor, seconds = update_products(agent), float("inf"), float("inf")
        for _ in range(args.rounds):
            this_floor, flops = floor_seconds(products, args.repeats)
            floor = min(floor, this_floor)
            seconds = min(seconds, update_seconds(agent, rng, args.updates, args.repeats))
        print(f"{kind:>7} {flops / 1e6:7.1f} {floor * 1e3:9.2f} {flops / floor / 1e9:8.1f} "
              f"{seconds * 1e3:10.2f} {seconds / floor:6.2f}")
    print("ratio: update time / FLOP floor (the products alone at this machine's GEMM rate)")


if __name__ == "__main__":
    main()

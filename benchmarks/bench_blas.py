"""What pinning BLAS to one thread costs (snnrl.blas, the same bits whatever --jobs): ms per
DDPG update of both agents with the pool at 1 and at 2 threads, in turns.

    python benchmarks/bench_blas.py [--updates N] [--rounds N]

With `--jobs 2` (the default on 2 cores) every worker ran on one thread before the pin too;
the pin changes only `--jobs 1` and train() called from Python, which used the whole pool.
"""

import argparse
import time

import numpy as np

from bench_ddpg import fill
from snnrl import blas
from snnrl.experiments import Protocol, make_agent
from snnrl.tasks import make_env


def ms_per_update(agent, batches):
    start = time.perf_counter()
    for b in batches:
        agent.update(*b)
    return (time.perf_counter() - start) / len(batches) * 1e3


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=100)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    if blas.threads() is None:
        raise SystemExit(f"BLAS {blas.info()['library']}: no run-time thread control here")
    before = blas.threads()
    print(f"BLAS: {blas.info()}")
    for kind in ("hybrid", "ddpg"):
        rng = np.random.default_rng(0)
        agent = make_agent("reach", kind, Protocol(), rng)
        fill(agent, make_env("reach", seed=0), 2000, rng)
        batches = [agent.buffer.sample(agent.config.batch_size, rng) for _ in range(args.updates)]
        times = {1: [], 2: []}
        for _ in range(args.rounds):
            for threads in (1, 2):
                blas.set_threads(threads)
                times[threads].append(ms_per_update(agent, batches))
        blas.set_threads(before)
        one, two = (min(times[n]) for n in (1, 2))
        print(f"{kind:>6} update: 1 thread {one:6.2f} ms, 2 threads {two:6.2f} ms (min of {args.rounds}; "
              f"medians {np.median(times[1]):.2f}, {np.median(times[2]):.2f}): the pin costs {one / two:.2f}x")


if __name__ == "__main__":
    main()

"""Control steps per second of each task with random actions (the target:
at least 5,000 on one core), beside bare pymunk substeps of the same scene.

    python benchmarks/bench_world.py [--steps N]
"""

import argparse
import time

import numpy as np

from snnrl import world as W
from snnrl.tasks import make_env, trained_tasks


def bare_substeps(n):
    """pymunk alone: substeps per second of a world holding the box."""
    world = W.World((0.0, 0.3), (0.0, 0.3, 0.0))
    world.grasp()
    start = time.perf_counter()
    for _ in range(n):
        world.space.step(W.DT)
    return n / (time.perf_counter() - start)


def control_steps(task, n, seed=0):
    """Env steps per second with uniform random actions, resets included; and the
    mean reset time in ms."""
    env = make_env(task, seed=seed)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.0, 1.0, (n, env.action_space.shape[0]))
    env.reset()
    resets, reset_time = 1, 0.0
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            t = time.perf_counter()
            env.reset()
            reset_time += time.perf_counter() - t
            resets += 1
    total = time.perf_counter() - start
    return n / total, n / (total - reset_time), 1e3 * reset_time / max(resets - 1, 1)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="control steps per task")
    args = parser.parse_args()
    rate = bare_substeps(args.steps * W.SUBSTEPS // 4)
    print(f"bare pymunk, box held: {rate:,.0f} substeps/s = {rate / W.SUBSTEPS:,.0f} control steps/s")
    for task in trained_tasks():
        with_resets, without, reset_ms = control_steps(task, args.steps)
        print(f"{task:>10}: {with_resets:,.0f} control steps/s with resets "
              f"({without:,.0f} without; reset {reset_ms:.2f} ms)")


if __name__ == "__main__":
    main()

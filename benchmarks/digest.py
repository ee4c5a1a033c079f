"""Fingerprints of short trainings: run before and after a speed-up to see whether it
left the numbers bit for bit as they were.

    python benchmarks/digest.py [--episodes N] [--tasks reach,transfer] [--agents hybrid,ddpg]

Trains each (task, agent) for seed 0 with the default sizes and a short budget
(`--episodes` per training environment, warm-up 200 steps, a check every 3 episodes)
and prints one line per training: a digest of the final actor's weights
(snnrl.run.formats.digest), a digest of the checks and of the training curve, the
environment steps and updates. Equal lines before and after a change: the same bits.
"""

import argparse
import hashlib
import json
import time

from snnrl.ddpg import DDPGConfig
from snnrl.experiments import Protocol, train
from snnrl.run.formats import digest


def short_protocol(episodes):
    return Protocol(episodes_per_env=episodes, select_every=3, ddpg=DDPGConfig(warmup_steps=200))


def fingerprint(result):
    """(weights, checks + curve) digests of one training's result."""
    checks = json.dumps([result["checks"], result["low_start_checks"], result["curve"]["return"],
                         result["curve"]["steps"]])
    return digest(result["final_actor"]), hashlib.sha256(checks.encode()).hexdigest()[:16]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=3, help="episodes per training environment")
    parser.add_argument("--tasks", default="reach,transfer")
    parser.add_argument("--agents", default="hybrid,ddpg")
    args = parser.parse_args()
    for task in args.tasks.split(","):
        for agent in args.agents.split(","):
            start = time.perf_counter()
            result = train(task, agent, 0, short_protocol(args.episodes))
            weights, checks = fingerprint(result)
            print(f"{task:>10} {agent:>6}: weights {weights} checks {checks} "
                  f"steps {result['env_steps']} updates {result['updates']} "
                  f"({time.perf_counter() - start:.0f} s)", flush=True)


if __name__ == "__main__":
    main()

"""Where a full default run's CPU-seconds go, by part, estimated from short trainings:
its 18 default trainings and their evaluations (not the plain-DDPG rows, nor
the generalisation evaluations).

    python benchmarks/profile_run.py [--metrics PATH] [--results DIR] [--episodes N]
                                     [--tasks reach,transfer,end_to_end] [--agents hybrid,ddpg]
                                     [--trials N]

For each (task, agent), one short training (seed 0, the default sizes, `--episodes`
per training environment, warm-up 200 steps) runs with timers on the parts below; each
part's cost per unit (per update, per environment step, per check) is multiplied by
the full run's counts: environment steps and updates from a full run's metrics.json
("training" entries, `--metrics`; else those of RECORDED below), checks from the
protocol (one per select_every episodes), evaluation episodes from the protocol's
trials, 3 seeds.

    updates       DDPG.update: its matrix products (their shapes timed alone, as
                  benchmarks/floor.py does), the LIF passes (lif_forward, lif_backward),
                  Adam.step, and the rest (autograd nodes, elementwise ops, Python)
    acting        DDPG.act during training
    environment   the env's step and reset during training
    other         the rest of a training step (replay buffer, the loop)
    checks        the noise-free checks during training (check_success)
    evaluations   evaluate() on the 10 evaluation environments: the best and the final
                  checkpoint per training, and the chained evaluation per (agent, seed),
                  timed on 2 environments and scaled (`--trials` per environment,
                  default the protocol's); with `--results DIR` (a run's
                  output folder) its trained seed-0 actors act, else the short
                  trainings' (whose episodes run longer: an upper bound)
    files         writing a checkpoint and an evaluation record (records.save_*)

The parts are timed exclusively: a part inside another (the env inside a check) counts
for the outer one. Every timer reads the process's CPU time (one thread: BLAS pinned), so
on a machine shared with other work the time spent waiting for a core drops out.
"""

import argparse
import json
import os
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import floor  # noqa: E402  (benchmarks/floor.py: the products of an update)

from snnrl import ddpg, env, experiments, lif, optim
from snnrl import checkpoints  # noqa: E402
from snnrl.run import formats as records  # noqa: E402
from snnrl.blas import single_thread  # noqa: E402
from snnrl.tasks import TASKS, trained_tasks  # noqa: E402
from snnrl.ddpg import DDPGConfig  # noqa: E402
from snnrl.experiments import AGENTS, Protocol  # noqa: E402
from snnrl.run.jobs import job_path  # noqa: E402
SEEDS = 3
# A full default run's counts per seed when no --metrics is given: 80e3a4b's run of
# 2026-12-16 (S 10,333), its metrics.json "training" entries.
RECORDED = {
    ("reach", "hybrid"): {"env_steps": [11565, 12604, 13230], "updates": [10566, 11605, 12231]},
    ("reach", "ddpg"): {"env_steps": [18835, 11408, 25820], "updates": [17836, 10409, 24821]},
    ("transfer", "hybrid"): {"env_steps": [15474, 14642, 16567], "updates": [14475, 13643, 15568]},
    ("transfer", "ddpg"): {"env_steps": [14212, 14498, 15705], "updates": [13213, 13499, 14706]},
    ("end_to_end", "hybrid"): {"env_steps": [140975, 135441, 132191], "updates": [8748, 8403, 8199]},
    ("end_to_end", "ddpg"): {"env_steps": [123650, 133140, 139894], "updates": [7666, 8259, 8681]},
}
UPDATE_PARTS = ("matrix products", "LIF passes", "Adam", "autograd and the rest")
ROWS = ("updates",) + tuple("  " + p for p in UPDATE_PARTS) + (
    "acting", "environment", "other", "checks", "evaluations", "files")


class Timers:
    """Exclusive CPU time per part: wrap(owner, name, part) times owner.name; a part
    called inside another is charged to the outermost one, and `inner` parts to the
    pair (outer, inner)."""

    def __init__(self, inner=()):
        self.stack, self.seconds, self.calls = [], defaultdict(float), defaultdict(int)
        self.inner, self.patched, self.mark = set(inner), [], None

    def _charge(self, now):
        if self.stack:
            self.seconds[self._key()] += now - self.mark
        self.mark = now

    def _key(self):
        inner = [p for p in self.stack[1:] if p in self.inner]
        return (self.stack[0], inner[-1]) if inner else (self.stack[0],)

    def wrap(self, owner, name, part):
        original = getattr(owner, name)

        def timed(*args, **kwargs):
            self._charge(time.process_time())
            self.stack.append(part)
            if len(self.stack) == 1 or part in self.inner:
                self.calls[self._key()] += 1
            try:
                return original(*args, **kwargs)
            finally:
                self._charge(time.process_time())
                self.stack.pop()
        setattr(owner, name, timed)
        self.patched.append((owner, name, original))

    def restore(self):
        for owner, name, original in reversed(self.patched):
            setattr(owner, name, original)
        self.patched = []


def short_protocol(episodes):
    return Protocol(episodes_per_env=episodes, ddpg=DDPGConfig(warmup_steps=200))


def profile_training(task, agent, episodes):
    """Per-unit seconds of one short training: per update (and its parts), per
    environment step (acting, env, other), per check."""
    timers = Timers(inner=("adam", "lif"))
    timers.wrap(ddpg.DDPG, "update", "update")
    timers.wrap(ddpg.DDPG, "act", "act")
    timers.wrap(env.GantryEnv, "step", "env")
    timers.wrap(env.GantryEnv, "reset", "env")
    timers.wrap(experiments, "check_success", "check")
    timers.wrap(optim.Adam, "step", "adam")
    timers.wrap(lif, "lif_forward", "lif")
    timers.wrap(lif, "lif_backward", "lif")
    start = time.process_time()
    try:
        result = experiments.train(task, agent, 0, short_protocol(episodes))
    finally:
        timers.restore()
    total = time.process_time() - start
    s, steps, updates = timers.seconds, result["env_steps"], max(1, result["updates"])
    update = sum(v for k, v in s.items() if k[0] == "update")
    in_steps = total - sum(v for k, v in s.items() if k[0] in ("update", "check"))
    return result, {
        "update": update / updates, "adam": s[("update", "adam")] / updates,
        "lif": s[("update", "lif")] / updates,
        "act": sum(v for k, v in s.items() if k[0] == "act") / steps,
        "env": s[("env",)] / steps,
        "other": (in_steps - sum(v for k, v in s.items() if k[0] in ("act", "env"))) / steps,
        "check": s[("check",)] / max(1, timers.calls[("check",)]),
    }


def trained_actor(results_dir, task, agent, fallback):
    """The seed-0 best actor of a run's checkpoint folder, or `fallback`'s weights."""
    if results_dir:
        path = job_path(results_dir, "checkpoints", task, agent, 0)
        return checkpoints.actor_from_checkpoint(path, "best", np.random.default_rng(0))[0]
    return experiments.load_actor(task, agent, fallback["best_actor"], Protocol(), np.random.default_rng(0))


def evaluation_seconds(task, actor, trials=None, envs=2):
    """Seconds of one full evaluation (10 environments x the trials), from `envs`."""
    start = time.process_time()
    experiments.evaluate(task, actor, trials, configs=TASKS[task].evaluation[:envs])
    return (time.process_time() - start) * len(TASKS[task].evaluation) / envs


def chained_seconds(reach_actor, transfer_actor, trials=None, envs=2):
    start = time.process_time()
    experiments.evaluate_chained([reach_actor, transfer_actor], trials or Protocol().chained_trials,
                                 configs=TASKS["reach"].evaluation[:envs])
    return (time.process_time() - start) * len(TASKS["reach"].evaluation) / envs


def file_seconds(result, task, trials=None):
    """Seconds to write one training checkpoint and one evaluation record set."""
    actor = experiments.load_actor(task, result["agent"], result["best_actor"], Protocol(),
                                   np.random.default_rng(0))
    evals = experiments.evaluate(task, actor, trials, configs=TASKS[task].evaluation[:1]) \
        * len(TASKS[task].evaluation)
    with tempfile.TemporaryDirectory() as folder:
        start = time.process_time()
        checkpoints.save_training(Path(folder) / "t.npz", result, Protocol())
        middle = time.process_time()
        records.save_records(Path(folder) / "e.npz", evals)
        return middle - start, time.process_time() - middle


def profiled_tasks():
    """The trained tasks without a training scheme of their own: their costs are per step,
    per update and per check, which the full run's counts scale."""
    return [t for t in trained_tasks() if TASKS[t].scheme is None]


def counts(metrics_path):
    """{(task, agent): {"env_steps": [...], "updates": [...]}} of a full run."""
    if not metrics_path:
        return RECORDED
    metrics = json.loads(Path(metrics_path).read_text())
    return {(t, a): {k: metrics[t][a]["training"][k] for k in ("env_steps", "updates")}
            for t in profiled_tasks() for a in AGENTS}


@single_thread()
def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--metrics", help="a full run's metrics.json (its training counts)")
    parser.add_argument("--results", help="a run's output folder: evaluate its trained actors")
    parser.add_argument("--episodes", type=int, default=4, help="episodes per training environment")
    parser.add_argument("--tasks", default=",".join(profiled_tasks()), help="a part of the run only")
    parser.add_argument("--agents", default=",".join(AGENTS), help="a part of the run only")
    parser.add_argument("--trials", type=int, help="evaluation trials per environment")
    args = parser.parse_args()
    tasks, agents = args.tasks.split(","), args.agents.split(",")
    for task in set(tasks) - set(profiled_tasks()):
        parser.error(f"--tasks: {task!r} is not one this profile scales ({', '.join(profiled_tasks())}): "
                     + ("its scheme's fixed costs (demonstrations, pretraining) and its own learner are "
                        "not per-step costs" if task in TASKS and TASKS[task].scheme else "no trained task"))
    full, protocol = counts(args.metrics), Protocol()
    table, results = defaultdict(float), {}
    for task in tasks:
        for agent in agents:
            result, unit = profile_training(task, agent, args.episodes)
            results[task, agent] = result
            n = full[task, agent]
            steps, updates = sum(n["env_steps"]), sum(n["updates"])
            products, _ = floor.floor_seconds(floor.update_products(
                experiments.make_agent(task, agent, protocol, np.random.default_rng(0))))
            products = min(products, unit["update"])
            table["updates"] += updates * unit["update"]
            table["  matrix products"] += updates * products
            table["  LIF passes"] += updates * unit["lif"]
            table["  Adam"] += updates * unit["adam"]
            table["  autograd and the rest"] += updates * (unit["update"] - products - unit["lif"]
                                                          - unit["adam"])
            for part in ("act", "env", "other"):
                table[{"act": "acting", "env": "environment", "other": "other"}[part]] += steps * unit[part]
            episodes = protocol.episodes_per_env * len(TASKS[task].train)
            table["checks"] += SEEDS * (episodes // protocol.select_every) * 2 * unit["check"]
            print(f"[{task} {agent}] per update {unit['update'] * 1e3:.2f} ms (products "
                  f"{products * 1e3:.2f}, LIF {unit['lif'] * 1e3:.2f}, Adam {unit['adam'] * 1e3:.2f}), "
                  f"per step: act {unit['act'] * 1e3:.3f} ms, env {unit['env'] * 1e3:.3f} ms, "
                  f"other {unit['other'] * 1e3:.3f} ms; per check {unit['check']:.2f} s", flush=True)
    for agent in agents:
        actors = {task: trained_actor(args.results, task, agent, results[task, agent]) for task in tasks}
        for task in tasks:   # the best and the final checkpoint of every seed
            table["evaluations"] += 2 * SEEDS * evaluation_seconds(task, actors[task], args.trials)
        if {"reach", "transfer"} <= set(tasks):
            table["evaluations"] += SEEDS * chained_seconds(actors["reach"], actors["transfer"], args.trials)
    for task in tasks:
        for agent in agents:
            checkpoint, record = file_seconds(results[task, agent], task, args.trials)
            table["files"] += SEEDS * (checkpoint + record)
    total = sum(table[r] for r in ROWS if not r.startswith("  "))
    print(f"\nfull default run, CPU-seconds by part (counts from {args.metrics or 'RECORDED'}; "
          f"evaluations with {'the actors of ' + args.results if args.results else 'the short trainings actors'})")
    print(f"{'part':<26} {'CPU-s':>8} {'share':>6}")
    for row in ROWS:
        print(f"{row:<26} {table[row]:8.1f} {table[row] / total:6.1%}")
    print(f"{'total':<26} {total:8.0f}   on 2 cores: {total / 2 / 60:.1f} min if perfectly shared")


if __name__ == "__main__":
    main()

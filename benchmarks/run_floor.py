"""The least time a full run's updates can take on this machine: the gradient updates each
row of a run's metrics.json made, times one update of that row's learner, snnrl's and the
JAX peer's (benchmarks/peer_jax.py), spread perfectly over the run's processes.

    python benchmarks/run_floor.py [--metrics results/metrics.json] [--jobs 2] [--updates N] [--rounds N] [--no-jax]

Design §8's budget is 30 normalised minutes for the full run with every row. This floor
counts the updates alone: no environment step, action, check, evaluation or output, and no
core ever idle. So the run cannot take less, whatever else is made faster. A row's learner
is the default protocol's (`reach`, `transfer`, ...), plain DDPG's (`*_plain`: ddpg.PLAIN) or
the energy-aware actor's (`*_lean`: experiments.LEAN), built for the row's task. Some costs
are left out, which keeps it a floor: end_to_end_learned's behaviour-cloning term and
end_to_end_reward's relabelling replay (each timed as its agent's default update), and the
energy-aware spiking actor's spike penalty on the peer's side (the peer has none). Before
timing, a few updates of each peer are checked against snnrl's from the same weights,
batches and noise, except where the peer leaves that penalty out.

The floor's normalised minutes are CPU seconds / jobs / 60 x speed / 12,000: the machine
speed (snnrl.run.speed, the unit of REPORT.md) is read at the start and at the end, and
the floor uses their mean.
"""

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import floor  # noqa: E402  (an agent with random transitions; one update's timing)

from snnrl.blas import single_thread  # noqa: E402
from snnrl.experiments import Protocol, ablation_protocol, lean_protocol  # noqa: E402
from snnrl.results.metrics import BUDGET_MINUTES, REFERENCE_SPEED  # noqa: E402
from snnrl.tasks import TASKS, make_env  # noqa: E402

VARIANTS = ("plain", "lean")


def row_learner(row, agent):
    """(task, variant, protocol) of a metrics.json row: `reach_plain` -> ("reach", "plain", ...)."""
    task, _, variant = row.rpartition("_")
    if variant not in VARIANTS or task not in TASKS:
        task, variant = row, "default"
    if task not in TASKS:
        raise ValueError(f"metrics.json row {row!r} names no task ({', '.join(TASKS)}) nor a variant of one")
    protocol = Protocol()
    if variant == "plain":
        protocol = ablation_protocol(protocol, {"plain": True})
    elif variant == "lean":
        protocol = lean_protocol(agent, protocol)
    return task, variant, protocol


def trained_rows(metrics):
    """{(row, agent): updates summed over its seeds} of every row with a training record."""
    rows = {}
    for row, entry in metrics.items():
        if isinstance(entry, dict) and entry and all(isinstance(v, dict) and "training" in v for v in entry.values()):
            for agent, record in entry.items():
                rows[row, agent] = int(sum(record["training"]["updates"]))
    if not rows:
        raise ValueError("the metrics.json has no row with a training record (training.updates)")
    return rows


def time_learner(learner, rng, updates, rounds, peer_jax):
    """(snnrl's seconds per update, the JAX peer's or None, the check's largest parameter
    difference or None), min over interleaved rounds."""
    if peer_jax is None:
        return floor.update_seconds(learner, rng, updates, rounds), None, None
    cfg = learner.config
    n = max(cfg.policy_delay, updates - updates % cfg.policy_delay)
    batches = [learner.buffer.sample(cfg.batch_size, rng) for _ in range(n)]
    noise = [rng.normal(0.0, cfg.target_noise, (cfg.batch_size, learner.act_dim)) for _ in range(n)]
    diff = None
    if not cfg.spike_penalty:
        k = 2 * cfg.policy_delay
        diff = peer_jax.check_updates(learner, [peer_jax.JaxPeer(learner)], batches[:k], noise[:k])[0][0]
    peer, noise32 = peer_jax.JaxPeer(learner), [e.astype(np.float32) for e in noise]
    peer_jax.time_jax(peer, batches[:2 * cfg.policy_delay], noise32)      # compile both steps
    peer_jax.time_snnrl(learner, batches[:2 * cfg.policy_delay], noise)
    ours, theirs = [], []
    for r in range(rounds):
        sides = [(ours, lambda: peer_jax.time_snnrl(learner, batches, noise)),
                 (theirs, lambda: peer_jax.time_jax(peer, batches, noise32))]
        for times, run in sides if r % 2 == 0 else sides[::-1]:
            times.append(run()[0])
    return min(ours), min(theirs), diff


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--metrics", default="results/metrics.json", help="a full run's metrics.json")
    parser.add_argument("--jobs", type=int, default=2, help="the run's processes (cores)")
    parser.add_argument("--updates", type=int, default=60, help="updates per round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--no-jax", action="store_true", help="snnrl's updates only")
    args = parser.parse_args()
    for name in ("jobs", "updates", "rounds"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be a positive integer")
    path = Path(args.metrics)
    if not path.is_file():
        parser.error(f"no metrics.json at {path}: give a full run's with --metrics")
    try:
        rows = trained_rows(json.loads(path.read_text()))
        learners = {(row, agent): row_learner(row, agent) for row, agent in rows}
    except (ValueError, KeyError, TypeError) as err:
        parser.error(f"{path}: {err}")
    peer_jax = None
    if not args.no_jax:
        try:
            import peer_jax  # noqa: F811  (sets XLA's one-thread flags before jax is imported)
        except ImportError as err:
            parser.error(f"the JAX peer needs the extra bench (pip install -e \".[bench]\"): {err}; or --no-jax")
        if hasattr(os, "sched_setaffinity"):   # one CPU: XLA's pool then has one thread (peer_jax.py)
            os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    from snnrl.run.speed import measure
    speeds = [measure().speed]
    print(f"machine speed {speeds[0]:,.0f} (snnrl.run.speed); load average {os.getloadavg()[0]:.2f}; "
          f"{len(rows)} rows of {path}; {args.rounds} rounds of {args.updates} updates", flush=True)
    print(f"{'row':>20} {'agent':>7} {'updates':>8} {'snnrl ms':>9} {'JAX ms':>7} {'check':>9} "
          f"{'snnrl s':>8} {'JAX s':>7}")
    timed, totals = {}, [0.0, 0.0]
    with single_thread():
        for (row, agent), updates in rows.items():
            task, variant, protocol = learners[row, agent]
            key = (agent, variant, make_env(task).obs_dim)
            if key not in timed:
                learner, rng = floor.filled_agent(task, agent, protocol=protocol)
                timed[key] = time_learner(learner, rng, args.updates, args.rounds, peer_jax)
            ours, theirs, diff = timed[key]
            totals[0] += updates * ours
            line = f"{row:>20} {agent:>7} {updates:8,d} {ours * 1e3:9.2f}"
            if theirs is not None:
                totals[1] += updates * theirs
                check = "no check" if diff is None else f"{diff:.1e}"
                line += f" {theirs * 1e3:7.2f} {check:>9} {updates * ours:8,.0f} {updates * theirs:7,.0f}"
            else:
                line += f" {'':>7} {'':>9} {updates * ours:8,.0f}"
            print(line, flush=True)
    speeds.append(measure().speed)
    speed = sum(speeds) / len(speeds)
    print(f"machine speed {speeds[1]:,.0f} at the end; load average {os.getloadavg()[0]:.2f}")
    print("check: the largest |parameter difference| from snnrl's after a few updates from the same "
          "weights, batches and noise ('no check': the peer leaves the spike penalty out)")
    for name, seconds in zip(("snnrl", "JAX peer"), totals):
        if seconds:
            minutes = seconds / args.jobs / 60
            print(f"floor, {name}'s updates: {seconds:,.0f} CPU-s, {minutes:.1f} min on {args.jobs} cores, "
                  f"{minutes * speed / REFERENCE_SPEED:.1f} normalised min at speed {speed:,.0f} "
                  f"(budget {BUDGET_MINUTES})")


if __name__ == "__main__":
    main()

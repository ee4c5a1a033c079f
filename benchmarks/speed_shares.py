"""Where the machine speed's weights come from (design §8): a full run's process time split
into the parts that snnrl.run.speed times, and this machine's rates of those parts.

    python benchmarks/speed_shares.py --results DIR [--rounds N]

DIR is a full default run's output folder (its metrics.json and evals/). Each part's
seconds in that run are its counts times this machine's seconds per unit, the fastest of
`--rounds` readings of snnrl.run.speed (on a shared machine, the one least slowed by other
work; the medians are printed beside them):

    update_hybrid, update_ddpg   the trainings' updates (metrics.json "training"), per agent
    acting                       the trainings' environment steps x one action at batch 1,
                                 per agent
    pymunk                       the same steps x one control step of their own task
    evaluation                   the evaluation records' steps (evals/: evaluations,
                                 chained, generalisation, fixed-point) and the checks'
                                 (estimated: each training's mean episode length x its
                                 check episodes) x one lockstep step of speed.evaluation_rate

It prints the shares, the predicted process time beside the run's own (the trainings'
wall seconds, and wall x processes), and this machine's rates: what speed.SHARES and
speed.REFERENCE_RATES hold when this machine is the reference (it then reads
REFERENCE_SPEED).
"""

import argparse
import json
import os
import sys
from pathlib import Path
from statistics import median

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from snnrl.results.metrics import row_task  # noqa: E402
from snnrl.blas import single_thread  # noqa: E402
from snnrl.experiments import AGENTS, Protocol  # noqa: E402
from snnrl.run import speed  # noqa: E402
from snnrl.run.formats import load_records  # noqa: E402
from snnrl.tasks import TASKS, trained_tasks  # noqa: E402


@single_thread()
def unit_seconds(rounds):
    """The fastest seconds per unit on this machine over `rounds`: each part of
    snnrl.run.speed, the acting of each agent alone and a control step of each trained
    task; the fastest rates and the median rates of the parts."""
    readings, units = [], {}
    for r in range(rounds):
        rng = np.random.default_rng(r)
        readings.append(speed.measure_rates(rng))
        agents = {kind: speed.learner(kind, rng) for kind in AGENTS}
        for kind, agent in agents.items():
            units.setdefault(f"act {kind}", []).append(1 / speed.acting_rate([agent], rng))
        for task in trained_tasks():
            units.setdefault(f"step {task}", []).append(1 / speed.step_rate(task, rng))
    rates = {p: max(r[p] for r in readings) for p in speed.PARTS}
    medians = {p: median(r[p] for r in readings) for p in speed.PARTS}
    units = {k: min(v) for k, v in units.items()}
    units.update({f"update {kind}": 1 / rates[f"update_{kind}"] for kind in AGENTS})
    units["evaluation step"] = 1 / rates["evaluation"]
    return rates, medians, units


def training_counts(metrics):
    """[(task, agent, env_steps, updates, episodes, wall_s)] of every training of the run."""
    episodes = metrics["config"]["protocol"]["episodes_per_env"]
    rows = []
    for key, entries in metrics.items():
        task = row_task(key)
        if task not in TASKS or not isinstance(entries, dict):
            continue
        for agent, entry in entries.items():
            t = entry.get("training") if isinstance(entry, dict) else None
            if t:
                rows += [(task, agent, s, u, episodes * len(TASKS[task].train), w)
                         for s, u, w in zip(t["env_steps"], t["updates"], t["wall_s"])]
    return rows


def check_steps(task, env_steps, episodes, protocol):
    """A training's check steps: its check episodes at its mean episode length."""
    declared = TASKS[task]
    checks = -(-episodes // protocol.select_every)
    per_check = protocol.select_trials * (len(declared.train) + len(declared.low_starts or ()))
    return checks * per_check * env_steps / episodes


def evaluation_steps(results):
    return sum(int(np.sum(np.array([len(r["path"]) - 1 for env in load_records(path)[0] for r in env])))
               for path in sorted((Path(results) / "evals").glob("*.npz")))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", required=True, help="a full default run's output folder")
    parser.add_argument("--rounds", type=int, default=10, help="readings of the parts (the fastest counts)")
    args = parser.parse_args()
    metrics = json.loads((Path(args.results) / "metrics.json").read_text())
    rates, medians, unit = unit_seconds(args.rounds)
    protocol, parts = Protocol(), dict.fromkeys(speed.PARTS, 0.0)
    trainings = training_counts(metrics)
    checks = 0.0
    for task, agent, steps, updates, episodes, _ in trainings:
        parts[f"update_{agent}"] += updates * unit[f"update {agent}"]
        parts["acting"] += steps * unit[f"act {agent}"]
        parts["pymunk"] += steps * unit[f"step {task}"]
        checks += check_steps(task, steps, episodes, protocol)
    evaluated = evaluation_steps(args.results)
    parts["evaluation"] = (evaluated + checks) * unit["evaluation step"]
    total = sum(parts.values())
    print(f"this machine, the fastest of {args.rounds} readings (load average {os.getloadavg()[0]:.2f}): "
          + ", ".join(f"{p} {r:,.1f}/s" for p, r in rates.items()))
    print("the medians: " + ", ".join(f"{p} {r:,.1f}/s" for p, r in medians.items())
          + f"; at the current constants {speed.combine(medians):,.0f}")
    print("per unit: " + ", ".join(f"{k} {v * 1e3:.3f} ms" for k, v in unit.items()))
    print(f"counts: {len(trainings)} trainings, {sum(t[2] for t in trainings):,} environment steps, "
          f"{sum(t[3] for t in trainings):,} updates, {evaluated:,} evaluation steps, {checks:,.0f} check steps")
    print(f"predicted process seconds: {total:,.0f}; the run's trainings took {sum(t[5] for t in trainings):,.0f} s "
          f"of wall, the run {metrics['wall_s']:,.0f} s x {metrics['config']['jobs']} processes")
    shares = {p: round(s / total, 3) for p, s in parts.items()}
    shares[max(shares, key=shares.get)] += round(1 - sum(shares.values()), 3)   # rounded, summing to 1
    print("SHARES =", {p: round(s, 3) for p, s in shares.items()})
    print("REFERENCE_RATES =", {p: float(f"{r:.4g}") for p, r in rates.items()})
    print(f"the fastest at the current constants: {speed.combine(rates):,.0f}")


if __name__ == "__main__":
    main()

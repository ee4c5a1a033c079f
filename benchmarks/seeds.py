"""How a run's reach intervals narrow with the number of seeds (the seed study).

    python benchmarks/seeds.py [--out results] [--task reach] [--counts 3,5,10]

Not a timing. Reads a run's evaluation records (<out>/evals/<task>-<label>-seed<s>.npz,
e.g. from `python reproduce.py --only reach --seeds 10`) and, for each count k, scores
seeds 0..k-1 as a k-seed run would (snnrl.results.metrics with the same interval generators):
per agent the success with its 95% interval and the interval's width, and hybrid against
DDPG, for the default (stabilised) agents and the paper's algorithm (plain DDPG). At the
run's own seed count the numbers equal its metrics.json. One seed has no interval (snnrl.results.stats).
"""

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from snnrl.experiments import AGENTS, plain_variants  # noqa: E402
from snnrl.run.jobs import job_path  # noqa: E402
from snnrl.results.metrics import comparison_metrics, task_metrics  # noqa: E402
from snnrl.run.formats import load_records  # noqa: E402
from snnrl.results.report import ci  # noqa: E402

PLAIN_LABEL = {agent: label for label, agent in plain_variants().items()}


def seed_runs(out, task, label):
    """Evaluation records of seeds 0, 1, ... of one (task, label), as long as they exist."""
    runs = []
    while (path := job_path(out, "evals", task, label, len(runs))).exists():
        records, extra = load_records(path)
        runs.append({"records": records, "extra": extra})
    return runs


def width(pair):
    return f"{pair[1] - pair[0]:.2f}" if pair else "–"


def score(out, task, k):
    """{table key: (entries per agent, comparison)} of seeds 0..k-1, for the default and the
    plain rows; a key is missing where the run has fewer than k seeds of it."""
    scored = {}
    for key, labels in ((task, {a: a for a in AGENTS}), (f"{task}_plain", PLAIN_LABEL)):
        runs = {(key, agent): seed_runs(out, task, labels[agent])[:k] for agent in AGENTS}
        if all(len(r) == k for r in runs.values()):
            scored[key] = ({agent: task_metrics(runs[(key, agent)], (key, agent)) for agent in AGENTS},
                           comparison_metrics(runs, key))
    return scored


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results", help="the run's output folder")
    parser.add_argument("--task", default="reach", choices=("reach", "transfer"))
    parser.add_argument("--counts", default="3,5,10", help="seed counts, comma-separated")
    args = parser.parse_args()
    counts = [int(c) for c in args.counts.split(",")]
    print(f"| {args.task} | seeds | hybrid | width | DDPG | width | hybrid − DDPG | P(hybrid > DDPG) | verdict |")
    print("|---|---|---|---|---|---|---|---|---|")
    scored = {k: score(args.out, args.task, k) for k in counts}
    for name, key in (("default", args.task), ("plain DDPG", f"{args.task}_plain")):
        for k in counts:
            if key not in scored[k]:
                print(f"| {name} | {k} | (fewer than {k} seeds in {args.out}) |")
                continue
            entries, cmp = scored[k][key]
            cells = []
            for agent in AGENTS:
                e = entries[agent]
                cells += [f"{e['success_mean']:.3f} {ci(e['success_ci'])}".strip(), width(e["success_ci"])]
            print(f"| {name} | {k} | " + " | ".join(cells) +
                  f" | {cmp['difference']:+.3f} {ci(cmp['difference_ci'], sign=True)}".rstrip() +
                  f" | {cmp['p_improvement']:.2f} {ci(cmp['p_improvement_ci'])}".rstrip() + f" | {cmp['verdict']} |")

if __name__ == "__main__":
    main()

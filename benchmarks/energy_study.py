"""The cheapest actor of each kind that solves the task: success against energy per action
over actor sizes (both kinds) and the spiking actor's T, under every accounting of
snnrl.results.energy (design §9).

    python benchmarks/energy_study.py --models energy_models --jobs 2 [--tasks reach,transfer]
        [--seeds 3-5] [--cells spiking-64-5,mlp-64,...] [--phase train|evaluate|report|all]
        [--table docs/energy.md --figure docs/energy_pareto.png]

Not part of the default run, and it chooses no default. On tuning seeds (3-5, never the
reported 0-2) and the validation sets of docs/tuning.md ("How tuning is measured": 30
configurations from seed 777, 5 jittered trials each), never the evaluation environments.
A cell is (kind, hidden width, T): the comparison's spiking agent or its MLP agent, two
hidden layers of the width, the default Protocol otherwise (the critic too). `train` trains
each missing (task, cell, seed) and saves its checkpoint under --models (resumable; cells
in the order given, so a cut-short study has run the first ones); `evaluate` runs each
best-check actor noise-free on the validation set in float and at 8 bits (the spiking actor
by fixed_point.quantise, the MLP by int_mlp.quantise_mlp) with the operation tallies, and
writes `<models>/<task>-<cell>-seed<s>.json`; `report` pools them per (task, cell): success
with its 95% bootstrap interval over seeds and configurations, and energy per action under
every accounting (energy.accountings), as a markdown table and a Pareto figure.
"""

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"     # one BLAS thread: the machine is shared

import argparse                                              # noqa: E402
import io                                                    # noqa: E402
import json                                                  # noqa: E402
import multiprocessing                                       # noqa: E402
import sys                                                   # noqa: E402
import time                                                  # noqa: E402
from concurrent.futures import ProcessPoolExecutor, as_completed  # noqa: E402
from pathlib import Path                                     # noqa: E402
from typing import NamedTuple                                # noqa: E402

import numpy as np                                           # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
from tune import code_version, parse_seeds, say, validation_configs  # noqa: E402
from snnrl import fixed_point as fx                          # noqa: E402
from snnrl import int_mlp                                    # noqa: E402
from snnrl.experiments import AGENTS, COMPARISONS, Protocol, SpikeTally, ablation_protocol, evaluate, train  # noqa: E402
from snnrl.checkpoints import actor_from_checkpoint, save_training  # noqa: E402
from snnrl.files import write_atomic                         # noqa: E402
from snnrl.results import stats                              # noqa: E402
from snnrl.tasks import make_env                             # noqa: E402
from snnrl.results.energy import (ACCOUNTING_WORDS, ACCOUNTINGS, chip_energy, counted_energy,  # noqa: E402
                                  deep_counts, mcu_energy, spiking_counts)

TRIALS = 5    # jittered trials per validation configuration (docs/tuning.md)
# the grid, cheapest-to-train and most informative first: kind-width[-T]
CELLS = ("spiking-64-5", "mlp-64", "mlp-32", "spiking-64-3", "mlp-256", "spiking-256-5",
         "spiking-32-5", "spiking-32-5-p0.5", "spiking-32-5-p2", "spiking-32-5-x50", "spiking-32-5-x80",
         "spiking-32-5-p0.5-x50", "spiking-32-5-p0.5-x80", "mlp-32-x50", "mlp-32-x80", "spiking-128-5", "mlp-128")


def agent_of_kind(kind):
    """The first comparison's agent of `kind` ("spiking": its treatment, "mlp": its baseline)."""
    for name in (COMPARISONS[0].treatment, COMPARISONS[0].baseline):
        if AGENTS[name].kind == kind:
            return name
    raise ValueError(f"the first comparison has no agent of kind {kind!r}")


class Cell(NamedTuple):
    """A cell of the grid: kind, hidden width, T (spiking), spike penalty, pruned share."""
    kind: str
    width: int
    timesteps: int = None
    penalty: float = 0.0
    prune: int = 0


def parse_cell(text):
    """"spiking-64-5" -> Cell("spiking", 64, 5); "mlp-64" -> Cell("mlp", 64). Suffixes:
    "-p<w>" trains with spike_penalty w (spiking only); "-x<k>" evaluates the trained cell
    with the k% smallest-magnitude weights of each layer pruned (no training of its own)."""
    parts = text.split("-")
    try:
        extra = {}
        for part in parts[3 if parts[0] == "spiking" else 2:]:
            if part[:1] == "p" and parts[0] == "spiking":
                extra["penalty"] = float(part[1:])
            elif part[:1] == "x" and 0 < int(part[1:]) < 100:
                extra["prune"] = int(part[1:])
            else:
                raise ValueError(part)
        if parts[0] == "spiking" and len(parts) >= 3:
            return Cell("spiking", int(parts[1]), int(parts[2]), **extra)
        if parts[0] == "mlp" and len(parts) >= 2:
            return Cell("mlp", int(parts[1]), **extra)
    except ValueError:
        pass
    raise argparse.ArgumentTypeError(f"a cell is spiking-<width>-<T>[-p<penalty>][-x<pruned %>] or "
                                     f"mlp-<width>[-x<pruned %>], got {text!r}")


def trained_cell(cell):
    """The cell whose checkpoint `cell` evaluates: itself without the pruning suffix."""
    return "-".join(part for part in cell.split("-") if part[:1] != "x")


def cell_protocol(cell):
    c = parse_cell(cell)
    changes = {"actor_hidden": (c.width, c.width)}
    if c.timesteps:
        changes["timesteps"] = c.timesteps
    if c.penalty:
        changes["ddpg"] = {"spike_penalty": c.penalty}
    return ablation_protocol(Protocol(), changes)


def checkpoint_path(models, task, cell, seed):
    return Path(models) / f"{task}-{trained_cell(cell)}-seed{seed}.npz"


def result_path(models, task, cell, seed):
    return Path(models) / f"{task}-{cell}-seed{seed}.json"


def prune(actor, percent):
    """Zero the `percent`% smallest-magnitude weights of each layer (biases kept): a pruned
    synapse is neither stored nor read (Han et al. 2015, magnitude pruning)."""
    for layer in actor.layers:
        w = layer.weight.data
        w[np.abs(w) < np.percentile(np.abs(w), percent)] = 0.0
    return actor


def fan_outs(actor):
    """Per layer, the nonzero weights of each input neuron (its synapses that cost a read)."""
    return [np.count_nonzero(layer.weight.data, axis=1).tolist() for layer in actor.layers]


def train_job(job):
    task, cell, seed, path = job
    agent, protocol = agent_of_kind(parse_cell(cell).kind), cell_protocol(cell)
    say(f"[{task} {cell} seed {seed}] training")
    result = train(task, agent, seed, protocol)
    save_training(path, result, protocol)
    say(f"[{task} {cell} seed {seed}] trained in {result['wall_s']:.0f} s")
    return job


def run_pool(function, jobs, processes):
    if processes == 1 or len(jobs) <= 1:
        return [function(job) for job in jobs]
    with ProcessPoolExecutor(processes, mp_context=multiprocessing.get_context("fork")) as pool:
        return [f.result() for f in as_completed([pool.submit(function, job) for job in jobs])]


# ---- evaluate: float and 8 bits on the validation set, with the operation tallies ------------

def measure(task, actor, seed):
    """Success per validation configuration and the counts per layer per action."""
    tally = SpikeTally()
    records = evaluate(task, actor, TRIALS, seed, configs=validation_configs(task), tally=tally, together=True)
    return {"success": [[bool(r["success"]) for r in env] for env in records],
            "counts": [c.tolist() for c in tally.per_action()], "actions": tally.actions}


def evaluate_job(job):
    task, cell, seed, path = job
    c = parse_cell(cell)
    actor, _ = actor_from_checkpoint(path, rng=seed)
    if c.prune:
        prune(actor, c.prune)
    out = {"task": task, "cell": cell, "seed": seed, "commit": code_version(), "date": time.strftime("%Y-%m-%d"),
           "float": measure(task, actor, seed), "fan_outs": fan_outs(actor) if c.prune else None}
    if c.kind == "spiking":
        integer = fx.quantise(actor, 8)
        out["int8"] = {**measure(task, integer, seed), "bias_sops": integer.bias_sops()}
    else:
        observations = int_mlp.calibration_observations(task, actor, np.random.default_rng([seed, 8]))
        out["int8"] = measure(task, int_mlp.quantise_mlp(actor, 8, observations), seed)
    write_atomic(result_path(path.parent, task, cell, seed), json.dumps(out))
    say(f"[{task} {cell} seed {seed}] success {np.mean(out['float']['success']):.3f} float, "
        f"{np.mean(out['int8']['success']):.3f} at 8 bits")
    return job


# ---- report: the table and the Pareto figure -------------------------------------------

def cell_counts(cell, task, per_layer, bias_sops=0.0, synapses=None):
    """spiking_counts() or deep_counts() of a cell's counts per layer (mean over seeds);
    `synapses`, a pruned cell's nonzero weights per input neuron per layer (mean over
    seeds): each input's operations are its count times its synapses, not the layer width."""
    c = parse_cell(cell)
    protocol = cell_protocol(cell)
    env = make_env(task)
    if c.kind == "spiking":
        sizes = (2 * env.obs_dim, c.width, c.width, len(per_layer[-1]))
        readout = len(per_layer[-1]) if protocol.decoding == "population" else 0
        counts = spiking_counts(sizes, c.timesteps, per_layer, readout)
        chip = chip_energy(sizes, c.timesteps, [np.asarray(n)[None, :] for n in per_layer], readout, bias_sops)
        counts["chip_J"] = chip["energy_loihi_bias_axons_J"]
        if synapses is not None:   # the chip's figure stays the dense one: an upper bound
            counts["sops"] = float(sum(np.dot(n, f) for n, f in zip(per_layer, synapses)))
            counts["parameters"] = float(sum(np.sum(f) for f in synapses) + sum(sizes[1:]))
        return counts
    sizes = (env.obs_dim, c.width, c.width, env.act_dim)
    counts = deep_counts(sizes, per_layer)
    counts["chip_J"] = mcu_energy(counts)
    if synapses is not None:
        counts["effective_macs"] = float(sum(np.dot(n, f) for n, f in zip(per_layer, synapses)))
        counts["parameters"] = float(sum(np.sum(f) for f in synapses) + sum(sizes[1:]))
    return counts


def summarise_cell(results):
    """One (task, cell) over its seeds: success with its interval, float and 8-bit; energy
    per action under every accounting; the SOPs or effective MACs."""
    task, cell = results[0]["task"], results[0]["cell"]
    row = {"task": task, "cell": cell, "seeds": [r["seed"] for r in results]}
    for precision in ("float", "int8"):
        cells = np.array([[np.mean(env) for env in r[precision]["success"]] for r in results])
        row[f"success_{precision}"] = float(cells.mean())
        row[f"ci_{precision}"] = stats.success_interval(cells, stats.generator("energy", task, cell, precision))
        per_layer = [np.mean([np.asarray(r[precision]["counts"][l]) for r in results], axis=0)
                     for l in range(len(results[0][precision]["counts"]))]
        bias = float(np.mean([r[precision].get("bias_sops", 0.0) for r in results]))
        synapses = None
        if results[0].get("fan_outs"):
            synapses = [np.mean([np.asarray(r["fan_outs"][l]) for r in results], axis=0)
                        for l in range(len(results[0]["fan_outs"]))]
        row[f"counts_{precision}"] = cell_counts(cell, task, per_layer, bias, synapses)
    f, i = row["counts_float"], row["counts_int8"]
    row["ops"] = f["sops"] if f["kind"] == "spiking" else f["effective_macs"]
    for name in ACCOUNTINGS:
        precision, memory = name.split("_")
        row[name] = counted_energy(f if precision == "fp32" else i, precision, memory == "memory")
    row["chip"] = i["chip_J"]
    return row


SOLVED = 0.99   # the success a cheapest actor must reach (the target)
KIND_WORDS = {"spiking": "spiking", "mlp": "deep"}


def label(cell):
    c = parse_cell(cell)
    return (f"{KIND_WORDS[c.kind]} {c.width}-{c.width}" + (f", T={c.timesteps}" if c.timesteps else "")
            + (f", penalty {c.penalty:g}" if c.penalty else "") + (f", {c.prune}% pruned" if c.prune else ""))


def interval_text(ci):
    return f"[{ci[0]:.2f}, {ci[1]:.2f}]" if ci else ""


def accounting_columns():
    """(key, heading, success key) of each accounting: fp32 rows judged by the float
    actor's success, 8-bit and chip rows by the 8-bit actor's."""
    cols = [(name, ACCOUNTING_WORDS[name], "success_float" if name.startswith("fp32") else "success_int8")
            for name in ACCOUNTINGS]
    return cols + [("chip", "Loihi (spiking) / microcontroller (deep)", "success_int8")]


def cheapest(rows, task, kind, key, success_key):
    """The row of `kind` on `task` with the least energy under `key` among those that solve it."""
    solved = [r for r in rows if r["task"] == task and parse_cell(r["cell"])[0] == kind and r[success_key] >= SOLVED]
    return min(solved, key=lambda r: r[key]) if solved else None


def write_report(rows, missing, args, argv):
    """The markdown table (--table) and the Pareto figure (--figure), or the table on stdout."""
    cols = accounting_columns()
    lines = ["| task | actor | success (float) | success (8 bits) | SOPs / effective MACs | "
             + " | ".join(f"{h}, nJ" for _, h, _ in cols) + " |", "|" + "---|" * (5 + len(cols))]
    for r in rows:
        lines.append(f"| {r['task']} | {label(r['cell'])} | {r['success_float']:.3f} {interval_text(r['ci_float'])} | "
                     f"{r['success_int8']:.3f} {interval_text(r['ci_int8'])} | {r['ops']:,.0f} | "
                     + " | ".join(f"{r[k] * 1e9:,.1f}" for k, _, _ in cols) + " |")
    lines += ["", f"**The cheapest actor of each kind that solves the task** (success >= {SOLVED} on the "
              "validation set; under each accounting):", ""]
    for task in sorted({r["task"] for r in rows}):
        for key, heading, success_key in cols:
            best = {kind: cheapest(rows, task, kind, key, success_key) for kind in ("spiking", "mlp")}
            text = "; ".join(f"{KIND_WORDS[k]}: " + (f"{label(b['cell'])}, {b[key] * 1e9:,.1f} nJ" if b else "none")
                             for k, b in best.items())
            if all(best.values()):
                ratio = best["spiking"][key] / best["mlp"][key]
                ops = best["spiking"]["ops"] / best["mlp"]["ops"]
                text += f"; spiking / deep {ratio:.2f} (SOPs / effective MACs {ops:.2f})"
            lines.append(f"- {task}, {heading}: {text}.")
    if missing:
        lines += ["", "Cells not run (or not all seeds): " + ", ".join(missing) + "."]
    table = "\n".join(lines) + "\n"
    if args.table:   # between the markers of an existing file, or a new file of the table alone
        text = Path(args.table).read_text() if Path(args.table).exists() else f"{TABLE_START}\n{TABLE_END}\n"
        head, rest = text.split(TABLE_START, 1)
        write_atomic(args.table, f"{head}{TABLE_START}\n\n{table}\n{TABLE_END}{rest.split(TABLE_END, 1)[1]}")
    else:
        print(table)
    if args.figure:
        pareto(rows, cols, args.figure)


TABLE_START, TABLE_END = "<!-- energy_study:start -->", "<!-- energy_study:end -->"   # what --table rewrites


def frontier(rows, r, key, success_key):
    """Whether no other cell of r's task and kind is at least as cheap and as successful."""
    group = [o for o in rows if o["task"] == r["task"] and parse_cell(o["cell"]).kind == parse_cell(r["cell"]).kind]
    return not any(o is not r and o[key] <= r[key] and o[success_key] >= r[success_key]
                   and (o[key], o[success_key]) != (r[key], r[success_key]) for o in group)


def short_label(cell):
    """"32, T5, p0.5, x50": a cell's label in the figure."""
    c = parse_cell(cell)
    return ", ".join([str(c.width)] + ([f"T{c.timesteps}"] if c.timesteps else [])
                     + ([f"p{c.penalty:g}"] if c.penalty else []) + ([f"x{c.prune}"] if c.prune else []))


def pareto(rows, cols, path):
    """Success against energy per action, one panel per accounting, both kinds, both tasks."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter
    fig, grid = plt.subplots(2, 3, figsize=(12, 7.5))
    axes, spare = grid.flat[:len(cols)], grid.flat[len(cols):]
    colors = {"spiking": "tab:blue", "mlp": "tab:orange"}
    markers = {"reach": "o", "transfer": "s"}
    for ax, (key, heading, success_key) in zip(axes, cols):
        for r in rows:
            kind = parse_cell(r["cell"])[0]
            ax.scatter(r[key] * 1e9, r[success_key], color=colors[kind], marker=markers.get(r["task"], "^"),
                       label=f"{r['task']}, {KIND_WORDS[kind]}")
            if frontier(rows, r, key, success_key):   # the cells no other of its group beats: named
                ax.annotate(short_label(r["cell"]), (r[key] * 1e9, r[success_key]), fontsize=6,
                            xytext=(3, -8 if kind == "mlp" else 3), textcoords="offset points",
                            color=colors[kind])
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("nJ per action")
        ax.set_ylabel("success (validation set" + (", 8 bits)" if success_key == "success_int8" else ", float)"))
        ax.set_title(heading, fontsize=8)
        ax.axhline(SOLVED, color="grey", lw=0.5, ls="--")
    handles = {h.get_label(): h for ax in axes for h in ax.collections}
    for ax in spare:
        ax.axis("off")
    (spare[0] if len(spare) else axes[-1]).legend(handles.values(), handles.keys(), fontsize=9, loc="center",
                                                   title="named: the cheapest cells\nfor their success "
                                                         "(p: spike penalty,\nx: % of weights pruned)",
                                                   title_fontsize=8)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    write_atomic(path, buffer.getvalue())


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--models", required=True, help="folder of the checkpoints and cell results")
    parser.add_argument("--tasks", default="reach,transfer")
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("3-5"))
    parser.add_argument("--cells", default=",".join(CELLS))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--phase", choices=("train", "evaluate", "report", "all"), default="all")
    parser.add_argument("--table", default=None, help="markdown table to write (report)")
    parser.add_argument("--figure", default=None, help="Pareto figure to write (report)")
    args = parser.parse_args(argv)
    if any(s < 3 for s in args.seeds):
        parser.error("seeds 0-2 are the reported seeds; the study runs on tuning seeds (3 and up)")
    tasks, cells = args.tasks.split(","), args.cells.split(",")
    for cell in cells:
        parse_cell(cell)
    Path(args.models).mkdir(parents=True, exist_ok=True)
    if args.phase in ("train", "all"):
        trained = list(dict.fromkeys(trained_cell(c) for c in cells))
        jobs = [(t, c, s, checkpoint_path(args.models, t, c, s)) for c in trained for s in args.seeds
                for t in tasks]
        jobs = [j for j in jobs if not j[3].exists()]
        say(f"[study] {len(jobs)} trainings on {args.jobs} processes ({code_version()})")
        run_pool(train_job, jobs, args.jobs)
    if args.phase in ("evaluate", "all"):
        jobs = [(t, c, s, checkpoint_path(args.models, t, c, s)) for c in cells for s in args.seeds
                for t in tasks]
        jobs = [j for j in jobs if j[3].exists() and not result_path(args.models, *j[:3]).exists()]
        say(f"[study] {len(jobs)} evaluations on {args.jobs} processes")
        run_pool(evaluate_job, jobs, args.jobs)
    if args.phase in ("report", "all"):
        rows, missing = [], []
        for task in tasks:
            for cell in cells:
                found = [result_path(args.models, task, cell, s) for s in args.seeds]
                results = [json.loads(p.read_text()) for p in found if p.exists()]
                if len(results) < len(args.seeds):
                    missing.append(f"{task} {cell} ({len(results)} of {len(args.seeds)} seeds)")
                if results:
                    rows.append(summarise_cell(results))
        write_report(rows, missing, args, sys.argv)


if __name__ == "__main__":
    main()

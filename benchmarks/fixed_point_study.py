"""Do trained policies survive a chip's precision? Success of hybrid agents at float and at
8, 6 and 4-bit integer weights (snnrl.fixed_point), with the spike mismatch and the energy
per action on Loihi's figures from the integer actor's own spikes.

    python benchmarks/fixed_point_study.py --tasks reach,transfer --seeds 3-5 --bits 8,6,4 \\
        --models fx_models [--scales pow2,max] [--percentile 100] [--frac-bits 6] [--finetune 8]

Not a timing. On tuning seeds and the validation sets of docs/tuning.md ("How tuning is
measured": 30 configurations from seed 777, each box 5 cm or more from every training and
evaluation box, 5 jittered trials each), never the reported seeds 0-2 or the evaluation
environments. Each (task, seed) loads `<models>/<task>-hybrid-seed<s>.npz`, a training
checkpoint (snnrl.checkpoints.save_training), and trains and saves it first if it is missing
(the default Protocol: minutes per training). Its best-check actor is evaluated in float,
then quantised at each bit width and scale (`fixed_point.quantise(..., compare=True)`) and
evaluated on the same trials (the same evaluation seed): success, execution time, the
fraction of hidden and output spike decisions that differ from the float actor's on the
states the integer actor visits, and Loihi's energy per action (23.6 pJ per synaptic op,
81 pJ per neuron update) from those spikes. `--finetune N` also measures the remedy
fixed_point.finetune (N rounds of quantisation-aware distillation on the training
configurations) at every bit width that loses more than 0.02 of success on a seed.
"""

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"     # one BLAS thread: the machine is shared

import argparse                                              # noqa: E402
import json                                                  # noqa: E402
import sys                                                   # noqa: E402
import time                                                  # noqa: E402
from pathlib import Path                                     # noqa: E402

import numpy as np                                           # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
from tune import QUICK, parse_seeds, validation_configs     # noqa: E402
from snnrl import fixed_point as fx                          # noqa: E402
from snnrl.results.energy import chip_energy                 # noqa: E402
from snnrl.experiments import Protocol, SpikeTally, ablation_protocol, evaluate, summarise, train  # noqa: E402
from snnrl.checkpoints import actor_from_checkpoint, save_training                            # noqa: E402

TOLERANCE = 0.02     # a bit width that loses more success than this gets the remedy (--tolerance)


def checkpoint(models, task, seed, quick):
    """The checkpoint of (task, seed), trained and saved first if missing."""
    path = Path(models) / f"{task}-hybrid-seed{seed}.npz"
    if not path.exists():
        protocol = Protocol()
        if quick:
            protocol = ablation_protocol(protocol, {**QUICK, "episodes_per_env": 1})
        print(f"[{task} seed {seed}] training ({path} missing)", flush=True)
        path.parent.mkdir(parents=True, exist_ok=True)
        save_training(path, train(task, "hybrid", seed, protocol), protocol)
    return path


def measure(task, actor, configs, trials, seed):
    """Success, time, spike mismatch and energy per action of one actor (float or integer)."""
    tally = SpikeTally()
    start = time.perf_counter()
    results = evaluate(task, actor, trials, seed, configs=configs, tally=tally, together=True)
    entry = summarise(results)
    per_action = [c[None, :] for c in tally.per_action()]
    integer = isinstance(actor, fx.IntegerActor)
    readout = actor.act_dim * actor.population if actor.decoding == "population" else 0
    sizes = (2 * actor.obs_dim,) + tuple(actor.hidden) + (actor.act_dim * actor.population,)
    energy = chip_energy(sizes, actor.timesteps, per_action, readout, actor.bias_sops() if integer else 0.0)
    mismatch = actor.mismatch.summary() if integer else {"overall": 0.0, "per_layer": None}
    return {"success": entry["success_mean"], "time": entry["time_mean"],
            "mismatch": mismatch["overall"], "mismatch_layers": mismatch["per_layer"],
            "loihi_nJ": energy["energy_loihi_J"] * 1e9,
            "loihi_bias_axons_nJ": energy["energy_loihi_bias_axons_J"] * 1e9,
            "sops": energy["sops"], "saturations": actor.total_saturations if integer else 0,
            "seconds": time.perf_counter() - start}


def study(args):
    rows = []
    for task in args.tasks:
        configs = validation_configs(task)[:args.configs]
        for seed in args.seeds:
            actor, _ = actor_from_checkpoint(checkpoint(args.models, task, seed, args.quick), "best", rng=seed)
            variants = [("float", None, None, actor)]
            variants += [(scale, bits, None, fx.quantise(actor, bits, scale, args.percentile, args.frac_bits,
                                                          compare=True))
                         for scale in args.scales for bits in args.bits]
            base = None
            for scale, bits, remedy, a in variants:
                row = {"task": task, "seed": seed, "scale": scale, "bits": bits, "remedy": remedy,
                       **measure(task, a, configs, args.trials, seed)}
                base = row["success"] if bits is None else base
                rows.append(row)
                say(row)
                if args.finetune and bits is not None and base - row["success"] > args.tolerance:
                    tuned = fx.finetune(actor, task, bits, rounds=args.finetune, scale=scale,
                                        percentile=args.percentile, frac_bits=args.frac_bits,
                                        rng=np.random.default_rng([seed, bits]))
                    q = fx.quantise(tuned, bits, scale, args.percentile, args.frac_bits, compare=True)
                    q.source = actor      # the mismatch against the original float actor
                    row = {"task": task, "seed": seed, "scale": scale, "bits": bits,
                           "remedy": f"finetune {args.finetune}", **measure(task, q, configs, args.trials, seed)}
                    rows.append(row)
                    say(row)
    return rows


def say(row):
    what = "float" if row["bits"] is None else f"{row['bits']} bits {row['scale']}"
    what += f" + {row['remedy']}" if row["remedy"] else ""
    time_text = "–" if row["time"] is None else f"{row['time']:.2f} s"
    print(f"[{row['task']} seed {row['seed']}] {what}: success {row['success']:.3f}, time {time_text}, "
          f"mismatch {row['mismatch']:.4f}, Loihi {row['loihi_nJ']:,.0f} nJ/action, "
          f"saturations {row['saturations']}, {row['seconds']:.0f} s", flush=True)


def table(rows):
    """One line per (task, scale, bits, remedy): the mean over seeds (and each seed's success)."""
    keys = []
    for r in rows:
        key = (r["task"], r["scale"], r["bits"], r["remedy"])
        if key not in keys:
            keys.append(key)
    lines = ["| task | precision | success (per seed) | Δ vs float | time (s) | spike mismatch | "
             "Loihi nJ/action (+ bias axons) |", "|---|---|---|---|---|---|---|"]
    for task, scale, bits, remedy in keys:
        group = [r for r in rows if (r["task"], r["scale"], r["bits"], r["remedy"]) == (task, scale, bits, remedy)]
        floats = {r["seed"]: r["success"] for r in rows if r["task"] == task and r["bits"] is None}
        success = np.mean([r["success"] for r in group])
        delta = np.mean([r["success"] - floats[r["seed"]] for r in group])
        times = [r["time"] for r in group if r["time"] is not None]
        name = "float32" if bits is None else f"{bits} bits, {scale}" + (f", {remedy}" if remedy else "")
        per_seed = ", ".join(f"{r['success']:.2f}" for r in group)
        lines.append(f"| {task} | {name} | {success:.3f} ({per_seed}) | "
                     f"{delta:+.3f} | {np.mean(times) if times else float('nan'):.2f} | "
                     f"{np.mean([r['mismatch'] for r in group]):.4f} | "
                     f"{np.mean([r['loihi_nJ'] for r in group]):,.0f} "
                     f"({np.mean([r['loihi_bias_axons_nJ'] for r in group]):,.0f}) |")
    return "\n".join(lines)


def parse_list(kind):
    def parse(text):
        try:
            return [kind(v) for v in text.split(",") if v]
        except ValueError:
            raise argparse.ArgumentTypeError(f"a comma-separated list, got {text!r}") from None
    return parse


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=parse_list(str), default=["reach", "transfer"])
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("3-5"),
                        help="tuning seeds (default 3-5); never the reported 0-2")
    parser.add_argument("--bits", type=parse_list(int), default=[8, 6, 4])
    parser.add_argument("--scales", type=parse_list(str), default=["pow2"], help="pow2 and/or max")
    parser.add_argument("--percentile", type=float, default=100.0, help="the |W| percentile set to the top level")
    parser.add_argument("--frac-bits", type=int, default=fx.LOIHI_FRAC_BITS,
                        help=f"state bits below a weight unit (default Loihi's {fx.LOIHI_FRAC_BITS})")
    parser.add_argument("--models", default="fx_models", help="folder of the training checkpoints")
    parser.add_argument("--configs", type=int, default=30, help="validation configurations (default 30)")
    parser.add_argument("--trials", type=int, default=5, help="jittered trials per configuration (default 5)")
    parser.add_argument("--finetune", type=int, default=0, metavar="ROUNDS",
                        help="remedy: fixed_point.finetune rounds where a bit width loses > 0.02")
    parser.add_argument("--tolerance", type=float, default=TOLERANCE,
                        help=f"the success loss that calls for the remedy (default {TOLERANCE})")
    parser.add_argument("--json", help="also write every row to this JSON file")
    parser.add_argument("--quick", action="store_true", help="tiny trainings, for the smoke test")
    args = parser.parse_args(argv)
    bad = [t for t in args.tasks if t not in ("reach", "transfer")] + \
        [s for s in args.scales if s not in fx.SCALES] + [b for b in args.bits if not 2 <= b <= 16]
    if bad:
        parser.error(f"unknown tasks, scales or bits: {bad} (tasks reach, transfer; scales "
                     f"{', '.join(fx.SCALES)}; bits 2-16)")
    if min(args.seeds) < 3:
        print("warning: seeds 0-2 are the reported ones; measuring on them is choosing on the test set")
    start = time.perf_counter()
    rows = study(args)
    print(f"\n{args.trials} trials x {args.configs} validation configurations, best-check actors, "
          f"seeds {', '.join(map(str, args.seeds))}, F = {args.frac_bits}, percentile {args.percentile:g}; "
          f"{(time.perf_counter() - start) / 60:.1f} min\n")
    print(table(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""metrics.json and REPORT.md from a run's evaluation records (SPEC §8).

The numbers come only from the records; the paper's numbers stand beside them for
comparison, and the text states what the numbers are, nothing more.
"""

import json
import os

import numpy as np

from snnrl.energy import deep_energy, energy_table, spiking_energy
from snnrl.experiments import AGENTS, summarise
from snnrl.files import write_atomic
from snnrl.tasks import make_env

PAPER = {  # Tables 1 and 2 of the paper: (mean, std)
    "reach": {"hybrid": {"success": (0.974, 0.040), "time": (1.710, 0.380)},
              "ddpg": {"success": (0.582, 0.039), "time": (0.650, 0.020)}},
    "transfer": {"hybrid": {"success": (0.780, 0.039), "time": (1.140, 0.630)},
                 "ddpg": {"success": (0.480, 0.270), "time": (1.170, 0.830)}},
}
TABLE_TASKS = ("reach", "transfer", "end_to_end", "chained")
AGENT_NAMES = {"hybrid": "Hybrid DDPG", "ddpg": "DDPG"}


def merge_seeds(seed_results):
    """Records of several seeds joined per evaluation environment."""
    return [sum((seed[e] for seed in seed_results), []) for e in range(len(seed_results[0]))]


def task_metrics(runs):
    """runs: list over seeds of {"records", "extra", "train"} -> the SPEC §8 entry."""
    metrics = summarise(merge_seeds([r["records"] for r in runs]))
    metrics["seed_success"] = [summarise(r["records"])["success_mean"] for r in runs]
    finals = [r["extra"].get("final") for r in runs if r["extra"].get("final")]
    if finals:
        metrics["final_checkpoint"] = {
            "success_mean": float(np.mean([f["success_mean"] for f in finals])),
            "seed_success": [f["success_mean"] for f in finals]}
    trains = [r["train"] for r in runs if r.get("train")]
    if trains:
        metrics["training"] = {k: [t[k] for t in trains]
                               for k in ("wall_s", "env_steps", "updates", "best_episode", "best_check")}
        metrics["training"]["best_low_start_check"] = [t["best_low_start_check"] for t in trains]
    return metrics


def energy_metrics(runs, protocol):
    """Energy per action on the reach evaluation (SPEC §9), both actors."""
    env = make_env("reach")
    hybrid_runs = [r for r in runs.get(("reach", "hybrid"), []) if r["extra"].get("spikes_per_action")]
    if not hybrid_runs:
        return None
    per_layer = [np.mean([np.asarray(r["extra"]["spikes_per_action"][l]) for r in hybrid_runs], axis=0)
                 for l in range(len(hybrid_runs[0]["extra"]["spikes_per_action"]))]
    n_out = len(per_layer[-1])   # act_dim x the population per action (1 for rate decoding)
    sizes = (2 * env.obs_dim,) + tuple(protocol.actor_hidden) + (n_out,)
    readout = n_out if protocol.decoding == "population" else 0   # one MAC per output neuron
    hybrid = spiking_energy(sizes, protocol.timesteps, [c[None, :] for c in per_layer], readout)
    ddpg = deep_energy((env.obs_dim,) + tuple(protocol.actor_hidden) + (env.act_dim,))
    return energy_table(hybrid, ddpg)


def build_metrics(runs, protocol, config, wall_s, machine_speed=None):
    """runs: {(task, agent): [per-seed run dicts]} -> the metrics.json dict (SPEC §8).
    machine_speed: reach control steps/s on one core (reproduce.machine_speed)."""
    metrics = {"config": config, "wall_s": wall_s}
    if machine_speed:
        metrics["machine_speed"] = machine_speed
    for task in TABLE_TASKS:
        entries = {agent: task_metrics(runs[(task, agent)]) for agent in AGENTS if runs.get((task, agent))}
        if entries:
            metrics[task] = entries
    energy = energy_metrics(runs, protocol)
    if energy:
        metrics["energy"] = energy
    return metrics


def ablation_metrics(runs, ablations):
    """{(task, label, seed): run} of the ABLATIONS variants -> {task: {label: entry}}."""
    out = {}
    for label, (agent, changes) in ablations.items():
        for task in sorted({k[0] for k in runs if k[1] == label}):
            seeds = [runs[k] for k in sorted(runs) if k[:2] == (task, label)]
            entry = task_metrics(seeds)
            entry["agent"], entry["changes"] = agent, {k: str(v) for k, v in changes.items()}
            out.setdefault(task, {})[label] = entry
    return out


def ablations_section(metrics):
    rows = ["| task | variant | agent | changes | success | time (s) | per seed |",
            "|---|---|---|---|---|---|---|"]
    for task, entries in metrics.get("ablations", {}).items():
        main = metrics.get(task, {})
        for label, e in list(main.items()) + list(entries.items()):
            changes = ", ".join(f"{k}={v}" for k, v in e.get("changes", {}).items()) or "(the main run)"
            rows.append(f"| {task} | {label} | {e.get('agent', label)} | {changes} | "
                        f"{pm(e['success_mean'], e['success_std'])} | {pm(e['time_mean'], e['time_std'])} | "
                        f"{', '.join(f'{x:.2f}' for x in e['seed_success'])} |")
    return "\n".join(rows) + "\n"


def write_metrics(path, metrics):
    write_atomic(path, json.dumps(metrics, indent=1, default=float) + "\n")


# ---- REPORT.md ----------------------------------------------------------------------

def pm(mean, std, digits=3):
    if mean is None:
        return "n/a"
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def results_tables(metrics):
    """The paper-format tables (μ ± σ over the 10 evaluation environments) as Markdown."""
    lines = []
    captions = {"reach": "Table 1, box reach (50 trials × 10 environments)",
                "transfer": "Table 2, box transfer (17 trials × 10 environments)",
                "end_to_end": "End-to-end (§5.3; the paper reports that it fails, Fig. 11)",
                "chained": "Chained reach → scripted grasp → transfer (beyond the paper)"}
    for task in TABLE_TASKS:
        if task not in metrics:
            continue
        lines += [f"**{captions[task]}**", "",
                  "| | success, Hybrid DDPG | success, DDPG | time (s), Hybrid DDPG | time (s), DDPG |",
                  "|---|---|---|---|---|"]
        if task in PAPER:
            p = PAPER[task]
            lines.append("| paper | " + " | ".join(
                [pm(*p[a]["success"]) for a in AGENTS] + [pm(*p[a]["time"]) for a in AGENTS]) + " |")
        m = metrics[task]

        def cell(agent, key):
            e = m.get(agent)
            return pm(e[f"{key}_mean"], e[f"{key}_std"]) if e else "not run"
        lines.append("| snnrl, best check | " + " | ".join(
            [cell(a, "success") for a in AGENTS] + [cell(a, "time") for a in AGENTS]) + " |")
        finals = [m[a]["final_checkpoint"]["success_mean"] if m.get(a, {}).get("final_checkpoint") else None
                  for a in AGENTS]
        if any(f is not None for f in finals):
            lines.append("| snnrl, final weights | " + " | ".join(
                "n/a" if f is None else f"{f:.3f}" for f in finals) + " | | |")
        seeds = [m[a]["seed_success"] if a in m else [] for a in AGENTS]
        lines.append("| snnrl, per seed | " + " | ".join(
            ", ".join(f"{s:.2f}" for s in ss) or "n/a" for ss in seeds) + " | | |")
        lines.append("")
    return "\n".join(lines)


def redone_section(redone):
    """The jobs redone because their file could not be read (snnrl.jobs.reuse)."""
    return ["## Files redone", "", "These files could not be read back; each was kept aside under the "
            "name given and its job was done again:", "",
            "| job | file | what was wrong | kept as |", "|---|---|---|---|",
            *[f"| {r['job']} | `{r['path']}` | {r['reason']} | `{os.path.basename(r['kept_as'])}` |"
              for r in redone], ""]


def energy_section(metrics):
    e = metrics.get("energy")
    if not e:
        return "No hybrid reach evaluation in this run: no energy estimate.\n"
    h, d = e["hybrid"], e["ddpg"]
    rates = ", ".join(f"{r:.3f}" for r in h["firing_rate"])
    return "\n".join([
        "| per action (reach evaluation) | Hybrid DDPG (spiking actor) | DDPG (deep actor) |",
        "|---|---|---|",
        f"| synaptic ops (accumulates) | {h['sops']:.0f} | – |",
        f"| neuron updates | {h['neuron_updates']:.0f} | – |",
        f"| multiply-accumulates | {h['readout_macs']:.0f} | {d['macs']:.0f} |",
        f"| energy, 45 nm CMOS (0.9 pJ/AC, 4.6 pJ/MAC) | {h['energy_45nm_J'] * 1e9:.2f} nJ | "
        f"{d['energy_45nm_J'] * 1e9:.2f} nJ |",
        f"| energy, Loihi (23.6 pJ/SOP, 81 pJ/neuron update) | {h['energy_loihi_J'] * 1e9:.2f} nJ | – |",
        "",
        f"Mean firing rate per layer, input first: {rates}. Ratio hybrid / DDPG on the 45 nm "
        f"figures: {e['ratio_45nm']:.3f}.", ""])


def training_section(metrics):
    lines = ["| task | agent | env steps | updates | wall (s) | episode of the best check | "
             "its low-start check |", "|---|---|---|---|---|---|---|"]
    for task in ("reach", "transfer", "end_to_end"):
        for agent in AGENTS:
            t = metrics.get(task, {}).get(agent, {}).get("training")
            if t:
                lines.append(f"| {task} | {agent} | {', '.join(map(str, t['env_steps']))} | "
                             f"{', '.join(map(str, t['updates']))} | "
                             f"{', '.join(f'{w:.0f}' for w in t['wall_s'])} | "
                             f"{', '.join(map(str, t['best_episode']))} | "
                             f"{low_start_text(t['best_low_start_check'])} |")
    return "\n".join(lines) + "\n"


def low_start_text(values):
    if not values or None in values:
        return "–"
    return ", ".join(f"{v:.2f}" for v in values)


def reproducibility_text(blas):
    """What the numbers are reproducible against (snnrl.blas)."""
    ran = (f"This run's BLAS: {blas['library']}, kernel {blas['kernel'] or 'unknown'}, "
           f"{blas['threads'] or 'unknown'} thread(s) per process. ") if blas else ""
    return (ran + "Bit for bit: the same seeds and settings on the same machine and BLAS give the same "
            "numbers, whatever --jobs (every process trains on one BLAS thread). Not bit for bit: on "
            "another CPU or BLAS kernel the float32 products round differently and the trainings "
            "diverge; the confidence intervals are for that spread.")


def write_report(path, metrics, figures, command):
    cfg = metrics["config"]
    text = "\n".join([
        "# snnrl results", "",
        f"Produced by `{command}` in {metrics['wall_s'] / 60:.1f} min of wall time"
        + (f", on a machine that steps reach at {metrics['machine_speed']:,.0f} control steps/s on "
           "one core (benchmarks/bench_world.py; wall times scale with it)"
           if metrics.get("machine_speed") else "") + ". "
        f"Seeds: {', '.join(map(str, cfg['seeds']))}. Every number below is computed from this "
        "run's evaluation records (metrics.json); the paper's numbers are quoted beside them.", "",
        "Success: mean over trials and seeds per evaluation environment, then μ ± σ over the 10 "
        "environments (the paper's format). Time: simulated seconds from the episode's start to "
        "success, μ ± σ over successful trials (SPEC §2.8). \"best check\" evaluates, per seed, the "
        "weights of the best noise-free check on the training environments during training (as "
        "Tang et al. did; in reach, ties go to the better check on low starts over the training "
        "boxes, configs.LOW_STARTS); \"final weights\" the weights at the end of training.", "",
        results_tables(metrics),
        *(["## Ablations", "", "Variants trained with the same budget and seeds "
            "(`reproduce.py --ablations`); \"plain\" is DDPG without the TD3 stabilisers.", "",
            ablations_section(metrics)] if metrics.get("ablations") else []),
        *(redone_section(metrics["redone"]) if metrics.get("redone") else []),
        "## Energy per action (SPEC §9)", "", energy_section(metrics),
        "## Training", "",
        f"Budget: {cfg['protocol']['episodes_per_env']} episodes per training environment "
        "(reach 2 environments, transfer and end-to-end 4).", "",
        training_section(metrics),
        "## Configuration", "",
        reproducibility_text(cfg.get("blas")), "",
        "```json", json.dumps(cfg, indent=1), "```", "",
        "## Figures", "",
        *[f"- `{os.path.basename(f)}`" for f in figures], ""])
    write_atomic(path, text)

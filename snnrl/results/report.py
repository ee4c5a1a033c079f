"""REPORT.md and README's Results section from metrics.json (snnrl.results.metrics; design §8, §13).

The numbers come only from the run's records; the paper's numbers stand beside them
for comparison, and the generated sentences state what the intervals show, no more.
"""

import json
import os

from snnrl.experiments import AGENTS, COMPARISONS
from snnrl.files import write_atomic
from snnrl.results.energy_tables import energy_aware_section, energy_section, like_for_like_section
from snnrl.results.metrics import BUDGET_MINUTES, REFERENCE_SPEED, row_task, table_keys
from snnrl.results.tables import (  # noqa: F401  (ONE_SEED, comparison_sentence: importable from here)
    ONE_SEED, ci, comparison_section, comparison_sentence, entry, seeds_text, table_rows, task_table)
from snnrl.tasks import TASKS


def generalisation_section(metrics):
    """The best-check actors away from the 10 evaluation environments (design §13)."""
    g = metrics.get("generalisation")
    if not g:
        return []
    some = next(iter(next(iter(g.values())).values()))
    lines = [f"**Generalisation: {some['configs']} configurations over the whole workspace × "
             f"{some['trials']} trial{'s' * (some['trials'] != 1)} (design §13)**", "",
             "| task | agent | the 10 evaluation environments | whole workspace | low starts |",
             "|---|---|---|---|---|"]
    def success(e):
        return f"{e['success_mean']:.3f} {ci(e.get('success_ci'))}".strip() if e else "n/a"

    for task, agents in g.items():
        for agent, e in agents.items():
            low = e.get("low_start")
            cells = [task, agent, success(metrics.get(task, {}).get(agent)), success(e),
                     f"{success(low)} ({low['configs']})" if low else "–"]
            lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Low starts: the gripper starts low for how far it is to the side of the box "
              "(D_y < D_x / 2), an approach the two training starts do not show.", ""]
    return lines


def ablations_section(metrics):
    rows = ["| task | variant | agent | changes | success | time (s) | per seed |",
            "|---|---|---|---|---|---|---|"]
    for task, entries in metrics.get("ablations", {}).items():
        main = metrics.get(task, {})
        for label, e in list(main.items()) + list(entries.items()):
            changes = ", ".join(f"{k}={v}" for k, v in e.get("changes", {}).items()) or "(the main run)"
            rows.append(f"| {task} | {label} | {e.get('agent', label)} | {changes} | "
                        f"{entry(e, 'success')} | {entry(e, 'time')} | {seeds_text(e)} |")
    return "\n".join(rows) + "\n"


def redone_section(redone):
    """The jobs redone because their file could not be reused (snnrl.run.jobs.reuse)."""
    return ["## Files set aside", "", "These files could not be reused (damaged, or made under other "
            "settings); none was written over: each was kept aside under the name given and its job "
            "was done again:", "",
            "| job | file | what was wrong | kept as |", "|---|---|---|---|",
            *[f"| {r['job']} | `{r['path']}` | {r['reason']} | `{os.path.basename(r['kept_as'])}` |"
              for r in redone], ""]


def fixed_point_section(metrics):
    """The table "At the chip's precision": the hybrid actors in integers (design §15)."""
    fixed = metrics.get("fixed_point")
    if not fixed:
        return []
    lines = ["**At the chip's precision: the hybrid actors in integer arithmetic (design §15)**", "",
             "| task | weights | success | − float | time (s) | spike mismatch | Loihi nJ/action |",
             "|---|---|---|---|---|---|---|"]
    for task, widths in fixed.items():
        for width, e in widths.items():
            energy = e.get("energy")
            nj = "–" if not energy else f"{energy['energy_loihi_J'] * 1e9:,.0f}" + (
                f" (+ bias axons {energy['energy_loihi_bias_axons_J'] * 1e9:,.0f})" if energy["bias_sops"] else "")
            diff = f"{e['difference']:+.3f} {ci(e.get('difference_ci'), 3, sign=True)}".strip() \
                if "difference" in e else "–"
            time = "–" if e.get("time_mean") is None else f"{e['time_mean']:.2f} {ci(e.get('time_ci'))}".strip()
            lines.append(f"| {task} | {'float32' if width == 'float' else width + ' bits'} | "
                         f"{e.get('success_mean', float('nan')):.3f} {ci(e.get('success_ci'))}".rstrip()
                         + f" | {diff} | {time} | "
                         f"{e['spike_mismatch']:.4f} | {nj} |")
    lines += ["", "Each bit width quantises the best-check actors' weights and biases per layer to that "
              "many bits on a power-of-two scale (Loihi's weight exponent), states in 24-bit integers with "
              "6 bits below a weight unit (Loihi's), decays as 12-bit fractions rounded toward zero; the "
              "same evaluation environments and trials, noise-free. − float: success minus the float "
              "actor's, paired by seed and environment. Spike mismatch: the fraction of hidden and output "
              "spike decisions that differ from the float actor's fed the same input spikes, on the states "
              "the integer actor visits. Loihi nJ/action: 23.6 pJ per synaptic op and 81 pJ per neuron "
              "update from the actor's own spikes; the bias axons add what a chip spends to feed our bias "
              "as always-on inputs (–: the chained evaluation keeps no spike counts of the float actors).",
              "", precision_sentence(fixed), "", *mlp_precision_text(metrics)]
    return lines


def mlp_precision_text(metrics):
    """One line per MLP agent evaluated at 8 bits (snnrl.int_mlp): its success per task."""
    lines = []
    for agent, tasks in (metrics.get("fixed_point_mlp") or {}).items():
        parts = [f"{task} {w['8']['success_mean']:.3f} {ci(w['8'].get('success_ci'))}".rstrip()
                 + (f" (− float {w['8']['difference']:+.3f})" if "difference" in w["8"] else "")
                 for task, w in tasks.items() if "8" in w]
        lines += [f"{AGENTS[agent].label}'s deep actors at 8 bits (int8 weights and activations on power-of-two "
                  f"scales, int32 accumulation, tanh in float; snnrl.int_mlp), the same environments and "
                  f"trials: success " + "; ".join(parts) + ".", ""]
    return lines


def precision_sentence(fixed, bits="8", within=0.01):
    """What the intervals of the difference from float say at `bits`, per task."""
    def reading(e):
        lo_hi, text = e.get("difference_ci"), f"{e['difference']:+.3f} {ci(e.get('difference_ci'), 3, True)}"
        if lo_hi is None:
            return f"{e['difference']:+.3f} (one seed: no interval)"
        if -within <= lo_hi[0] and lo_hi[1] <= within:
            return f"within {within} of float ({text})"
        side = "below" if lo_hi[1] < 0 else "above" if lo_hi[0] > 0 else "not told apart from"
        return f"{side} float ({text}), not shown within {within}"
    parts = [f"{task} {reading(w[bits])}" for task, w in fixed.items() if "difference" in w.get(bits, {})]
    return f"At {bits} bits, success minus float: " + "; ".join(parts) + "." if parts else ""


def results_tables(metrics):
    """The paper-format tables with intervals, the comparison, the generalisation and the
    fixed-point table, as Markdown."""
    lines = []
    for task in (name for name, task in TASKS.items() if task.table is None):
        if any(key in metrics for key, *_ in table_rows(task)):
            lines += task_table(metrics, task)
    return "\n".join(lines + comparison_section(metrics) + generalisation_section(metrics)
                     + fixed_point_section(metrics) + like_for_like_section(metrics)
                     + energy_aware_section(metrics))


def training_section(metrics):
    lines = ["| table | agent | env steps | updates | wall (s) | episode of the best check | "
             "its low-start check |", "|---|---|---|---|---|---|---|"]
    for key in (k for k in table_keys() if TASKS[row_task(k)].trained):
        for agent in AGENTS:
            t = metrics.get(key, {}).get(agent, {}).get("training")
            if t:
                lines.append(f"| {key.replace('_', ' ')} | {agent} | {', '.join(map(str, t['env_steps']))} | "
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
            "numbers, whatever --jobs or the executor (every process trains on one BLAS thread; "
            "tested). Not bit for bit: on another CPU or BLAS kernel the float32 products round "
            "differently and the trainings diverge (the same code and seeds gave classical-DDPG reach "
            "0.972 on one machine and 0.886 on another); the confidence intervals are for that spread.")


def nir_section(nir):
    """The NIR files of the run, or how to get them (snnrl.neuromorphic)."""
    if not nir:
        return []
    if "missing" in nir:
        return ["## Neuromorphic export", "", nir["missing"], ""]
    return ["## Neuromorphic export (design §12)", "",
            "NIR graphs of the spiking actors (best check, PopSAN readout included): "
            + ", ".join(f"`{f}`" for f in nir["files"]) + ". Run one in snnTorch with "
            "`snntorch.import_nir.import_from_nir(nir.read(path))` or in Norse with "
            "`norse.torch.from_nir(nir.read(path), dt=1e-4)`, feeding the encoded spike trains step "
            "by step; the action is tanh of the output summed over T (README, \"Neuromorphic export\").", ""]


def figure_caption(name):
    """One line under an embedded figure or GIF: a declared figure's title, else what the
    run's own views show."""
    titles = {figure.file: figure.title for task in TASKS.values() for figure in task.figures}
    if name in titles:
        return titles[name]
    if name == "training_curves.png":
        return "Training curves: success over the episodes of each trained task, dots the checkpoint checks"
    if name == "fig_spikes.png":
        return "The hybrid actor's spikes over one evaluation episode of reach"
    if name.startswith("episode_") and name.endswith(".gif"):
        task, _, agent = name.removeprefix("episode_").removesuffix(".gif").rpartition("_")
        label = AGENTS[agent].label if agent in AGENTS else agent
        return (f"{task.replace('_', ' ')}, {label}: one evaluation trial of seed 0's best checkpoint, "
                "the scene beside the actor's spikes and actions")
    return name


def figures_section(figures):
    """Every figure and GIF of the run embedded, each with its one-line caption."""
    lines = ["## Figures", ""]
    for name in (os.path.basename(f) for f in figures):
        lines += [f"![{figure_caption(name)}]({name})", "", f"*{figure_caption(name)}* (`{name}`)", ""]
    return lines


def plural(n, word):
    return f"{n} {word}{'s' if n != 1 else ''}"


def budget_notice(cfg):
    """The first thing a reader of a quick run (or of one on other budgets) must know."""
    protocol = cfg["protocol"]
    trials = sorted(set(protocol["eval_trials"].values()))
    budgets = (f"{plural(protocol['episodes_per_env'], 'episode')} per training environment, "
               f"{'/'.join(map(str, trials))} trial{'s' if trials != [1] else ''} per evaluation environment, "
               f"{plural(len(cfg['seeds']), 'seed')}")
    if cfg.get("quick"):
        return [f"> **A quick run: its budgets are tiny ({budgets}) and its numbers mean nothing.** "
                "It checks that every stage of the pipeline runs and writes its outputs; the agents "
                "learn only in the full run (`snnrl-reproduce`, no flags).", ""]
    return []


def timing_text(metrics):
    """Wall time and the normalised minutes against the budget (design §8)."""
    text = f"{metrics['wall_s'] / 60:.1f} min of wall time"
    speed = metrics.get("speed")
    if speed:
        text += (f": {speed['normalised_minutes']:.1f} normalised minutes (wall x the machine speed / "
                 f"{REFERENCE_SPEED:,}) against a budget of {BUDGET_MINUTES} ({speed['budget_minutes']:.1f} min here)")
    elif metrics.get("machine_speed"):   # a run from before the machine speed of snnrl.run.speed
        text += (f" on a machine that steps reach at {metrics['machine_speed']:,.0f} control steps/s on "
                 f"one core (measured before the trainings; wall times scale with it): "
                 f"{metrics['normalised_minutes']:.1f} normalised minutes (wall x S / {REFERENCE_SPEED:,}), "
                 f"against a budget of {BUDGET_MINUTES} normalised minutes ({metrics['budget_minutes']:.1f} min here)")
    return text


def speed_text(metrics):
    """How the machine speed moved over the run, the older unit S beside it, and the jobs'
    CPU seconds beside their wall (design §8)."""
    speed, jobs = metrics.get("speed"), metrics.get("job_seconds")
    if not speed:
        return []
    readings = ", ".join(f"{r['speed']:,.0f} {r['at']}" for r in speed["readings"])
    readers = speed["readings"][0].get("readers", 1)
    together = f", each reading {readers} readers at once as the run's {readers} processes" if readers > 1 else ""
    text = (f"**Machine speed** (design §8; {REFERENCE_SPEED:,} on the reference machine{together}): {readings}; "
            f"min {speed['min']:,.0f}, max {speed['max']:,.0f}, {speed['mean']:,.0f} over the run's time. "
            f"In the older unit S, reach control steps/s on one core at the start: {metrics['machine_speed']:,.0f} "
            f"({speed['reach_min']:,.0f} to {speed['reach_max']:,.0f} over the readings), "
            f"{metrics['normalised_minutes']:.1f} normalised minutes (wall x S / {REFERENCE_SPEED:,}).")
    if jobs and jobs["computed"]:
        text += (f" The {plural(jobs['computed'], 'computed job')}: {jobs['cpu_s']:,.0f} CPU-seconds over "
                 f"{jobs['wall_s']:,.0f} seconds of their wall ({jobs['cpu_s'] / max(jobs['wall_s'], 1e-9):.0%}).")
    elif jobs:
        text += " No job was computed: every file was reused."
    return [text, ""]


def budget_line(metrics):
    """The run's last line: its normalised minutes in both units, against the budget."""
    speed = metrics.get("speed")
    if not speed:
        return f"budget: {timing_text(metrics)}"
    return (f"budget: {speed['normalised_minutes']:.1f} normalised minutes of {BUDGET_MINUTES} "
            f"({metrics['wall_s'] / 60:.1f} min at a machine speed of {speed['mean']:,.0f} over the run, "
            f"{speed['min']:,.0f} to {speed['max']:,.0f} in {len(speed['readings'])} readings); in the older "
            f"unit S ({metrics['machine_speed']:,.0f} at the start): {metrics['normalised_minutes']:.1f}")


def write_report(path, metrics, figures, command):
    cfg = metrics["config"]
    text = "\n".join([
        "# snnrl results", "",
        *budget_notice(cfg),
        f"Produced by `{command}` in {timing_text(metrics)}. "
        f"Seeds: {', '.join(map(str, cfg['seeds']))}. Every number below is computed from this "
        "run's evaluation records (metrics.json); the paper's numbers are quoted beside them.", "",
        *speed_text(metrics),
        "Success: mean over trials and seeds per evaluation environment, then μ ± σ over the 10 "
        "environments (the paper's format) and, in brackets, its 95% confidence interval (stratified "
        "bootstrap over seeds within environments, 10,000 replicates; design §13; a run of one seed "
        "has none). Time: simulated "
        "seconds from the episode's start to success, μ ± σ over successful trials (design §2.8). "
        "Each row evaluates, per seed, the weights of the best noise-free check on the training "
        "environments during training (as Tang et al. did; ties go to the better check on the task's "
        "low_starts: in reach low starts over the training boxes, in end_to_end_learned placements over "
        "the workspace); \"final weights\" the weights at the "
        "end of training. \"The paper's algorithm\" is plain DDPG (Lillicrap et al.), as the paper "
        "and Tang et al. train; the default adds TD3's stabilisers (design §6).", "",
        results_tables(metrics),
        *(["## Ablations", "", "Variants trained with the same budget and seeds "
            "(`reproduce.py --ablations`).", "", ablations_section(metrics)] if metrics.get("ablations") else []),
        *(redone_section(metrics["redone"]) if metrics.get("redone") else []),
        "## Energy per action (design §9)", "", energy_section(metrics),
        *nir_section(metrics.get("nir")),
        "## Training", "",
        f"Budget: {cfg['protocol']['episodes_per_env']} episodes per training environment "
        "(reach 2 environments, transfer and end-to-end 4).", "",
        training_section(metrics),
        "## Configuration", "",
        reproducibility_text(cfg.get("blas")), "",
        "```json", json.dumps(cfg, indent=1), "```", "",
        *figures_section(figures)])
    write_atomic(path, text)

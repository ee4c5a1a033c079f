"""REPORT.md and README's Results section from metrics.json (snnrl.metrics; SPEC §8, §13).

The numbers come only from the run's records; the paper's numbers stand beside them
for comparison, and the generated sentences state what the intervals show, no more.
"""

import json
import os

from snnrl.experiments import AGENTS
from snnrl.files import write_atomic
from snnrl.metrics import BUDGET_MINUTES, REFERENCE_SPEED

PAPER = {  # Tables 1 and 2 of the paper: (mean, std)
    "reach": {"hybrid": {"success": (0.974, 0.040), "time": (1.710, 0.380)},
              "ddpg": {"success": (0.582, 0.039), "time": (0.650, 0.020)}},
    "transfer": {"hybrid": {"success": (0.780, 0.039), "time": (1.140, 0.630)},
                 "ddpg": {"success": (0.480, 0.270), "time": (1.170, 0.830)}},
}
CAPTIONS = {"reach": "Table 1, box reach (50 trials × 10 environments)",
            "transfer": "Table 2, box transfer (17 trials × 10 environments)",
            "end_to_end": "End-to-end (§5.3; the paper reports that it fails, Fig. 11)",
            "chained": "Chained reach → scripted grasp → transfer (beyond the paper)"}
ROWS = {"plain": "snnrl, the paper's algorithm (plain DDPG)", "default": "snnrl, default (TD3 stabilisers)"}
HEADER = ["| | success, Hybrid DDPG | success, DDPG | time (s), Hybrid DDPG | time (s), DDPG |",
          "|---|---|---|---|---|"]


def pm(mean, std, digits=3):
    if mean is None:
        return "n/a"
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def ci(interval, digits=2, sign=False):
    """A 95% interval as [lo, hi]."""
    if not interval:
        return ""
    f = f"{{:{'+' if sign else ''}.{digits}f}}"
    return f"[{f.format(interval[0])}, {f.format(interval[1])}]"


def entry(e, key):
    """μ ± σ [95% interval] of one table cell."""
    if not e:
        return "not run"
    text = pm(e[f"{key}_mean"], e[f"{key}_std"])
    return f"{text} {ci(e.get(f'{key}_ci'))}".strip()


def seeds_text(e):
    return ", ".join(f"{s:.2f}" for s in e["seed_success"]) if e else "n/a"


def task_table(metrics, task):
    """One of the paper's tables: its numbers, then ours under the paper's algorithm and
    under the default, with intervals and per-seed success."""
    rows = {"plain": metrics.get(f"{task}_plain"), "default": metrics.get(task)}
    lines = [f"**{CAPTIONS[task]}**", "", *HEADER]
    if task in PAPER:
        p = PAPER[task]
        lines.append("| paper | " + " | ".join([pm(*p[a]["success"]) for a in AGENTS]
                                               + [pm(*p[a]["time"]) for a in AGENTS]) + " |")
    for name, m in rows.items():
        if m:
            label = ROWS[name] if rows["plain"] else "snnrl, best check"
            lines.append(f"| {label} | " + " | ".join(
                [entry(m.get(a), "success") for a in AGENTS] + [entry(m.get(a), "time") for a in AGENTS]) + " |")
    for name, m in rows.items():
        if m and any(m.get(a, {}).get("final_checkpoint") for a in AGENTS):
            finals = [m[a]["final_checkpoint"]["success_mean"] if m.get(a, {}).get("final_checkpoint")
                      else None for a in AGENTS]
            what = "plain, final weights" if name == "plain" else "final weights"
            lines.append(f"| snnrl, {what} | " + " | ".join(
                "n/a" if f is None else f"{f:.3f}" for f in finals) + " | | |")
    for name, m in rows.items():
        if m:
            what = "plain, per seed" if name == "plain" else "per seed"
            lines.append(f"| snnrl, {what} | " + " | ".join(seeds_text(m.get(a)) for a in AGENTS) + " | | |")
    sentence = comparison_sentence(metrics, task)
    return lines + ([""] + [sentence] if sentence else []) + [""]


def difference_text(c):
    return f"{c['difference']:+.3f} {ci(c['difference_ci'], 2, sign=True)}".strip()


def comparison_sentence(metrics, task):
    """What the two rows of a table show together, from the comparisons' intervals."""
    comparison = metrics.get("comparison", {})
    parts, one_seed = [], False
    for key, under in ((f"{task}_plain", "under the paper's algorithm (plain DDPG)"),
                       (task, "with the TD3 stabilisers")):
        c = comparison.get(key)
        if c and c["difference_ci"] is None:
            one_seed = True
            parts.append(f"{under}, hybrid − DDPG is {difference_text(c)}")
        elif c:
            reading = {"hybrid ahead": "the hybrid agent is ahead by",
                       "DDPG ahead": "classical DDPG is ahead: hybrid − DDPG is",
                       "cannot tell": "the two cannot be told apart: hybrid − DDPG is"}[c["verdict"]]
            parts.append(f"{under}, {reading} {difference_text(c)}")
    if not parts:
        return ""
    text = "; ".join(parts)
    return text[0].upper() + text[1:] + (f" ({ONE_SEED})." if one_seed else
                                          " (95% intervals, stratified bootstrap over seeds).")


CLAIM = {"hybrid ahead": "supports the paper's claim that the hybrid agent beats classical DDPG",
         "DDPG ahead": "does not support the paper's claim: classical DDPG does better",
         "cannot tell": "cannot tell whether the hybrid agent beats classical DDPG (the interval "
                        "of the difference includes 0)"}
ONE_SEED = "one seed: no interval, so no telling a difference of agents from one of seeds"


def comparison_section(metrics):
    """Hybrid against DDPG, per table: the difference and P(hybrid > DDPG) with intervals."""
    comparison = metrics.get("comparison", {})
    if not comparison:
        return []
    lines = ["**Hybrid against DDPG (SPEC §13)**", "",
             "| table | hybrid − DDPG, success | P(hybrid > DDPG) | this run |", "|---|---|---|---|"]
    for key, c in comparison.items():
        p = f"{c['p_improvement']:.2f} {ci(c['p_improvement_ci'])}".strip()
        lines.append(f"| {key.replace('_', ' ')} | {difference_text(c)} | {p} | {c['verdict']} |")
    lines.append("")
    for task in ("reach", "transfer"):
        for key, what in ((f"{task}_plain", "the paper's algorithm"), (task, "the stabilised default")):
            if key in comparison:
                c = comparison[key]
                claim = CLAIM[c["verdict"]] if c["difference_ci"] else \
                    f"cannot tell whether the hybrid agent beats classical DDPG ({ONE_SEED})"
                lines.append(f"- {task}, {what}: this run {claim}.")
    return lines + [""]


def generalisation_section(metrics):
    """The best-check actors away from the 10 evaluation environments (SPEC §13)."""
    g = metrics.get("generalisation")
    if not g:
        return []
    some = next(iter(next(iter(g.values())).values()))
    lines = [f"**Generalisation: {some['configs']} configurations over the whole workspace × "
             f"{some['trials']} trial{'s' * (some['trials'] != 1)} (SPEC §13)**", "",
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


def results_tables(metrics):
    """The paper-format tables with intervals, the comparison and the generalisation, as Markdown."""
    lines = []
    for task in CAPTIONS:
        if task in metrics or f"{task}_plain" in metrics:
            lines += task_table(metrics, task)
    return "\n".join(lines + comparison_section(metrics) + generalisation_section(metrics))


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
    lines = ["| table | agent | env steps | updates | wall (s) | episode of the best check | "
             "its low-start check |", "|---|---|---|---|---|---|---|"]
    for key in ("reach", "reach_plain", "transfer", "transfer_plain", "end_to_end"):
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
    return ["## Neuromorphic export (SPEC §12)", "",
            "NIR graphs of the spiking actors (best check, PopSAN readout included): "
            + ", ".join(f"`{f}`" for f in nir["files"]) + ". Run one in snnTorch with "
            "`snntorch.import_nir.import_from_nir(nir.read(path))` or in Norse with "
            "`norse.torch.from_nir(nir.read(path), dt=1e-4)`, feeding the encoded spike trains step "
            "by step; the action is tanh of the output summed over T (README, \"Neuromorphic export\").", ""]


def views_section(figures):
    """The spike raster shown, the episode animations linked (snnrl.animate)."""
    names = [os.path.basename(f) for f in figures]
    gifs = [n for n in names if n.endswith(".gif")]
    if not gifs and "fig_spikes.png" not in names:
        return []
    return ["## The agent and its spikes", "",
            *(["![The hybrid actor's spikes over one evaluation episode of reach](fig_spikes.png)", ""]
              if "fig_spikes.png" in names else []),
            "One evaluation trial of seed 0's best checkpoints, the scene beside the actor's spikes "
            "and actions: " + ", ".join(f"[{n}]({n})" for n in gifs) + ".", ""]


def timing_text(metrics):
    """Wall time, the machine's speed, the normalised minutes against the budget (SPEC §8)."""
    text = f"{metrics['wall_s'] / 60:.1f} min of wall time"
    if metrics.get("machine_speed"):
        text += (f" on a machine that steps reach at {metrics['machine_speed']:,.0f} control steps/s on "
                 f"one core (measured before the trainings; wall times scale with it): "
                 f"{metrics['normalised_minutes']:.1f} normalised minutes (wall x S / {REFERENCE_SPEED:,}), "
                 f"against a budget of {BUDGET_MINUTES} normalised minutes ({metrics['budget_minutes']:.1f} min here)")
    return text


def write_report(path, metrics, figures, command):
    cfg = metrics["config"]
    text = "\n".join([
        "# snnrl results", "",
        f"Produced by `{command}` in {timing_text(metrics)}. "
        f"Seeds: {', '.join(map(str, cfg['seeds']))}. Every number below is computed from this "
        "run's evaluation records (metrics.json); the paper's numbers are quoted beside them.", "",
        "Success: mean over trials and seeds per evaluation environment, then μ ± σ over the 10 "
        "environments (the paper's format) and, in brackets, its 95% confidence interval (stratified "
        "bootstrap over seeds within environments, 10,000 replicates; SPEC §13; a run of one seed "
        "has none). Time: simulated "
        "seconds from the episode's start to success, μ ± σ over successful trials (SPEC §2.8). "
        "Each row evaluates, per seed, the weights of the best noise-free check on the training "
        "environments during training (as Tang et al. did; in reach, ties go to the better check on "
        "low starts over the training boxes, configs.LOW_STARTS); \"final weights\" the weights at the "
        "end of training. \"The paper's algorithm\" is plain DDPG (Lillicrap et al.), as the paper "
        "and Tang et al. train; the default adds TD3's stabilisers (SPEC §6).", "",
        results_tables(metrics),
        *(["## Ablations", "", "Variants trained with the same budget and seeds "
            "(`reproduce.py --ablations`).", "", ablations_section(metrics)] if metrics.get("ablations") else []),
        *(redone_section(metrics["redone"]) if metrics.get("redone") else []),
        "## Energy per action (SPEC §9)", "", energy_section(metrics),
        *nir_section(metrics.get("nir")),
        "## Training", "",
        f"Budget: {cfg['protocol']['episodes_per_env']} episodes per training environment "
        "(reach 2 environments, transfer and end-to-end 4).", "",
        training_section(metrics),
        "## Configuration", "",
        reproducibility_text(cfg.get("blas")), "",
        "```json", json.dumps(cfg, indent=1), "```", "",
        *views_section(figures),
        "## Figures", "",
        *[f"- `{os.path.basename(f)}`" for f in figures], ""])
    write_atomic(path, text)

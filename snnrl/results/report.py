"""REPORT.md and README's Results section from metrics.json (snnrl.results.metrics; design §8, §13).

The numbers come only from the run's records; the paper's numbers stand beside them
for comparison, and the generated sentences state what the intervals show, no more.
"""

import json
import os

from snnrl.experiments import AGENTS, COMPARISONS
from snnrl.results.metrics import BUDGET_MINUTES, REFERENCE_SPEED, comparison_key, table_keys
from snnrl.files import write_atomic
from snnrl.tasks import TASKS

def header():
    """The columns of a task table: success, then time, per declared agent."""
    labels = [a.label for a in AGENTS.values()]
    cells = [f"success, {label}" for label in labels] + [f"time (s), {label}" for label in labels]
    return ["| | " + " | ".join(cells) + " |", "|---|" + "---|" * len(cells)]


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


PLAIN_ROW = ("snnrl, the paper's algorithm (plain DDPG)", "plain, ", "under the paper's algorithm (plain DDPG)")
DEFAULT_ROW = ("snnrl, default (TD3 stabilisers)", "", "with the TD3 stabilisers")


def table_rows(task):
    """(table key, label, tag, phrase) of each row of task's table: the paper's algorithm,
    the default, then the tasks declared as rows of this table."""
    declared = TASKS[task]
    rows = []
    if declared.plain:
        rows.append((f"{task}_plain", *PLAIN_ROW))
        rows.append((task, *DEFAULT_ROW))
    else:
        rows.append((task, "snnrl, best check", "", DEFAULT_ROW[2]))
    rows += [(t.name, f"snnrl, {t.row}", f"{t.row}, ", f"with {t.row}")
             for t in TASKS.values() if t.table == task]
    return rows


def task_table(metrics, task):
    """One of the paper's tables: its numbers, then ours under the paper's algorithm and
    under the default (and any other scheme declared a row of it), with intervals and
    per-seed success."""
    agents, declared = list(AGENTS), TASKS[task]
    rows = [(key, label, tag, metrics.get(key)) for key, label, tag, _ in table_rows(task)]
    lines = [f"**{declared.caption}**", "", *header()]
    if declared.paper:
        p = declared.paper
        lines.append("| paper | " + " | ".join([pm(*p[a]["success"]) if a in p else "–" for a in agents]
                                               + [pm(*p[a]["time"]) if a in p else "–" for a in agents]) + " |")
    blank = " |" * len(agents)
    for _, label, _, m in rows:
        if m:
            lines.append(f"| {label} | " + " | ".join(
                [entry(m.get(a), "success") for a in agents] + [entry(m.get(a), "time") for a in agents]) + " |")
    for _, _, tag, m in rows:
        if m and any(m.get(a, {}).get("final_checkpoint") for a in agents):
            finals = [m[a]["final_checkpoint"]["success_mean"] if m.get(a, {}).get("final_checkpoint")
                      else None for a in agents]
            lines.append(f"| snnrl, {tag}final weights | " + " | ".join(
                "n/a" if f is None else f"{f:.3f}" for f in finals) + " |" + blank)
    for _, _, tag, m in rows:
        if m:
            lines.append(f"| snnrl, {tag}per seed | " + " | ".join(seeds_text(m.get(a)) for a in agents)
                         + " |" + blank)
    sentence = comparison_sentence(metrics, task)
    return lines + ([""] + [sentence] if sentence else []) + [""]


def difference_text(c):
    return f"{c['difference']:+.3f} {ci(c['difference_ci'], 2, sign=True)}".strip()


def comparison_sentence(metrics, task):
    """What the rows of a table show together, from the comparisons' intervals."""
    comparison = metrics.get("comparison", {})
    parts, one_seed = [], False
    for key, _, _, under in table_rows(task):
        for declared in COMPARISONS:
            c = comparison.get(comparison_key(key, declared))
            if not c:
                continue
            t, b = AGENTS[declared.treatment], AGENTS[declared.baseline]
            minus = f"{t.short} − {b.short} is {difference_text(c)}"
            if c["difference_ci"] is None:
                one_seed = True
                parts.append(f"{under}, {minus}")
                continue
            reading = {f"{t.short} ahead": f"{t.noun} is ahead by {difference_text(c)}",
                       f"{b.short} ahead": f"{b.noun} is ahead: {minus}",
                       "cannot tell": f"the two cannot be told apart: {minus}"}[c["verdict"]]
            parts.append(f"{under}, {reading}")
    if not parts:
        return ""
    text = "; ".join(parts)
    return text[0].upper() + text[1:] + (f" ({ONE_SEED})." if one_seed else
                                          " (95% intervals, stratified bootstrap over seeds).")


ONE_SEED = "one seed: no interval, so no telling a difference of agents from one of seeds"


def claim_text(declared, verdict):
    """What a verdict says of the comparison's claim."""
    t, b = AGENTS[declared.treatment], AGENTS[declared.baseline]
    return {f"{t.short} ahead": f"supports {declared.claim}",
            f"{b.short} ahead": f"does not support {declared.claim}: {b.noun} does better",
            "cannot tell": f"cannot tell whether {t.noun} beats {b.noun} (the interval of the difference "
                           "includes 0)"}[verdict]


def comparison_section(metrics):
    """Each declared comparison, per table: the difference and P(treatment > baseline) with
    intervals; then, on the paper's tables, what this run says of the claim."""
    comparison = metrics.get("comparison", {})
    lines = []
    for declared in COMPARISONS:
        t, b = AGENTS[declared.treatment], AGENTS[declared.baseline]
        entries = [(key, comparison[comparison_key(key, declared)]) for key in table_keys()
                   if comparison_key(key, declared) in comparison]
        if not entries:
            continue
        lines += [f"**{t.short[0].upper() + t.short[1:]} against {b.short} (design §13)**", "",
                  f"| table | {t.short} − {b.short}, success | P({t.short} > {b.short}) | this run |",
                  "|---|---|---|---|"]
        for key, c in entries:
            p = f"{c['p_improvement']:.2f} {ci(c['p_improvement_ci'])}".strip()
            lines.append(f"| {key.replace('_', ' ')} | {difference_text(c)} | {p} | {c['verdict']} |")
        lines.append("")
        for task in (name for name, task in TASKS.items() if task.paper):
            for key, what in ((f"{task}_plain", "the paper's algorithm"), (task, "the stabilised default")):
                c = comparison.get(comparison_key(key, declared))
                if c:
                    claim = claim_text(declared, c["verdict"]) if c["difference_ci"] else \
                        f"cannot tell whether {t.noun} beats {b.noun} ({ONE_SEED})"
                    lines.append(f"- {task}, {what}: this run {claim}.")
        lines.append("")
    return lines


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


def energy_section(metrics):
    e = metrics.get("energy")
    if not e:
        return "No hybrid reach evaluation in this run: no energy estimate.\n"
    t, b = (AGENTS[name] for name in (COMPARISONS[0].treatment, COMPARISONS[0].baseline))
    h, d = e[t.name], e[b.name]
    rates = ", ".join(f"{r:.3f}" for r in h["firing_rate"])
    return "\n".join([
        f"| per action (reach evaluation) | {t.label} (spiking actor) | {b.label} (deep actor) |",
        "|---|---|---|",
        f"| synaptic ops (accumulates) | {h['sops']:.0f} | – |",
        f"| neuron updates | {h['neuron_updates']:.0f} | – |",
        f"| multiply-accumulates | {h['readout_macs']:.0f} | {d['macs']:.0f} |",
        f"| energy, 45 nm CMOS (0.9 pJ/AC, 4.6 pJ/MAC) | {h['energy_45nm_J'] * 1e9:.2f} nJ | "
        f"{d['energy_45nm_J'] * 1e9:.2f} nJ |",
        f"| energy, Loihi (23.6 pJ/SOP, 81 pJ/neuron update) | {h['energy_loihi_J'] * 1e9:.2f} nJ | – |",
        "",
        f"Mean firing rate per layer, input first: {rates}. Ratio {t.short} / {b.short} on the 45 nm "
        f"figures: {e['ratio_45nm']:.3f}.", "", *accounting_text(e.get("accounting"))])


def accounting_text(a):
    """The three accountings of snnrl.results.energy.sram_table and its verdict."""
    if not a:
        return []
    names = {"arithmetic_45nm": "45 nm, arithmetic only", "arithmetic_sram_45nm": "45 nm, arithmetic + "
             "weight reads from SRAM", "loihi_vs_45nm_sram": "spiking on Loihi, deep at 45 nm with reads"}
    return ["| accounting, nJ per action | spiking actor | deep actor | ratio |", "|---|---|---|---|",
            *[f"| {words} | {a[k]['hybrid_J'] * 1e9:,.2f} | {a[k]['ddpg_J'] * 1e9:,.2f} | {a[k]['ratio']:.2f} |"
              for k, words in names.items()],
            "", "The 45 nm figures count arithmetic alone (Horowitz 2014); the SRAM row adds one 32-bit "
            "weight read per synaptic op or MAC from the smallest SRAM that holds the actor; Loihi's "
            "figures (Davies et al. 2018) are measured on the chip, memory and routing included. "
            + a["verdict"], ""]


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
              "", precision_sentence(fixed), ""]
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
                     + fixed_point_section(metrics))


def training_section(metrics):
    lines = ["| table | agent | env steps | updates | wall (s) | episode of the best check | "
             "its low-start check |", "|---|---|---|---|---|---|---|"]
    for key in (k for k in table_keys() if TASKS[k.removesuffix("_plain")].trained):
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


def views_section(figures):
    """The spike raster shown, the episode animations linked (snnrl.results.animation)."""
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
    """Wall time, the machine's speed, the normalised minutes against the budget (design §8)."""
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
        *views_section(figures),
        "## Figures", "",
        *[f"- `{os.path.basename(f)}`" for f in figures], ""])
    write_atomic(path, text)

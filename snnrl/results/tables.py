"""The paper's tables and the comparisons of a run, in Markdown, from metrics.json (design
§13): each table's rows (the paper's numbers, ours under the paper's algorithm and the
default), with intervals, per-seed success and the run's own trial and environment counts;
then what the comparisons' intervals say.
"""

from snnrl.experiments import AGENTS, COMPARISONS
from snnrl.results.metrics import comparison_key, table_keys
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
LEAN_ROW = ("snnrl, energy-aware actors (design §9)", "energy-aware, ", "with the energy-aware actors")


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
    if declared.lean:
        rows.append((f"{task}_lean", *LEAN_ROW))
    rows += [(t.name, f"snnrl, {t.row}", f"{t.row}, ", f"with {t.row}")
             for t in TASKS.values() if t.table == task]
    return rows


def task_table(metrics, task):
    """One of the paper's tables: its numbers, then ours under the paper's algorithm and
    under the default (and any other scheme declared a row of it), with intervals and
    per-seed success."""
    agents, declared = list(AGENTS), TASKS[task]
    rows = [(key, label, tag, metrics.get(key)) for key, label, tag, _ in table_rows(task)]
    lines = [f"**{declared.caption} {counts_text(metrics, task)}**".replace(" **", "**"), "", *header()]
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


def counts_text(metrics, task):
    """"(2 trials × 10 environments)": what each seed's row of task's table was evaluated on
    in this run (the chained tasks' trials, or the task's own), from its records' summary."""
    protocol = metrics["config"]["protocol"]
    trials = protocol["chained_trials"] if TASKS[task].chain else protocol["eval_trials"].get(task)
    entries = [m.get(a) for key, *_ in table_rows(task) if (m := metrics.get(key)) for a in AGENTS]
    envs = next((len(e["per_env_success"]) for e in entries if e), None)
    if not trials or not envs:
        return ""
    return f"({trials} trial{'s' if trials != 1 else ''} × {envs} environment{'s' if envs != 1 else ''})"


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

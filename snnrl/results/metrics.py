"""metrics.json from a run's evaluation records (design §8, §9, §13): the table entries with
their confidence intervals, the hybrid-against-DDPG comparisons, the generalisation
table, energy per action and the run's wall time against its budget. Numbers only;
snnrl.results.report writes them out as text.
"""

import json

import numpy as np

from snnrl.experiments import AGENTS, COMPARISONS, agent_protocol, lean_protocol, summarise
from snnrl.placements import is_low_start
from snnrl.results import stats
from snnrl.fixed_point import pool_mismatch
from snnrl.results.energy import (deep_counts, deep_energy, like_for_like, pooled_chip_energy, spiking_counts,
                                  spiking_energy, sram_table, with_sram)
from snnrl.files import write_atomic
from snnrl.registry import energy_task
from snnrl.tasks import TASKS, make_env


def table_keys():
    """The rows of the tables, in declaration order: every task, "<task>_plain" (the paper's
    algorithm) after each task declared `plain`, "<task>_lean" (the energy-aware actors)
    after each declared `lean`."""
    return [key for name, task in TASKS.items() for key, wanted in
            ((name, True), (f"{name}_plain", task.plain), (f"{name}_lean", task.lean)) if wanted]


def row_task(key):
    """The task of a table key: "reach" of "reach", "reach_plain" and "reach_lean"."""
    return key.removesuffix("_plain").removesuffix("_lean")


REFERENCE_SPEED = 12_000        # the machine speed the budget is stated at (snnrl.run.speed; the older S alike)
BUDGET_MINUTES = 30             # design §8: 30 min x 12,000 / speed on 2 cores


def merge_seeds(seed_results):
    """Records of several seeds joined per evaluation environment."""
    return [sum((seed[e] for seed in seed_results), []) for e in range(len(seed_results[0]))]


def task_metrics(runs, key=()):
    """runs: list over seeds of {"records", "extra", "train"} -> the design §8 entry, with
    95% intervals of its success and time (design §13; `key` seeds their generator)."""
    records = [r["records"] for r in runs]
    metrics = summarise(merge_seeds(records))
    metrics["seed_success"] = [summarise(r)["success_mean"] for r in records]
    metrics["success_ci"] = stats.success_interval(stats.scores(records), stats.generator(*key, "success"))
    metrics["time_ci"] = stats.time_interval(*stats.time_cells(records), stats.generator(*key, "time"))
    finals = [r["extra"].get("final") for r in runs if r["extra"].get("final")]
    if finals:
        metrics["final_checkpoint"] = {
            "success_mean": float(np.mean([f["success_mean"] for f in finals])),
            "seed_success": [f["success_mean"] for f in finals]}
    trains = [r["train"] for r in runs if r.get("train")]
    if trains:
        metrics["training"] = {k: [t[k] for t in trains] for k in (
            "wall_s", "env_steps", "updates", "best_episode", "best_check", "best_low_start_check")}
    return metrics


def comparison_key(key, comparison):
    """Where a comparison's entry goes in metrics["comparison"]: the table key for the first
    declared comparison (hybrid against DDPG), "<key>:<treatment>:<baseline>" for others."""
    first = comparison is COMPARISONS[0]
    return key if first else f"{key}:{comparison.treatment}:{comparison.baseline}"


def comparison_metrics(runs, key, comparison=None):
    """A comparison on one table (design §13), or None without both of its agents."""
    c = comparison or COMPARISONS[0]
    if not (runs.get((key, c.treatment)) and runs.get((key, c.baseline))):
        return None
    treatment, baseline = (stats.scores([r["records"] for r in runs[(key, a)]]) for a in (c.treatment, c.baseline))
    seeds = stats.generator(*(() if c is COMPARISONS[0] else (c.treatment, c.baseline)), key, "comparison")
    return stats.compare(treatment, baseline, seeds, (AGENTS[c.treatment].short, AGENTS[c.baseline].short))


def generalisation_metrics(runs):
    """{(task, agent): [per-seed runs]} of the generalisation evaluations -> {task: {agent:
    entry}}: success over the task's generalisation placements with its interval, and on the
    low starts (a task whose gripper starts away from the box)."""
    out = {}
    order = list(AGENTS)
    for (task, agent), seed_runs in sorted(runs.items(), key=lambda item: (item[0][0], order.index(item[0][1]))):
        cells = stats.scores([r["records"] for r in seed_runs])      # (seeds, configurations)
        entry = {"success_mean": float(cells.mean()), "seed_success": cells.mean(axis=1).tolist(),
                 "success_ci": stats.success_interval(cells, stats.generator("generalisation", task, agent)),
                 "configs": cells.shape[1], "trials": seed_runs[0]["extra"]["trials"]}
        if TASKS[task].has_start:
            low = np.array([is_low_start(c) for c in TASKS[task].generalisation[:cells.shape[1]]])
            entry["low_start"] = {
                "success_mean": float(cells[:, low].mean()), "configs": int(low.sum()),
                "success_ci": stats.success_interval(cells[:, low], stats.generator("low", task, agent))}
        out.setdefault(task, {})[agent] = entry
    return out


def spiking_figures(seed_runs, protocol, env):
    """Energy figures of a spiking actor from its evaluation's spike counts (None without)."""
    seed_runs = [r for r in seed_runs if r["extra"].get("spikes_per_action")]
    if not seed_runs:
        return None
    per_layer = [np.mean([np.asarray(r["extra"]["spikes_per_action"][l]) for r in seed_runs], axis=0)
                 for l in range(len(seed_runs[0]["extra"]["spikes_per_action"]))]
    n_out = len(per_layer[-1])   # act_dim x the population per action (1 for rate decoding)
    sizes = (2 * env.obs_dim,) + tuple(protocol.actor_hidden) + (n_out,)
    readout = n_out if protocol.decoding == "population" else 0   # one MAC per output neuron
    return spiking_energy(sizes, protocol.timesteps, [c[None, :] for c in per_layer], readout)


def energy_metrics(runs, protocol):
    """Energy per action on the evaluation of the task declared `energy` (design §9):
    spiking actors by their synaptic operations, MLP actors by their multiply-accumulates,
    and the ratio of the first comparison's treatment to its baseline; None without both
    of its figures."""
    task = energy_task()
    if task is None or not COMPARISONS:
        return None
    env = make_env(task)
    figures = {}
    for name, agent in AGENTS.items():
        own = agent_protocol(name, protocol)          # its sizes, T and decoding
        if agent.kind == "spiking":
            figures[name] = spiking_figures(runs.get((task, name), []), own, env)
        elif agent.kind == "mlp":
            figures[name] = deep_energy((env.obs_dim,) + tuple(own.actor_hidden) + (env.act_dim,))
    c = COMPARISONS[0]
    if not (figures.get(c.treatment) and figures.get(c.baseline)):
        return None
    ratio = figures[c.treatment]["energy_45nm_J"] / figures[c.baseline]["energy_45nm_J"]
    h, d = figures[c.treatment], figures[c.baseline]
    if AGENTS[c.treatment].kind == "spiking" and AGENTS[c.baseline].kind == "mlp":   # + SRAM reads, verdict
        n_out = len(runs[(task, c.treatment)][0]["extra"]["spikes_per_action"][-1])
        spiking = (2 * env.obs_dim,) + tuple(agent_protocol(c.treatment, protocol).actor_hidden) + (n_out,)
        deep = (env.obs_dim,) + tuple(agent_protocol(c.baseline, protocol).actor_hidden) + (env.act_dim,)
        accounting = sram_table(with_sram(h, spiking), with_sram(d, deep), (c.treatment, c.baseline))
    else:
        accounting = None
    return {**{name: f for name, f in figures.items() if f}, "ratio_45nm": ratio,
            **({"accounting": accounting} if accounting else {})}


def precision_entry(seed_runs, key, float_runs):
    """One bit width of the fixed-point table (design §15): success and time with their
    intervals, the difference from the float actor paired by seed and environment, the
    spike mismatch pooled over seeds (and a chain's actors), saturations, energy per action."""
    records = [r["records"] for r in seed_runs]
    cells, s = stats.scores(records), summarise(merge_seeds(records))
    actors = [a for r in seed_runs for a in r["extra"]["integer_actors"]]
    entry = {k: s[k] for k in ("success_mean", "success_std", "time_mean", "time_std")}
    entry.update({"seed_success": [summarise(r)["success_mean"] for r in records],
                  "success_ci": stats.success_interval(cells, stats.generator(*key, "success")),
                  "time_ci": stats.time_interval(*stats.time_cells(records), stats.generator(*key, "time"))})
    if all("mismatch" in a for a in actors):      # a spiking actor's (an integer MLP has no spikes)
        mismatch = pool_mismatch([a["mismatch"] for a in actors])
        entry.update({"spike_mismatch": mismatch["overall"], "spike_mismatch_per_layer": mismatch["per_layer"]})
    entry["saturations"] = int(sum(a["saturations"] for a in actors))
    if float_runs and len(float_runs) == len(seed_runs):
        difference = cells - stats.scores([r["records"] for r in float_runs])    # paired (seed, env)
        entry["difference"] = float(difference.mean())
        entry["difference_ci"] = stats.success_interval(difference, stats.generator(*key, "difference"))
    return entry


def fixed_point_metrics(runs, rows, metrics, protocol, agent):
    """{("fixed_point", task, label, seed): run} of `agent` (label "<agent>-<bits>bit") ->
    {task: {"float": the evaluation's entry, "<bits>": precision_entry}}; energy per action
    pooled by actions: a spiking agent's on Loihi's figures from its spikes, an MLP agent's
    as its nonzero inputs per layer (design §9, §15)."""
    runs = {k: r for k, r in runs.items() if k[2] == f"{agent}-{r['extra']['bits']}bit"}
    out = {}
    spiking = AGENTS[agent].kind == "spiking"
    population = protocol.decoding == "population"

    def energy(evaluations):
        if spiking:
            return pooled_chip_energy(evaluations, protocol.timesteps, population)
        return pooled_counts(evaluations, "nonzero_per_action")

    for task in TASKS:
        floats = rows.get((task, agent), [])
        widths = sorted({r["extra"]["bits"] for k, r in runs.items() if k[1] == task}, reverse=True)
        if not widths:
            continue
        entry = {k: v for k, v in metrics.get(task, {}).get(agent, {}).items()
                 if k in ("success_mean", "success_std", "success_ci", "time_mean", "time_std", "time_ci",
                          "seed_success")}
        counted = [r["extra"] for r in floats if r["extra"].get("spikes_per_action" if spiking else
                                                                "nonzero_per_action")]
        out[task] = {"float": {**entry, **({"spike_mismatch": 0.0} if spiking else {}), "energy": energy(counted)}}
        for bits in widths:
            seed_runs = [r for k, r in sorted(runs.items(), key=lambda item: item[0][-1])
                         if k[1] == task and r["extra"]["bits"] == bits]
            out[task][str(bits)] = {**precision_entry(seed_runs, ("fixed_point", task, bits), floats),
                                    "energy": energy([a for r in seed_runs for a in r["extra"]["integer_actors"]])}
    return out


def pooled_counts(evaluations, key):
    """{key: per layer, "actions"} of several evaluations -> the per-layer counts per action
    pooled by their actions (None without actions). Actors of other sizes (a chain's links:
    reach observes 9 values, transfer 6) pool each layer's total, one number per layer."""
    evaluations = [e for e in evaluations if e.get(key) and e.get("actions")]
    actions = sum(e["actions"] for e in evaluations)
    if not actions:
        return None
    counts = [[np.asarray(c, np.float64) for c in e[key]] for e in evaluations]
    if len({tuple(c.shape for c in layers) for layers in counts}) > 1:
        counts = [[np.array([c.sum()]) for c in layers] for layers in counts]
    return {key: [(sum(layers[l] * e["actions"] for layers, e in zip(counts, evaluations)) / actions).tolist()
                  for l in range(len(counts[0]))], "actions": actions}


def like_for_like_metrics(rows, fixed_runs, metrics, protocol, task=None, variant=None):
    """The like-for-like accountings of design §9 on `task` (None: the energy task;
    energy.like_for_like): fp32 from the evaluations' counts (mean over seeds, as the energy
    entry's), int8 from the 8-bit evaluations' (pooled by actions), Loihi's figure from the
    8-bit spiking actors' own spikes (their bias axons included) against the deep actor on a
    microcontroller; None without both kinds' counts. `variant` (suffix, protocol of an
    agent): both agents as the variants of rows "<task>_<suffix>" (the energy-aware actors,
    suffix "lean", lean_protocol)."""
    task, c = task or energy_task(), COMPARISONS[0] if COMPARISONS else None
    if task is None or c is None or (AGENTS[c.treatment].kind, AGENTS[c.baseline].kind) != ("spiking", "mlp"):
        return None
    env = make_env(task)
    suffix, own = variant or (None, lambda agent, p: p)
    s_key = d_key = f"{task}_{suffix}" if suffix else task
    s_label, d_label = (f"{a}-{suffix}" if suffix else a for a in (c.treatment, c.baseline))

    def float_counts(key, agent, counted):
        extras = [r["extra"][counted] for r in rows.get((key, agent), []) if r["extra"].get(counted)]
        return [np.mean([np.asarray(e[l]) for e in extras], axis=0) for l in range(len(extras[0]))] if extras else None

    def integer_counts(label, counted):
        runs = [r for k, r in fixed_runs.items() if k[1] == task and k[2] == f"{label}-8bit"]
        pooled = pooled_counts([a for r in runs for a in r["extra"]["integer_actors"]], counted)
        return pooled and pooled[counted]

    s_own, d_own = (agent_protocol(a, own(a, protocol)) for a in (c.treatment, c.baseline))
    deep_sizes = (env.obs_dim,) + tuple(d_own.actor_hidden) + (env.act_dim,)

    def spiking_of(per_layer):
        sizes = (2 * env.obs_dim,) + tuple(s_own.actor_hidden) + (len(per_layer[-1]),)
        readout = len(per_layer[-1]) if s_own.decoding == "population" else 0
        return spiking_counts(sizes, s_own.timesteps, per_layer, readout)

    spikes = float_counts(s_key, c.treatment, "spikes_per_action")
    nonzero = float_counts(d_key, c.baseline, "nonzero_per_action")
    if spikes is None or nonzero is None:
        return None
    spikes_8, nonzero_8 = integer_counts(s_label, "spikes_per_action"), integer_counts(d_label,
                                                                                       "nonzero_per_action")
    fixed = (metrics.get("energy_aware", {}).get(c.treatment, {}).get(task) if suffix else
             metrics.get("fixed_point", {}).get(task))
    chip = (fixed or {}).get("8", {}).get("energy")
    loihi = chip["energy_loihi_bias_axons_J"] if chip else None
    if loihi is None and not suffix:
        loihi = metrics.get("energy", {}).get(c.treatment, {}).get("energy_loihi_J")
    out = like_for_like(spiking_of(spikes), deep_counts(deep_sizes, nonzero), (c.treatment, c.baseline),
                        spiking_of(spikes_8) if spikes_8 else None,
                        deep_counts(deep_sizes, nonzero_8) if nonzero_8 else None, loihi)
    out["loihi_from"] = "8-bit" if chip else "float"
    out["success"] = {c.treatment: metrics.get(s_key, {}).get(c.treatment, {}).get("success_mean"),
                      c.baseline: metrics.get(d_key, {}).get(c.baseline, {}).get("success_mean")}
    return out


def energy_aware_metrics(rows, fixed_runs, metrics, protocol, suffix="lean"):
    """The energy-aware actors on the tasks declared `lean` (design §9): {agent: {task:
    {"float": its evaluation's entry, "8": at 8 bits (precision_entry, energy)}},
    "like_for_like": {task: the two against each other (like_for_like_metrics)}}; None
    without their rows. `protocol`: the run's; a variant's is lean_protocol's."""
    out = {}
    for agent in AGENTS:
        tail, label = f"_{suffix}", f"{agent}-{suffix}-"
        own_rows = {(row_task(key), a): v for (key, a), v in rows.items() if key.endswith(tail) and a == agent}
        if not own_rows:
            continue
        own_runs = {(k[0], k[1], k[2].replace(label, f"{agent}-"), k[3]): r
                    for k, r in fixed_runs.items() if k[2].startswith(label)}
        own_metrics = {row_task(k): v for k, v in metrics.items() if k.endswith(tail)}
        out[agent] = fixed_point_metrics(own_runs, own_rows, own_metrics, lean_protocol(agent, protocol), agent)
    if not out:
        return None
    same = {task: like_for_like_metrics(rows, fixed_runs, {**metrics, "energy_aware": out}, protocol, task,
                                        (suffix, lean_protocol))
            for task in TASKS if TASKS[task].lean and TASKS[task].trained}
    if any(same.values()):
        out["like_for_like"] = {t: v for t, v in same.items() if v}
    return out


def build_metrics(runs, protocol, config, wall_s, machine_speed=None, generalisation=None, speed=None, jobs=None):
    """runs: {(table key, agent): [per-seed run dicts]} -> the metrics.json dict (design §8).
    machine_speed: reach control steps/s on one core at the start, the older unit S;
    speed: the run's machine speed (snnrl.run.speed.run_speed); jobs: their CPU and wall
    seconds."""
    metrics = {"config": config, "wall_s": wall_s}
    if speed:
        metrics["speed"] = speed
    if jobs:
        metrics["job_seconds"] = jobs
    if machine_speed:
        metrics["machine_speed"] = machine_speed
        metrics["normalised_minutes"] = wall_s / 60 * machine_speed / REFERENCE_SPEED
        metrics["budget_minutes"] = BUDGET_MINUTES * REFERENCE_SPEED / machine_speed
    for key in table_keys():
        entries = {agent: task_metrics(runs[(key, agent)], (key, agent)) for agent in AGENTS
                   if runs.get((key, agent))}
        if entries:
            metrics[key] = entries
    comparisons = {comparison_key(key, c): comparison_metrics(runs, key, c) for key in table_keys()
                   for c in COMPARISONS}
    if any(comparisons.values()):
        metrics["comparison"] = {k: v for k, v in comparisons.items() if v}
    if generalisation:
        metrics["generalisation"] = generalisation_metrics(generalisation)
    energy = energy_metrics(runs, protocol)
    if energy:
        metrics["energy"] = energy
    return metrics


def ablation_metrics(runs, ablations):
    """{(task, label, seed): run} of the ABLATIONS variants -> {task: {label: entry}}."""
    out = {}
    for label, (_, agent, changes) in ablations.items():
        for task in sorted({k[0] for k in runs if k[1] == label}):
            seeds = [runs[k] for k in sorted(runs) if k[:2] == (task, label)]
            entry = task_metrics(seeds, (task, label))
            entry["agent"], entry["changes"] = agent, {k: str(v) for k, v in changes.items()}
            out.setdefault(task, {})[label] = entry
    return out


def write_metrics(path, metrics):
    write_atomic(path, json.dumps(metrics, indent=1, default=float) + "\n")

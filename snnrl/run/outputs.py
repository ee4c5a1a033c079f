"""What a finished run writes (design §8): the paper's figures, the views of the agent, the
NIR files, metrics.json, REPORT.md and, when asked, README.md's Results section.

Everything is read from the run's records, grouped by table row: {(table key, agent):
[run per seed]}, where a table key is a task ("reach") or its paper's-algorithm row
("reach_plain"). The figures each task declares (tasks.Figure) are drawn here from them.
"""

import time
from pathlib import Path

from snnrl import neuromorphic
from snnrl.experiments import ABLATIONS, AGENTS, lean_variants, plain_variants, summarise
from snnrl.results import figures as F
from snnrl.results import metrics as M
from snnrl.results import report
from snnrl.results.animation import frame_step, save_gif, view_options
from snnrl.results.episode import record_episode
from snnrl.results.raster import fig_spikes
from snnrl import blas
from snnrl.files import write_atomic
from snnrl.checkpoints import actor_from_checkpoint
from snnrl.run.jobs import job_path
from snnrl.tasks import TASKS, env_settings, trained_tasks

README_START, README_END = "<!-- results:start -->", "<!-- results:end -->"


def group(options, runs):
    """The runs of collect() as (rows, ablations, generalisation): rows {(table key, agent):
    [run per seed]}, ablations {(task, label, seed): run}, generalisation {(task, agent):
    [run per seed]}."""
    plain, lean = plain_variants(), lean_variants()
    rows, ablations, generalisation = {}, {}, {}
    for (kind, task, label, seed), run in sorted(runs.items(), key=lambda item: item[0][-1]):
        if kind == "generalisation":
            generalisation.setdefault((task, label), []).append(run)
        elif label in ABLATIONS:
            ablations[(task, label, seed)] = run
        elif label in plain:
            rows.setdefault((f"{task}_plain", plain[label]), []).append(run)
        elif label in lean:
            rows.setdefault((f"{task}_lean", lean[label]), []).append(run)
        elif task in options.tasks and label in AGENTS:
            rows.setdefault((task, label), []).append(run)
    return rows, ablations, generalisation


def draw(figure, task, rows, out):
    """One declared figure of `task` from the rows' records; None without records."""
    def records(agent):
        return [run["records"] for run in rows.get((task.name, agent), [])]

    path, placements = out / figure.file, task.evaluation
    if figure.kind in ("success_bars", "time_bars"):
        agents = [a for a in AGENTS if records(a)]
        if not agents:
            return None
        summaries = {a: summarise(M.merge_seeds(records(a))) for a in agents}
        per_seed = {a: [summarise(r) for r in records(a)] for a in agents}
        bars = F.fig_success_bars if figure.kind == "success_bars" else F.fig_time_bars
        return bars(summaries, path, figure.title, seed_summaries=per_seed)
    first = records(figure.agent)[:1]   # seed 0 of the figure's agent
    if not first:
        return None
    if figure.kind == "elliptical":
        return F.fig_elliptical(first[0][0], placements[0], path, figure.title)
    if figure.kind == "heatmaps":
        return F.fig_heatmaps(first[0], placements, path, figure.title, figure.options.get("desired", "x_first"))
    if figure.kind == "end_to_end":
        return F.fig_end_to_end(first[0], placements, path, figure.title)
    raise ValueError(f"task {task.name!r} declares a figure of unknown kind {figure.kind!r}")


def write_figures(rows, out):
    """Every task's declared figures, then the training curves of every trained task."""
    figures = [draw(figure, task, rows, out) for task in TASKS.values() for figure in task.figures]
    curves = {(t, a): [run["train"] for run in rows[(t, a)]] for t in trained_tasks()
              for a in AGENTS if (t, a) in rows}
    figures.append(F.fig_training_curves(curves, out / "training_curves.png",
                                         "Training: success over the last 20 episodes"))
    return [f for f in figures if f]


def write_views(out_dir, checkpoints, agent, every=None):
    """episode_<task>_<agent>.gif for every task declared with views whose checkpoints are
    given (`checkpoints`: {task: path}; a chained task needs its parts'), on
    view_options(task, seed 0), and fig_spikes.png of the first such episode of a spiking
    actor. The GIFs show every `every`-th control step; None: every one up to MAX_FRAMES
    frames, beyond that every 2nd, 3rd... (the GIF's heading says which). Returns the files
    written."""
    out = Path(out_dir)
    actors = {task: actor_from_checkpoint(path, rng=0, task=task, agent=agent)[0]
              for task, path in checkpoints.items()}
    files = []
    for task in (t for t in TASKS.values() if t.views):
        parts = task.chain or (task.name,)
        if not all(part in actors for part in parts):
            continue
        record = record_episode(task.name, actors[parts[0]], view_options(task.name),
                                *[actors[part] for part in parts[1:]], agent=agent)
        if record["spikes"][0] is not None and not any(f.endswith("fig_spikes.png") for f in files):
            files.append(fig_spikes(record, out / "fig_spikes.png"))
        files.append(save_gif(record, out / f"episode_{task.name}_{agent}.gif", every or frame_step(record)))
    return files


def write_run_views(out, options, seed):
    """The spike raster and the episode GIFs of seed's best checkpoints (snnrl.results.animation)."""
    wanted = {part for task in options.tasks if TASKS[task].views for part in TASKS[task].chain or (task,)}
    files = []
    for agent in options.agent_names:
        checkpoints = {t: job_path(out, "checkpoints", t, agent, seed) for t in wanted}
        files += write_views(out, {t: p for t, p in checkpoints.items() if p.exists()}, agent)
    return files


def export_nir(out, log):
    """The spiking actors' checkpoints as NIR graphs in out/nir/ (design §12), or, without the
    optional `nir` package, the line that says how to get it."""
    hint = neuromorphic.missing_nir()
    if hint:
        log(f"[run] {hint}")
        return {"missing": hint}
    paths = neuromorphic.export_checkpoints(sorted((out / "checkpoints").glob("*.npz")), out)
    log(f"[run] NIR: {len(paths)} spiking actors in {out / 'nir'}/")
    return {"files": [str(Path(p).relative_to(out)) for p in paths]}


def update_readme(readme, tables):
    """Replace README.md's Results section between its markers with the run's tables.
    Returns what happened: "updated", "unchanged" (the same tables) or "no markers"."""
    text = readme.read_text()
    if README_START not in text or README_END not in text:
        return "no markers"
    head, rest = text.split(README_START, 1)
    _, tail = rest.split(README_END, 1)
    new = f"{head}{README_START}\n{tables}\n{README_END}{tail}"
    if new == text:
        return "unchanged"
    write_atomic(readme, new)
    return "updated"


def write_outputs(options, protocol, out, seeds, runs, redone, readings, jobs, started, log):
    """Figures, views, NIR files, metrics.json, REPORT.md and (--update-readme) README's
    Results; `readings` (speed.Readings) reads the machine speed once more before
    metrics.json, `jobs` the computed jobs' CPU and wall seconds. Returns the metrics."""
    rows, ablations, generalisation = group(options, runs)
    figures = write_figures(rows, out) + write_run_views(out, options, seeds[0])
    nir_files = export_nir(out, log)
    readings.read("after the outputs")
    wall_s = time.time() - started
    config = {"command": options.command, "quick": options.quick, "seeds": seeds, "only": list(options.tasks),
              "jobs": options.jobs, "dask": options.dask, "ablations": options.ablations, "blas": blas.info(),
              "protocol": protocol.to_dict(), "env": {task: env_settings(task) for task in trained_tasks()}}
    if options.agents:
        config["agents"] = list(options.agents)
    metrics = M.build_metrics(rows, protocol, config, wall_s, readings.entries[0]["rates"]["pymunk"], generalisation,
                              readings.summary(wall_s), jobs)
    if ablations:
        metrics["ablations"] = M.ablation_metrics(ablations, ABLATIONS)
    fixed = {k: r for k, r in runs.items() if k[0] == "fixed_point"}
    if fixed:
        spiking = next(a for a in AGENTS if AGENTS[a].kind == "spiking")   # the run's integer actors
        metrics["fixed_point"] = M.fixed_point_metrics(fixed, rows, metrics, protocol, spiking)
        deep = {a: M.fixed_point_metrics(fixed, rows, metrics, protocol, a) for a in AGENTS
                if AGENTS[a].kind == "mlp" and any(k[2].startswith(f"{a}-") for k in fixed)}
        if deep:   # the MLP actors at 8 bits (snnrl.int_mlp), keyed by agent
            metrics["fixed_point_mlp"] = deep
    if metrics.get("energy"):
        same = M.like_for_like_metrics(rows, fixed, metrics, protocol)
        if same:
            metrics["energy"]["like_for_like"] = same
    lean = M.energy_aware_metrics(rows, fixed, metrics, protocol)
    if lean:
        metrics["energy_aware"] = lean
    if redone:
        metrics["redone"] = redone
    metrics["nir"] = nir_files
    M.write_metrics(out / "metrics.json", metrics)
    report.write_report(out / "REPORT.md", metrics, figures, options.command)
    if options.update_readme:   # the clone's README.md, beside the package
        readme = Path(__file__).resolve().parents[2] / "README.md"
        status = update_readme(readme, report.results_tables(metrics)) if readme.exists() else "no README.md"
        log(f"[run] {readme} Results section: {status}")
    log(f"[run] done in {(time.time() - started) / 60:.1f} min: {out / 'REPORT.md'}")
    log(f"[run] {report.budget_line(metrics)}")
    return metrics

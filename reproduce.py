"""Every experiment of the paper in one command (SPEC §8).

    python reproduce.py                 # everything: 3 tasks + chained, both agents, 3 seeds
    python reproduce.py --quick         # tiny budgets, the same code path, every output

Writes to --out (default results/): metrics.json, REPORT.md, the figures of the paper
(fig3_elliptical.png, fig5-fig11) and training_curves.png; checkpoints/ and evals/ keep
each finished training and evaluation, so an interrupted run resumes where it stopped
(--retrain starts afresh). A full default run also rewrites README.md's Results section.
"""

import argparse
import os
import sys
import time
from pathlib import Path

TASK_CHOICES = ("reach", "transfer", "end_to_end", "chained")
README_START, README_END = "<!-- results:start -->", "<!-- results:end -->"


def positive_int(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def task_list(text):
    tasks = [t.strip() for t in text.split(",") if t.strip()]
    unknown = [t for t in tasks if t not in TASK_CHOICES]
    if unknown or not tasks:
        raise argparse.ArgumentTypeError(
            f"unknown task(s) {', '.join(unknown) or repr(text)}; valid: {', '.join(TASK_CHOICES)}")
    return tuple(t for t in TASK_CHOICES if t in tasks)


def parse_args(argv):
    parser = argparse.ArgumentParser(description="Reproduce every table and figure of the paper.")
    parser.add_argument("--quick", action="store_true", help="tiny budgets, same code path (< 2 min)")
    parser.add_argument("--seeds", type=positive_int, help="independent training runs (default 3; --quick 1)")
    parser.add_argument("--out", default="results", help="output folder (default results/)")
    parser.add_argument("--jobs", type=positive_int, default=os.cpu_count() or 1,
                        help="parallel processes (default: the machine's cores)")
    parser.add_argument("--only", type=task_list, default=TASK_CHOICES,
                        help=f"comma-separated subset of {','.join(TASK_CHOICES)}")
    parser.add_argument("--retrain", action="store_true", help="ignore finished checkpoints")
    parser.add_argument("--dask", metavar="ADDRESS", help="run the jobs on a Dask cluster: a scheduler's "
                        "address (tcp://host:8786), or 'local' for a LocalCluster of --jobs workers "
                        "(optional extra: pip install -e \".[cluster]\")")
    parser.add_argument("--ablations", action="store_true", help="also train the reach variants of "
                        "snnrl.experiments.ABLATIONS (rate decoding, Bernoulli input, white noise; plain DDPG is "
                        "in every run)")
    parser.add_argument("--episodes", type=positive_int, help="episodes per training environment "
                        "(default: the paper's 100; --quick 2)")
    parser.add_argument("--trials", type=positive_int, help="trials per evaluation environment "
                        "(default: the paper's 50 / 17 / 50; --quick 2)")
    return parser.parse_args(argv)


def make_protocol(args):
    from dataclasses import replace

    from snnrl.ddpg import DDPGConfig
    from snnrl.experiments import EVAL_TRIALS, Protocol
    if args.quick:
        protocol = Protocol(episodes_per_env=2, actor_hidden=(64, 64), select_every=2, select_trials=1,
                            eval_trials={task: 2 for task in EVAL_TRIALS}, chained_trials=2,
                            generalisation_configs=20, generalisation_trials=1,
                            ddpg=DDPGConfig(critic_hidden=(64, 64), batch_size=32, warmup_steps=100,
                                            noise_decay_steps=1000))
    else:
        protocol = Protocol()
    if args.episodes:
        protocol = replace(protocol, episodes_per_env=args.episodes)
    if args.trials:
        protocol = replace(protocol, eval_trials={task: args.trials for task in EVAL_TRIALS},
                           chained_trials=args.trials, generalisation_trials=args.trials)
    return protocol


def machine_speed(steps=2000):
    """Reach control steps per second on one core, random actions, resets included (what
    benchmarks/bench_world.py counts): the wall times of a run scale with it, so the
    report gives it beside them. Measured before the trainings start; other work on the
    machine at the time lowers it, as it lengthens the run."""
    import numpy as np
    from snnrl.tasks import make_env
    env, rng = make_env("reach", seed=0), np.random.default_rng(0)
    env.reset()
    start = time.perf_counter()
    for action in rng.uniform(-1.0, 1.0, (steps, env.act_dim)):
        if any(env.step(action)[2:4]):   # terminated or truncated
            env.reset()
    return steps / (time.perf_counter() - start)


# ---- outputs -------------------------------------------------------------------------

def write_figures(grouped, out):
    """The paper's figures from the run's records, grouped {(table key, agent): [run per seed]}."""
    from snnrl import plots
    from snnrl.configs import EVAL_CONFIGS
    from snnrl.experiments import AGENTS, summarise
    from snnrl.metrics import merge_seeds
    figures = []

    def records(task, agent):
        return [run["records"] for run in grouped.get((task, agent), [])]

    def bars(task, success_name, time_name, number):
        agents = [a for a in AGENTS if records(task, a)]
        if not agents:
            return
        summaries = {a: summarise(merge_seeds(records(task, a))) for a in agents}
        per_seed = {a: [summarise(r) for r in records(task, a)] for a in agents}
        what = {"reach": "box reach", "transfer": "box transfer"}[task]
        figures.append(plots.fig_success_bars(summaries, out / success_name, f"Fig. {number}: {what}, "
                                              "success per environment", seed_summaries=per_seed))
        figures.append(plots.fig_time_bars(summaries, out / time_name, f"Fig. {number + 1}: {what}, "
                                           "execution time per environment", seed_summaries=per_seed))

    reach, transfer, end_to_end = (records(task, "hybrid")[:1] for task in ("reach", "transfer", "end_to_end"))
    if reach:
        figures.append(plots.fig_elliptical(reach[0][0], EVAL_CONFIGS["reach"][0], out / "fig3_elliptical.png",
                                            "Fig. 3: the elliptical (x-first) approach, hybrid DDPG"))
        figures.append(plots.fig_heatmaps(reach[0], EVAL_CONFIGS["reach"], out / "fig7_reach_heatmaps.png",
                                          "Fig. 7: box reach, hybrid DDPG, visited positions", "reach"))
    bars("reach", "fig5_reach_success.png", "fig6_reach_time.png", 5)
    bars("transfer", "fig8_transfer_success.png", "fig9_transfer_time.png", 8)
    if transfer:
        figures.append(plots.fig_heatmaps(transfer[0], EVAL_CONFIGS["transfer"], out / "fig10_transfer_heatmaps.png",
                                          "Fig. 10: box transfer, hybrid DDPG, visited positions", "transfer"))
    if end_to_end:
        figures.append(plots.fig_end_to_end(end_to_end[0], EVAL_CONFIGS["end_to_end"], out / "fig11_end_to_end.png",
                                            "Fig. 11: end-to-end learning, hybrid DDPG"))
    curves = {(t, a): [run["train"] for run in grouped[(t, a)]] for t in ("reach", "transfer", "end_to_end")
              for a in AGENTS if (t, a) in grouped}
    figures.append(plots.fig_training_curves(curves, out / "training_curves.png",
                                             "Training: success over the last 20 episodes"))
    return figures


def write_views(out, only, seed):
    """The spike raster and the episode GIFs of seed's best checkpoints (snnrl.animate)."""
    from snnrl import jobs
    from snnrl.animate import write_views
    from snnrl.experiments import AGENTS
    trained = [t for t in ("reach", "transfer") if t in only or "chained" in only]
    files = []
    for agent in AGENTS:
        paths = [jobs.job_path(out, "checkpoints", t, agent, seed) if t in trained else None
                 for t in ("reach", "transfer")]
        files += write_views(out, *paths, agent=agent)
    return files


def export_nir(out):
    """The hybrid checkpoints as NIR graphs in out/nir/ (SPEC §12), or, without the optional
    `nir` package, the line that says how to get it."""
    from snnrl import neuromorphic
    hint = neuromorphic.missing_nir()
    if hint:
        print(f"[run] {hint}", flush=True)
        return {"missing": hint}
    paths = neuromorphic.export_checkpoints(sorted((out / "checkpoints").glob("*.npz")), out)
    print(f"[run] NIR: {len(paths)} spiking actors in {out / 'nir'}/", flush=True)
    return {"files": [str(Path(p).relative_to(out)) for p in paths]}


def update_readme(readme, tables):
    """Replace README.md's Results section between its markers with the run's tables.
    Returns what happened: "updated", "unchanged" (the same tables) or "no markers"."""
    from snnrl.files import write_atomic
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


def job_list(args, protocol, out, seeds):
    """The run's jobs: trainings, then what needs them: evaluations, the generalisation
    evaluations, the chained evaluations."""
    from snnrl import jobs
    from snnrl.experiments import ABLATIONS, AGENTS, PLAIN_TASKS, PLAIN_VARIANTS, ablation_protocol
    train_tasks = [t for t in ("end_to_end", "transfer", "reach")
                   if t in args.only or (t in ("reach", "transfer") and "chained" in args.only)]
    plain = ablation_protocol(protocol, {"plain": True})
    variants = [(task, agent, None, protocol) for task in train_tasks for agent in AGENTS]
    variants += [(task, agent, label, plain) for task in train_tasks if task in PLAIN_TASKS and task in args.only
                 for label, agent in PLAIN_VARIANTS.items()]
    if args.ablations:
        variants += [("reach", agent, label, ablation_protocol(protocol, changes))
                     for label, (agent, changes) in ABLATIONS.items()]
    # the longest first, so that short jobs fill the last minutes: a hybrid update costs about
    # twice a deep actor's, and end_to_end trains longest (benchmarks/README.md)
    variants.sort(key=lambda v: (v[1] != "hybrid", ("end_to_end", "reach", "transfer").index(v[0])))
    trainings = [jobs.training_job(out, t, a, s, p, label) for t, a, label, p in variants for s in seeds]
    evaluations = [jobs.evaluation_job(out, t, a, s, p, label) for t, a, label, p in variants for s in seeds
                   if t in args.only or label]
    generalisation = [jobs.generalisation_job(out, t, a, s, protocol) for t in ("reach", "transfer")
                      if t in args.only for a in AGENTS for s in seeds]
    chained = [jobs.chained_job(out, a, s, protocol) for a in AGENTS for s in seeds] \
        if "chained" in args.only else []
    return trainings + evaluations + generalisation + chained


def collect(results):
    """The jobs' results as {(kind, task, label, seed): run}: kind "eval" with "train",
    "records" and "extra"; "generalisation" and "chained" with "records" and "extra"."""
    runs = {}
    for name, result in results.items():
        if name[0] == "train":
            continue
        records, extra = result
        runs[name] = {"records": records, "extra": extra}
        if name[0] == "eval":
            train = results[("train",) + name[1:]]
            runs[name]["train"] = {k: v for k, v in train.items() if k not in ("best_actor", "final_actor")}
    return runs


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"   # before numpy loads BLAS, here and in the workers (snnrl.blas)
    from snnrl.executors import ClusterUnavailable, make_executor
    from snnrl.files import FolderLock, FolderLocked, remove_stale_temporaries
    from snnrl.jobs import JobFailed, run_jobs

    started = time.time()
    protocol = make_protocol(args)
    seeds = list(range(args.seeds or (1 if args.quick else 3)))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        with FolderLock(out):
            remove_stale_temporaries(out)
            jobs = job_list(args, protocol, out, seeds)
            executor = make_executor(args.jobs, args.dask)
            speed = machine_speed()
            where = f"the Dask cluster at {args.dask}" if args.dask else f"{args.jobs} processes"
            print(f"[run] {sum(j.name[0] == 'train' for j in jobs)} trainings on {where}, output in {out}/ "
                  f"(this machine: {speed:,.0f} reach control steps/s on one core)", flush=True)
            try:
                results, redone = run_jobs(jobs, executor, args.retrain, started=started)
            except BaseException:
                executor.close(abandon=True)
                raise
            executor.close()
            write_outputs(args, argv, protocol, out, seeds, collect(results), redone, speed, started)
    except (FolderLocked, ClusterUnavailable) as err:
        print(f"[run] {err}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print(f"\n[run] interrupted: the finished trainings and evaluations stay in {out}/; "
              "the same command resumes from them", flush=True)
        sys.exit(130)
    except JobFailed as err:
        sys.exit(f"[run] stopped: {err}")
    except OSError as err:
        sys.exit(f"[run] stopped: {err}")


def write_outputs(args, argv, protocol, out, seeds, runs, redone, speed, started):
    """Figures, metrics.json, REPORT.md and (a full default run) README's Results."""
    from snnrl import blas, metrics as M, report
    from snnrl.configs import TASKS
    from snnrl.experiments import ABLATIONS, AGENTS, PLAIN_VARIANTS
    from snnrl.tasks import env_settings

    grouped, ablations, generalisation = {}, {}, {}
    for name, run in sorted(runs.items(), key=lambda item: item[0][-1]):
        kind, task, label, seed = ("chained", None, *name[1:]) if name[0] == "chained" else name
        if kind == "generalisation":
            generalisation.setdefault((task, label), []).append(run)
        elif label in ABLATIONS:
            ablations[(task, label, seed)] = run
        elif label in PLAIN_VARIANTS:
            grouped.setdefault((f"{task}_plain", PLAIN_VARIANTS[label]), []).append(run)
        elif kind == "chained" or (task in args.only and label in AGENTS):
            grouped.setdefault((task or "chained", label), []).append(run)
    figures = write_figures(grouped, out) + write_views(out, args.only, seeds[0])
    nir_files = export_nir(out)
    command = ("python reproduce.py " + " ".join(sys.argv[1:] if argv is None else argv)).strip()
    config = {"command": command, "quick": args.quick, "seeds": seeds, "only": list(args.only),
              "jobs": args.jobs, "dask": args.dask, "ablations": args.ablations, "blas": blas.info(),
              "protocol": protocol.to_dict(), "env": {task: env_settings(task) for task in TASKS}}
    metrics = M.build_metrics(grouped, protocol, config, time.time() - started, speed, generalisation)
    if ablations:
        metrics["ablations"] = M.ablation_metrics(ablations, ABLATIONS)
    if redone:
        metrics["redone"] = redone
    metrics["nir"] = nir_files
    M.write_metrics(out / "metrics.json", metrics)
    report.write_report(out / "REPORT.md", metrics, figures, command)
    default_run = not (args.quick or args.episodes or args.trials or args.seeds not in (None, 3)) \
        and args.only == TASK_CHOICES and out.resolve() == Path("results").resolve()
    if default_run:
        status = update_readme(Path(__file__).with_name("README.md"), report.results_tables(metrics))
        print(f"[run] README.md Results section: {status}", flush=True)
    print(f"[run] done in {(time.time() - started) / 60:.1f} min: {out / 'REPORT.md'}", flush=True)


if __name__ == "__main__":
    main()

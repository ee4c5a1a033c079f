"""The job plan of a run (design §8): what `python reproduce.py` does, callable from Python.

    from snnrl.run.plan import Options, run
    metrics = run(Options(quick=True))          # the dict written to results/quick/metrics.json

`Options` are reproduce.py's flags. `job_list` reads the task and agent registries: every
agent trained on every trained task asked for (or needed by a chained one), the paper's
algorithm (plain DDPG) beside the default on the tasks declared `plain`, the ablations if
asked; then what needs the trainings: evaluations, generalisation evaluations, chained
evaluations, the spiking actors at 8, 6 and 4 bits and the MLP actors at 8 on the tasks
declared `fixed_point` (design §15, §9). `run` takes the output folder's lock, measures the machine's speed
(snnrl.run.speed, as many readers at once as it has processes; again after the jobs and
after the outputs), runs the jobs on the executor
(snnrl.run.executors) and writes the outputs (snnrl.run.outputs).

    plan (Options -> jobs) -> run_jobs (jobs -> executor -> files under out/) -> outputs
    (records -> metrics.json -> REPORT.md, figures, views, NIR files)
"""

import os
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from snnrl.ddpg import DDPGConfig
from snnrl.experiments import ABLATIONS, AGENTS, Protocol, ablation_protocol, lean_protocol, lean_variants, plain_variants
from snnrl.run import jobs as J
from snnrl.run.executors import catching_interrupts, make_executor, require_cluster
from snnrl.files import FolderLock, remove_stale_temporaries
from snnrl.run.log import RunProgress, say
from snnrl.run.outputs import write_outputs
from snnrl.run.speed import Readings, step_rate
from snnrl.tasks import TASKS, trained_tasks

DEFAULT_OUT, QUICK_OUT = "results", os.path.join("results", "quick")


@dataclass(frozen=True)
class Options:
    """What a run is asked to do: reproduce.py's flags."""

    quick: bool = False
    """tiny budgets, the same code path (under 2 minutes)"""
    seeds: int = None
    """independent training runs (None: 3; --quick: 1)"""
    out: str = None
    """output folder (None: results/, or results/quick/ with quick)"""
    jobs: int = os.cpu_count() or 1
    """parallel processes"""
    only: tuple = None
    """the tasks to run (None: every declared task)"""
    agents: tuple = None
    """the agents to train (None: every declared agent)"""
    retrain: bool = False
    """train and evaluate again, keeping the earlier files aside"""
    dask: str = None
    """a Dask scheduler's address, or "local" (snnrl.run.cluster)"""
    ablations: bool = False
    """also train the reach variants of experiments.ABLATIONS"""
    episodes: int = None
    """episodes per training environment (None: the paper's 100; quick: 2)"""
    trials: int = None
    """trials per evaluation environment (None: each task's; quick: 2)"""
    update_readme: bool = False
    """rewrite README.md's Results section with this run's tables"""
    command: str = "python reproduce.py"
    """the command line, for the report"""

    @property
    def tasks(self):
        return tuple(self.only or TASKS)

    @property
    def agent_names(self):
        return tuple(self.agents or AGENTS)

    @property
    def folder(self):
        return Path(self.out or (QUICK_OUT if self.quick else DEFAULT_OUT))

    @property
    def seed_list(self):
        return list(range(self.seeds or (1 if self.quick else 3)))

    @property
    def is_default(self):
        """The full default run: the paper's budgets, every task and agent, 3 seeds."""
        return not (self.quick or self.episodes or self.trials or self.seeds not in (None, 3)
                    or self.only or self.agents)


def make_protocol(options):
    """The run's Protocol: the defaults, --quick's tiny budgets, --episodes and --trials."""
    trained = trained_tasks()
    if options.quick:
        protocol = Protocol(episodes_per_env=2, actor_hidden=(64, 64), select_every=2, select_trials=1,
                            eval_trials={task: 2 for task in trained}, chained_trials=2,
                            generalisation_configs=20, generalisation_trials=1,
                            ddpg=DDPGConfig(critic_hidden=(64, 64), batch_size=32, warmup_steps=100,
                                            noise_decay_steps=1000))
    else:
        protocol = Protocol()
    if options.episodes:
        protocol = replace(protocol, episodes_per_env=options.episodes)
    if options.trials:
        protocol = replace(protocol, eval_trials={task: options.trials for task in trained},
                           chained_trials=options.trials, generalisation_trials=options.trials)
    return protocol


def machine_speed(steps=2000):
    """Reach control steps per second on one core, random actions, resets included (what
    benchmarks/bench_world.py counts): the older unit S of design §8, one part of the
    machine speed of snnrl.run.speed."""
    return step_rate("reach", np.random.default_rng(0), steps)


# The cost of a run, in the plan's units: a training costs its task's and its agent's
# training_cost times its episodes per environment; an evaluation, EVALUATION_COST. A unit's
# seconds come from the last full default run (README Results), scaled by the machine speed
# (snnrl.run.speed; the run's mean over its readings).
REFERENCE_RUN = {"minutes": 68.0, "speed": 11_083, "processes": 2}   # 2026-12-20, 1c16bf7
EVALUATION_COST = 5.0   # an evaluation job against a training of cost 1 x 1 x 100 episodes: 5%


def job_costs(options, protocol, jobs):
    """{job name: relative cost} of `jobs` (job_list's)."""
    costs = {("train", task, label or agent, seed): TASKS[task].training_cost * AGENTS[agent].training_cost
             * variant.episodes_per_env for task, agent, label, variant in training_variants(options, protocol)
             for seed in options.seed_list}
    return {job.name: costs.get(job.name, EVALUATION_COST) for job in jobs}


def seconds_per_cost(speed, processes):
    """Wall seconds per unit of cost on `processes` at `speed` (snnrl.run.speed's), from
    REFERENCE_RUN: the default run's cost took its minutes there."""
    default = Options()
    protocol = make_protocol(default)
    reference = sum(job_costs(default, protocol, job_list(default, protocol, Path("."), default.seed_list)).values())
    process_seconds = REFERENCE_RUN["minutes"] * 60 * REFERENCE_RUN["processes"] * REFERENCE_RUN["speed"] / speed
    return process_seconds / reference / processes


def training_variants(options, protocol):
    """(task, agent, label, protocol) of every training of the run, the longest first (so
    short jobs fill the run's last minutes): label None is the agent's default training."""
    only, agents = options.tasks, options.agent_names
    trained = [t for t in trained_tasks() if t in only or any(t in TASKS[c].chain for c in only)]
    plain = ablation_protocol(protocol, {"plain": True})
    variants = [(task, agent, None, protocol) for task in trained for agent in agents]
    variants += [(task, agent, label, plain) for task in trained if TASKS[task].plain and task in only
                 for label, agent in plain_variants(agents).items()]
    variants += [(task, agent, label, lean_protocol(agent, protocol)) for task in lean_tasks(options)
                 for label, agent in lean_variants(agents).items()]
    if options.ablations:
        variants += [(task, agent, label, ablation_protocol(protocol, changes))
                     for label, (task, agent, changes) in ABLATIONS.items()]
    variants.sort(key=lambda v: (-AGENTS[v[1]].training_cost, -TASKS[v[0]].training_cost))
    return variants


def lean_tasks(options):
    """The trained tasks the energy-aware actors train on: those declared `lean` that the
    run asks for, or that a chain declared `lean` it asks for needs."""
    only = options.tasks
    return [t for t in trained_tasks() if TASKS[t].lean and (
        t in only or any(t in TASKS[c].chain and TASKS[c].lean for c in only))]


def job_list(options, protocol, out, seeds):
    """The run's jobs: trainings, then what needs them: evaluations, the generalisation
    evaluations, the chained evaluations, the fixed-point evaluations."""
    only, agents = options.tasks, options.agent_names
    variants = training_variants(options, protocol)
    trainings = [J.training_job(out, t, a, s, p, label) for t, a, label, p in variants for s in seeds]
    evaluations = [J.evaluation_job(out, t, a, s, p, label) for t, a, label, p in variants for s in seeds
                   if t in only or label]
    generalisation = [J.generalisation_job(out, t, a, s, protocol) for t in trained_tasks()
                      if TASKS[t].generalise and t in only for a in agents for s in seeds]
    chained = [J.evaluation_job(out, c, a, s, protocol) for c in only if TASKS[c].chain
               for a in agents for s in seeds]
    # what a chip runs (design §15), and the MLP actors at 8 bits for the energy (design §9)
    fixed = [J.fixed_point_job(out, t, a, s, protocol, bits, AGENTS[a].kind) for t in only if TASKS[t].fixed_point
             for a in agents for bits in J.fixed_point_bits(AGENTS[a].kind) for s in seeds]
    # the energy-aware actors: their chains, and at 8 bits wherever they run (design §9)
    variants = lean_variants(agents)
    lean_only = [t for t in only if TASKS[t].lean and all(p in lean_tasks(options) for p in TASKS[t].chain)]
    chained += [J.evaluation_job(out, c, a, s, lean_protocol(a, protocol), label) for c in lean_only
                if TASKS[c].chain for label, a in variants.items() for s in seeds]
    fixed += [J.fixed_point_job(out, t, a, s, lean_protocol(a, protocol), 8, AGENTS[a].kind, label)
              for t in lean_only for label, a in variants.items() for s in seeds]
    return trainings + evaluations + generalisation + chained + fixed


def collect(results):
    """The jobs' results as {(kind, task, label, seed): run}: kind "eval" with "records",
    "extra" and (of a trained task) "train"; "generalisation" with "records" and "extra"."""
    runs = {}
    for name, result in results.items():
        if name[0] == "train":
            continue
        records, extra = result
        runs[name] = {"records": records, "extra": extra}
        train = results.get(("train",) + name[1:])
        if name[0] == "eval" and train is not None:
            runs[name]["train"] = {k: v for k, v in train.items() if k not in ("best_actor", "final_actor")}
    return runs


class OutputUnwritable(OSError):
    """--out names a folder that cannot be made or written to."""


def check_writable(out):
    """Make `out` (and its parents) and check that a file can be written there."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write-test.{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        raise OutputUnwritable(f"cannot write to the output folder {out}: {err.strerror or err}") from None


def run(options, log=say):
    """Run every job of `options` and write the outputs; returns the metrics dict. Raises
    OutputUnwritable, files.FolderLocked, executors.ClusterUnavailable before any job runs,
    jobs.JobFailed if a job's work raised."""
    started = time.time()
    protocol = make_protocol(options)
    seeds, out = options.seed_list, options.folder
    if options.dask:
        require_cluster()   # before the output folder exists: a refused run leaves nothing
    check_writable(out)
    with FolderLock(out):
        remove_stale_temporaries(out)
        readings = Readings(started, log, readers=options.jobs)   # as many as its processes
        speed = readings.read("at the start").speed
        jobs = job_list(options, protocol, out, seeds)
        executor = make_executor(options.jobs, options.dask)
        where = f"the Dask cluster at {options.dask}" if options.dask else f"{options.jobs} processes"
        log(f"[run] {sum(j.name[0] == 'train' for j in jobs)} trainings on {where}, output in {out}/")
        costs, unit = job_costs(options, protocol, jobs), seconds_per_cost(speed, options.jobs)
        todo = [j for j in jobs if options.retrain or not j.path.exists()]
        log(f"[run] expected: about {sum(costs[j.name] for j in todo) * unit / 60:.0f} min for {len(todo)} of "
            f"{len(jobs)} jobs ({len(jobs) - len(todo)} finished files to reuse), from the plan's job costs at "
            f"this machine's speed (the last full default run: {REFERENCE_RUN['minutes']} min at a machine "
            f"speed of {REFERENCE_RUN['speed']:,} on {REFERENCE_RUN['processes']} processes)")
        progress = RunProgress([j.name for j in jobs], costs, unit, started, log)
        try:
            with catching_interrupts():
                results, redone = J.run_jobs(jobs, executor, options.retrain, log=log, progress=progress)
        except BaseException:
            executor.close(abandon=True)
            raise
        executor.close()
        readings.read("after the jobs")
        spent = {"computed": progress.jobs, "cpu_s": progress.cpu_s, "wall_s": progress.wall_s}
        return write_outputs(options, protocol, out, seeds, collect(results), redone, readings, spent, started, log)

"""The jobs of a run (design §8, §14): each training and each evaluation is a job whose
result lands in one file under the output folder.

A job's *work* is pure computation: it runs wherever the executor puts it (this
process, a local worker process, a Dask worker) and returns its result. Everything
that touches the output folder happens here, in the one process that runs `run_jobs`:
reusing a finished file, setting aside one that cannot be reused (damaged, or made
under other settings: never written over), writing results atomically. So an
interrupted run resumes, no shared file system is needed, and a damaged file costs
only its own job (design §14; snnrl.files).
"""

import os
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from snnrl import fixed_point as fx
from snnrl import int_mlp
from snnrl.experiments import (SpikeTally, agent_of, agent_protocol, evaluate, evaluate_chained, load_actor,
                               progress_printer, summarise, train)
from snnrl.placements import GENERALISATION_SEED
from snnrl.run.executors import INTERRUPTED
from snnrl.files import UnreadableFile
from snnrl.checkpoints import OtherSettings, as_json, load_training, save_training
from snnrl.run.formats import digest, load_records, save_records
from snnrl.run.log import RunProgress, say
from snnrl.tasks import task_of


# ---- the work of each kind of job (runs in a worker) ---------------------------------

def timed(work, *args, log=say):
    """work(*args, log=log), with the CPU and wall seconds it took in the process that ran
    it: (result, cpu_s, wall_s). A job's CPU time beside its wall shows how long it waited
    for a core (design §8)."""
    cpu, wall = time.process_time(), time.perf_counter()
    result = work(*args, log=log)
    return result, time.process_time() - cpu, time.perf_counter() - wall


def training_work(task, agent, seed, protocol, label, log=say):
    """train() with progress lines."""
    return train(task, agent, seed, protocol, progress_printer(f"[{task} {label} seed {seed}]", log))


def evaluation_work(task, agent, seed, protocol, label, result, log=say):
    """The best-check actor on the evaluation environments (records kept) and the final
    actor (summary only, unless it is the best one: then the same records, design §7)."""
    key = evaluation_key(protocol.eval_trials[task], result)
    rng = np.random.default_rng(seed)
    tally = SpikeTally()
    best = load_actor(task, agent, result["best_actor"], protocol, rng)
    records = evaluate(task, best, key["trials"], seed, tally=tally)
    if digest(result["final_actor"]) == key["actor"] and \
            not agent_of(agent).acts_at_random(agent_protocol(agent, protocol)):
        final = summarise(records)   # the same weights, the same trials: the same records
    else:   # other weights, or an actor that draws anew when it acts (Bernoulli input spikes)
        final = load_actor(task, agent, result["final_actor"], protocol, rng)
        final = summarise(evaluate(task, final, key["trials"], seed))
    counts = [s.tolist() for s in tally.per_action()] if tally.sums else None
    extra = {**key, "final": final, "actions": tally.actions,
             "spikes_per_action": counts if tally.kind == "spikes" else None}
    if tally.kind == "nonzero":   # an MLP's nonzero inputs per layer (design §9)
        extra["nonzero_per_action"] = counts
    s = summarise(records)
    log(f"[{task} {label} seed {seed}] evaluated: success {s['success_mean']:.3f} "
        f"± {s['success_std']:.3f} (final checkpoint {final['success_mean']:.3f})")
    return records, extra


def chained_work(task, agent, seed, protocol, parts, label=None, log=say):
    """The chain of `task` (e.g. reach -> scripted grasp -> transfer) with the best-check
    actors of (agent, seed) of its links, `parts` their training results."""
    rng = np.random.default_rng(seed)
    actors = [load_actor(part, agent, result["best_actor"], protocol, rng)
              for part, result in zip(task_of(task).chain, parts)]
    key = chained_key(protocol.chained_trials, parts)
    records = evaluate_chained(actors, key["trials"], seed, task=task)
    log(f"[{task} {label or agent} seed {seed}] evaluated: success {summarise(records)['success_mean']:.3f}")
    return records, key


def generalisation_work(task, agent, seed, protocol, label, result, log=say):
    """The best-check actor on the generalisation placements (design §13), in one batch."""
    actor = load_actor(task, agent, result["best_actor"], protocol, np.random.default_rng(seed))
    key = generalisation_key(protocol, result)
    placements = task_of(task).generalisation[:protocol.generalisation_configs]
    records = evaluate(task, actor, key["trials"], seed, placements, together=True)
    log(f"[{task} {label} seed {seed}] generalisation: success {summarise(records)['success_mean']:.3f} "
        f"on {len(records)} configurations")
    return records, key


def fixed_point_work(task, agent, seed, protocol, bits, parts, log=say):
    """The best-check actor(s) of (agent, seed) in integers at `bits` (fixed_point.quantise,
    Loihi's F), on the evaluation's environments and trials, noise-free; the float actor
    beside each on the same input spikes for the mismatch (design §15)."""
    rng = np.random.default_rng(seed)
    chain = task_of(task).chain
    actors = [fx.quantise(load_actor(part, agent, r["best_actor"], protocol, rng), bits, compare=True)
              for part, r in zip(chain or (task,), parts)]
    return integer_evaluation(task, agent, seed, actors, fixed_point_key(protocol, task, bits, parts),
                              fx.evaluation_extra, log)


def mlp_fixed_point_work(task, agent, seed, protocol, bits, parts, log=say):
    """The best-check MLP actor(s) of (agent, seed) in integers at `bits` (int_mlp), each
    calibrated on its own task's training environments, then on the evaluation's
    environments and trials, noise-free (design §15)."""
    rng = np.random.default_rng(seed)
    chain = task_of(task).chain
    actors = []
    for part, r in zip(chain or (task,), parts):
        actor = load_actor(part, agent, r["best_actor"], protocol, rng)
        observations = int_mlp.calibration_observations(part, actor, np.random.default_rng([seed, bits]))
        actors.append(int_mlp.quantise_mlp(actor, bits, observations))
    return integer_evaluation(task, agent, seed, actors, mlp_fixed_point_key(protocol, task, bits, parts),
                              int_mlp.evaluation_extra, log)


def integer_evaluation(task, agent, seed, actors, key, describe, log):
    """Integer actors (one per link of a chained task) on the evaluation's environments and
    `key`'s trials: the records and their extra, `describe(actor)` of each."""
    records = (evaluate_chained(actors, key["trials"], seed, task=task) if task_of(task).chain else
               evaluate(task, actors[0], key["trials"], seed))
    log(f"[{task} {agent} {key['bits']} bits seed {seed}] evaluated: success {summarise(records)['success_mean']:.3f}")
    return records, {**key, "integer_actors": [describe(a) for a in actors]}


def mlp_fixed_point_key(protocol, task, bits, parts):
    """What an integer MLP's record must match: the trials, the precision, every actor."""
    trials = protocol.chained_trials if task_of(task).chain else protocol.eval_trials[task]
    return {"trials": trials, "bits": bits, "scale": "pow2", "calibration_trials": int_mlp.CALIBRATION_TRIALS,
            "actors": [digest(result["best_actor"]) for result in parts]}


def fixed_point_key(protocol, task, bits, parts):
    """What a fixed-point record must match: the trials, the precision, every actor."""
    trials = protocol.chained_trials if task_of(task).chain else protocol.eval_trials[task]
    return {"trials": trials, "bits": bits, "frac_bits": fx.LOIHI_FRAC_BITS, "scale": "pow2",
            "actors": [digest(result["best_actor"]) for result in parts]}


def evaluation_key(trials, result):
    """What an evaluation record must match to be reused: the trials and the actor."""
    return {"trials": trials, "actor": digest(result["best_actor"])}


def chained_key(trials, parts):
    """What a chained record must match to be reused: the trials and every part's actor."""
    return {"trials": trials, "actors": [digest(result["best_actor"]) for result in parts]}


def generalisation_key(protocol, result):
    """What a generalisation record must match to be reused: the trials, the actor, the set."""
    return {"trials": protocol.generalisation_trials, "actor": digest(result["best_actor"]),
            "configs": [GENERALISATION_SEED, protocol.generalisation_configs]}


# ---- jobs and their files ---------------------------------------------------------------

@dataclass
class Job:
    """One unit of a run: `work(*args(results of deps), log=...)` computes its result, which
    `save` writes to `path`; `load(path, results of deps)` reuses a finished one (OtherSettings:
    made under other settings; UnreadableFile: damaged)."""
    name: tuple
    path: Path
    work: object
    args: object
    load: object
    save: object
    deps: tuple = ()
    kind: str = ""


def job_label(name):
    """("train", "reach", "hybrid", 0) -> "[training reach hybrid seed 0]"."""
    kind = {"train": "training", "eval": "evaluation"}.get(name[0], name[0])
    return f"[{' '.join([kind, *map(str, name[1:-1])])} seed {name[-1]}]"


def job_path(out_dir, folder, *parts):
    return Path(out_dir) / folder / ("-".join(map(str, parts[:-1])) + f"-seed{parts[-1]}.npz")


def training_job(out_dir, task, agent, seed, protocol, label=None):
    label = label or agent
    return Job(("train", task, label, seed), job_path(out_dir, "checkpoints", task, label, seed),
               training_work, lambda _: (task, agent, seed, protocol, label),
               lambda path, _: load_training(path, protocol),
               lambda path, result: save_training(path, result, protocol), kind="trainings")


def records_job(name, path, work, args, key, deps, kind):
    """A job whose result is evaluation records, reused when its header matches `key(results)`."""
    def load(path, results):
        records, extra = load_records(path)
        expected = as_json(key(results))
        if any(extra.get(k) != v for k, v in expected.items()):
            raise OtherSettings(f"{path} evaluated other actors or under other settings")
        return records, extra

    return Job(name, path, work, args, load, lambda path, result: save_records(path, *result), deps, kind)


def evaluation_job(out_dir, task, agent, seed, protocol, label=None):
    """The evaluation of a trained task's checkpoint, or a chained task's evaluation of its
    parts' checkpoints."""
    label = label or agent
    parts = task_of(task).chain
    if parts:
        deps = tuple(("train", part, label, seed) for part in parts)
        return records_job(
            ("eval", task, label, seed), job_path(out_dir, "evals", task, label, seed), chained_work,
            lambda r: (task, agent, seed, protocol, [r[d] for d in deps], label),
            lambda r: chained_key(protocol.chained_trials, [r[d] for d in deps]), deps, "chained evaluations")
    train_name = ("train", task, label, seed)
    return records_job(
        ("eval", task, label, seed), job_path(out_dir, "evals", task, label, seed), evaluation_work,
        lambda r: (task, agent, seed, protocol, label, r[train_name]),
        lambda r: evaluation_key(protocol.eval_trials[task], r[train_name]), (train_name,), "evaluations")


def generalisation_job(out_dir, task, agent, seed, protocol, label=None):
    label = label or agent
    train_name = ("train", task, label, seed)
    return records_job(
        ("generalisation", task, label, seed), job_path(out_dir, "evals", "generalisation", task, label, seed),
        generalisation_work, lambda r: (task, agent, seed, protocol, label, r[train_name]),
        lambda r: generalisation_key(protocol, r[train_name]), (train_name,), "generalisation evaluations")


FIXED_POINT_BITS = (8, 6, 4)   # the precisions of the spiking actors' fixed-point evaluations (design §15)
MLP_FIXED_POINT_BITS = (8,)    # the MLP actors': the 8-bit energy accounting's (design §9)


def fixed_point_bits(kind):
    """The bit widths a run evaluates an agent of `kind` at: none for a kind with no integer actor."""
    return {"spiking": FIXED_POINT_BITS, "mlp": MLP_FIXED_POINT_BITS}.get(kind, ())


def fixed_point_job(out_dir, task, agent, seed, protocol, bits, kind="spiking", trained=None):
    """The evaluation of (agent, seed)'s best checkpoint(s) of task at `bits`-bit integers:
    a spiking actor by fixed_point, an MLP actor (`kind` "mlp") by int_mlp. `trained`: the
    label of the trainings (a variant's; None: the agent's)."""
    trained = trained or agent
    label = f"{trained}-{bits}bit"
    deps = tuple(("train", part, trained, seed) for part in task_of(task).chain or (task,))
    work, key = (mlp_fixed_point_work, mlp_fixed_point_key) if kind == "mlp" else (fixed_point_work, fixed_point_key)
    return records_job(
        ("fixed_point", task, label, seed), job_path(out_dir, "evals", "fixed_point", task, label, seed),
        work, lambda r: (task, agent, seed, protocol, bits, [r[d] for d in deps]),
        lambda r: key(protocol, task, bits, [r[d] for d in deps]), deps, "fixed-point evaluations")


# ---- running them -----------------------------------------------------------------------

class JobFailed(RuntimeError):
    """A job's work raised: the run stops, naming the job, with the job's traceback."""

    def __init__(self, job, error):
        self.job, self.error = job, error
        details = "".join(traceback.format_exception(error))
        super().__init__(f"job {' '.join(map(str, job.name))} failed:\n{details}")


def set_aside(path, why="damaged"):
    """Rename a file that cannot be reused out of the way, never over another: it may be
    all that is left of a training. Returns the new path."""
    for n in range(1, 1000):
        aside = path.with_name(f"{path.name}.{why}" + (f"-{n}" if n > 1 else ""))
        if not aside.exists():
            os.replace(path, aside)
            return aside
    raise OSError(f"too many set-aside copies of {path}")


def reuse(job, results, log, set_apart):
    """The job's finished result from its file, or None if it must be (re)done. A file that
    cannot be reused is renamed aside (`set_apart` lists it), never written over."""
    if not job.path.exists():
        return None
    label = job_label(job.name)
    try:
        result = job.load(job.path, results)
    except (UnreadableFile, OtherSettings) as err:
        damaged = isinstance(err, UnreadableFile)
        aside = set_aside(job.path, "damaged" if damaged else "other-settings")
        reason = err.reason if damaged else f"made under other settings ({err})"
        set_apart.append({"job": " ".join(map(str, job.name)), "path": str(job.path),
                          "reason": reason, "kept_as": str(aside)})
        log(f"{label} {reason}: kept as {aside.name}, doing the job again")
        return None
    log(f"{label} reusing {job.path}")
    return result


def run_jobs(jobs, executor, retrain=False, log=say, started=None, progress=None):
    """Run `jobs` (in dependency order) on `executor`; reuse finished files unless
    `retrain`. `progress` (log.RunProgress) writes the whole-run line as each job finishes.
    Returns ({job name: result}, [files set aside and redone])."""
    progress = progress or RunProgress([job.name for job in jobs], started=started, log=log)
    results, redone, running = {}, [], {}
    waiting = list(jobs)

    def done(job, result, reused, seconds=None):
        results[job.name] = result
        progress.finished(job.name, reused, seconds)

    try:
        while waiting or running:
            if INTERRUPTED.is_set():   # a Ctrl-C whose KeyboardInterrupt was dropped (executors)
                raise KeyboardInterrupt
            ready = [job for job in waiting if all(d in results for d in job.deps)]
            for job in ready:
                waiting.remove(job)
                result = None if retrain else reuse(job, results, log, redone)
                if result is not None:
                    done(job, result, reused=True)
                else:
                    progress.begun()
                    running[executor.submit(timed, (job.work, *job.args(results)), job_label(job.name))] = job
            if any(all(d in results for d in job.deps) for job in waiting):
                continue                              # reused files made more jobs ready
            if not running:
                if waiting:
                    raise RuntimeError(f"jobs {[j.name for j in waiting]} depend on jobs not in the run")
                break
            for future in executor.wait_first(list(running)):
                job = running.pop(future)
                try:
                    result, *seconds = future.result()
                except Exception as err:
                    raise JobFailed(job, err) from None
                job.path.parent.mkdir(parents=True, exist_ok=True)
                if job.path.exists():   # --retrain: the earlier file is kept, not written over
                    aside = set_aside(job.path, "before-retrain")
                    redone.append({"job": " ".join(map(str, job.name)), "path": str(job.path),
                                   "reason": "retrained (--retrain)", "kept_as": str(aside)})
                job.save(job.path, result)
                done(job, result, reused=False, seconds=seconds)
    finally:
        executor.cancel(list(running))
    return results, redone

"""The jobs of a run (reproduce.py, SPEC §8, §14): each training, evaluation and chained
evaluation is a job whose result lands in one file under the output folder.

A job's *work* is pure computation: it runs wherever the executor puts it (this
process, a local worker process, a Dask worker) and returns its result. Everything
that touches the output folder happens here, in the one process that runs `run_jobs`:
reusing a finished file, setting a damaged one aside, writing results atomically. So
an interrupted run resumes, no shared file system is needed, and a damaged file costs
only its own job (SPEC §14; snnrl.files).
"""

import os
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from snnrl.configs import GENERALISATION_CONFIGS, GENERALISATION_SEED
from snnrl.executors import say
from snnrl.experiments import (SpikeTally, check_order, evaluate, evaluate_chained, load_actor,
                               summarise, train)
from snnrl.files import UnreadableFile
from snnrl.records import (OtherSettings, as_json, digest, load_records, load_training,
                           save_records, save_training)


def progress_printer(prefix, log=say, every=10):
    """A train() progress callback: `prefix` (task, agent, seed), episode, recent success,
    the best check so far, an ETA."""
    history = []

    def callback(p):
        history.append(bool(p["success"]))
        episode, episodes = p["episode"], p["episodes"]
        if episode % every and episode != episodes:
            return
        eta = p["elapsed"] / episode * (episodes - episode)
        best = max(zip(p["checks"], p["low_start_checks"]), key=lambda c: check_order(*c)) \
            if p["checks"] else None
        low_text = f" (low starts {best[1][1]:.2f})" if best and best[1][1] is not None else ""
        best_text = f"best check {best[0][1]:.2f}{low_text} @ {best[0][0]}" if best else "no check yet"
        log(f"{prefix} episode {episode}/{episodes}  success (last 20) {np.mean(history[-20:]):.2f}  "
            f"{best_text}  {p['elapsed']:.0f} s, ETA {eta:.0f} s")
    return callback


# ---- the work of each kind of job (runs in a worker) ---------------------------------

def training_work(task, agent, seed, protocol, label, log=say):
    """train() with progress lines."""
    return train(task, agent, seed, protocol, progress_printer(f"[{task} {label} seed {seed}]", log))


def evaluation_work(task, agent, seed, protocol, label, result, log=say):
    """The best-check actor on the evaluation environments (records kept) and the final
    actor (summary only, unless it is the best one: then the same records, SPEC §7)."""
    key = evaluation_key(protocol.eval_trials[task], result)
    rng = np.random.default_rng(seed)
    tally = SpikeTally()
    best = load_actor(task, agent, result["best_actor"], protocol, rng)
    records = evaluate(task, best, key["trials"], seed, tally=tally)
    if digest(result["final_actor"]) == key["actor"] and protocol.encoding == "deterministic":
        final = summarise(records)   # the same weights, the same trials: the same records
    else:   # other weights, or Bernoulli input spikes (drawn anew from the actor's stream)
        final = load_actor(task, agent, result["final_actor"], protocol, rng)
        final = summarise(evaluate(task, final, key["trials"], seed))
    extra = {**key, "final": final, "actions": tally.actions,
             "spikes_per_action": [s.tolist() for s in tally.per_action()] if tally.sums else None}
    s = summarise(records)
    log(f"[{task} {label} seed {seed}] evaluated: success {s['success_mean']:.3f} "
        f"± {s['success_std']:.3f} (final checkpoint {final['success_mean']:.3f})")
    return records, extra


def chained_work(agent, seed, protocol, reach, transfer, log=say):
    """Reach -> scripted grasp -> transfer with the two best-check actors of (agent, seed)."""
    rng = np.random.default_rng(seed)
    reach_actor = load_actor("reach", agent, reach["best_actor"], protocol, rng)
    transfer_actor = load_actor("transfer", agent, transfer["best_actor"], protocol, rng)
    key = chained_key(protocol.chained_trials, reach, transfer)
    records = evaluate_chained(reach_actor, transfer_actor, key["trials"], seed)
    log(f"[chained {agent} seed {seed}] evaluated: success {summarise(records)['success_mean']:.3f}")
    return records, key


def generalisation_work(task, agent, seed, protocol, label, result, log=say):
    """The best-check actor on the generalisation configurations (SPEC §13), in one batch."""
    actor = load_actor(task, agent, result["best_actor"], protocol, np.random.default_rng(seed))
    key = generalisation_key(protocol, result)
    configs = GENERALISATION_CONFIGS[task][:protocol.generalisation_configs]
    records = evaluate(task, actor, key["trials"], seed, configs, together=True)
    log(f"[{task} {label} seed {seed}] generalisation: success {summarise(records)['success_mean']:.3f} "
        f"on {len(records)} configurations")
    return records, key


def generalisation_key(protocol, result):
    """What a generalisation record must match to be reused: the trials, the actor, the set."""
    return {"trials": protocol.generalisation_trials, "actor": digest(result["best_actor"]),
            "configs": [GENERALISATION_SEED, protocol.generalisation_configs]}


def evaluation_key(trials, result):
    """What an evaluation record must match to be reused: the trials and the actor."""
    return {"trials": trials, "actor": digest(result["best_actor"])}


def chained_key(trials, reach, transfer):
    """What a chained record must match to be reused: the trials and both actors."""
    return {"trials": trials, "actors": [digest(reach["best_actor"]), digest(transfer["best_actor"])]}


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
    kind: str = field(default="")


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


def evaluation_job(out_dir, task, agent, seed, protocol, label=None):
    label = label or agent
    train_name = ("train", task, label, seed)

    def load(path, results):
        records, extra = load_records(path)
        key = evaluation_key(protocol.eval_trials[task], results[train_name])
        if any(extra.get(k) != v for k, v in key.items()):
            raise OtherSettings(f"{path} evaluated another actor or another number of trials")
        return records, extra

    return Job(("eval", task, label, seed), job_path(out_dir, "evals", task, label, seed),
               evaluation_work, lambda r: (task, agent, seed, protocol, label, r[train_name]),
               load, lambda path, result: save_records(path, *result), deps=(train_name,),
               kind="evaluations")


def generalisation_job(out_dir, task, agent, seed, protocol, label=None):
    label = label or agent
    train_name = ("train", task, label, seed)

    def load(path, results):
        records, extra = load_records(path)
        if extra != as_json(generalisation_key(protocol, results[train_name])):
            raise OtherSettings(f"{path} evaluated another actor or other configurations")
        return records, extra

    return Job(("generalisation", task, label, seed), job_path(out_dir, "evals", "generalisation", task, label, seed),
               generalisation_work, lambda r: (task, agent, seed, protocol, label, r[train_name]),
               load, lambda path, result: save_records(path, *result), deps=(train_name,),
               kind="generalisation evaluations")


def chained_job(out_dir, agent, seed, protocol):
    deps = (("train", "reach", agent, seed), ("train", "transfer", agent, seed))

    def load(path, results):
        records, extra = load_records(path)
        if extra != chained_key(protocol.chained_trials, *(results[d] for d in deps)):
            raise OtherSettings(f"{path} evaluated other actors or another number of trials")
        return records, extra

    return Job(("chained", agent, seed), job_path(out_dir, "evals", "chained", agent, seed),
               chained_work, lambda r: (agent, seed, protocol, *(r[d] for d in deps)),
               load, lambda path, result: save_records(path, *result), deps=deps,
               kind="chained evaluations")


# ---- running them -----------------------------------------------------------------------

class JobFailed(RuntimeError):
    """A job's work raised: the run stops, naming the job, with the job's traceback."""

    def __init__(self, job, error):
        self.job, self.error = job, error
        details = "".join(traceback.format_exception(error))
        super().__init__(f"job {' '.join(map(str, job.name))} failed:\n{details}")


def set_aside(path):
    """Rename a damaged file out of the way, never over another: it may be all that is left
    of a training. Returns the new path."""
    for n in range(1, 1000):
        aside = path.with_name(f"{path.name}.damaged" + (f"-{n}" if n > 1 else ""))
        if not aside.exists():
            os.replace(path, aside)
            return aside
    raise OSError(f"too many damaged copies of {path}")


def reuse(job, results, log, redone):
    """The job's finished result from its file, or None if it must be (re)done."""
    if not job.path.exists():
        return None
    label = job_label(job.name)
    try:
        result = job.load(job.path, results)
    except UnreadableFile as err:
        aside = set_aside(job.path)
        redone.append({"job": " ".join(map(str, job.name)), "path": str(job.path),
                       "reason": err.reason, "kept_as": str(aside)})
        log(f"{label} {err.reason}: kept as {aside.name}, doing the job again")
        return None
    except OtherSettings as err:
        log(f"{label} {err}: doing the job again")
        return None
    log(f"{label} reusing {job.path}")
    return result


def run_jobs(jobs, executor, retrain=False, log=say, started=None):
    """Run `jobs` (in dependency order) on `executor`; reuse finished files unless
    `retrain`. Returns ({job name: result}, [files redone because damaged])."""
    started = time.time() if started is None else started
    results, redone, running = {}, [], {}
    waiting = list(jobs)
    totals = {}
    for job in jobs:
        totals[job.kind] = totals.get(job.kind, 0) + 1
    finished = dict.fromkeys(totals, 0)

    def done(job, result):
        results[job.name] = result
        finished[job.kind] += 1
        log(f"[run] {job.kind} {finished[job.kind]}/{totals[job.kind]} done, "
            f"{(time.time() - started) / 60:.1f} min elapsed")

    try:
        while waiting or running:
            ready = [job for job in waiting if all(d in results for d in job.deps)]
            for job in ready:
                waiting.remove(job)
                result = None if retrain else reuse(job, results, log, redone)
                if result is not None:
                    done(job, result)
                else:
                    running[executor.submit(job.work, job.args(results), job_label(job.name))] = job
            if any(all(d in results for d in job.deps) for job in waiting):
                continue                              # reused files made more jobs ready
            if not running:
                if waiting:
                    raise RuntimeError(f"jobs {[j.name for j in waiting]} depend on jobs not in the run")
                break
            for future in executor.wait_first(list(running)):
                job = running.pop(future)
                try:
                    result = future.result()
                except Exception as err:
                    raise JobFailed(job, err) from None
                job.path.parent.mkdir(parents=True, exist_ok=True)
                job.save(job.path, result)
                done(job, result)
    finally:
        executor.cancel(list(running))
    return results, redone

"""The two file formats of a run (design §8), training checkpoints and evaluation records,
and the actor a checkpoint holds (`actor_from_checkpoint`).

A training checkpoint (`checkpoints/<task>-<agent>-seed<s>.npz`) holds train()'s two
actors, "best/<name>" (the weights of the best check) and "final/<name>", and a
header with train()'s summary ("meta"), the protocol, the env settings, the training
configurations and the low starts. A checkpoint whose header differs from the current
settings in anything that shapes the training is refused (`OtherSettings`), so a run
never resumes from a training made under other rules.

An evaluation record (`evals/<task>-<agent>-seed<s>.npz`) holds evaluate()'s trial
records as flat arrays (environment, success, event, time, path) and a header that
names the actor (`digest`) and the trial count it was made with.

Both are written and read through snnrl.files: atomic, and damage is `UnreadableFile`.
"""

import hashlib
import json

import numpy as np

from snnrl.files import UnreadableFile, read_npz, save_npz
from snnrl.experiments import Protocol, check_choice, load_actor
from snnrl.tasks import TASKS, env_settings

TRAINING, RECORDS = "snnrl.training", "snnrl.run.formats"


class OtherSettings(ValueError):
    """A readable file made under settings other than the run's: redone, not reused."""


def as_json(value):
    """`value` as it reads back from a JSON header (tuples become lists)."""
    return json.loads(json.dumps(value))


def digest(state):
    """A short fingerprint of a snapshot's weights: evaluation records name the actor."""
    h = hashlib.sha256()
    for key in sorted(state):
        h.update(key.encode())
        h.update(np.ascontiguousarray(state[key]).tobytes())
    return h.hexdigest()[:16]


# ---- training checkpoints -----------------------------------------------------------

def training_settings(protocol_dict, task):
    """What shapes a training run of task: the protocol without the evaluation's trials
    and with only this task's update_every (so changing those does not void the others)."""
    d = as_json(protocol_dict)
    for key in ("eval_trials", "chained_trials", "generalisation_configs", "generalisation_trials"):
        d.pop(key, None)
    d["update_every"] = d["update_every"][task]
    return d


def training_header(task, protocol_dict):
    """Everything besides the code that a training of task depends on."""
    return {"protocol": training_settings(protocol_dict, task), "env": as_json(env_settings(task)),
            "configs": as_json(TASKS[task].train), "low_starts": as_json(TASKS[task].low_starts)}


def save_training(path, result, protocol=None):
    """train()'s result (its actors, curve and checks) and the settings it was made under
    (`protocol`: the one train() was given; None: the default, as train() takes it)."""
    protocol = protocol or Protocol()
    arrays = {f"best/{k}": v for k, v in result["best_actor"].items()}
    arrays.update({f"final/{k}": v for k, v in result["final_actor"].items()})
    meta = {k: v for k, v in result.items() if k not in ("best_actor", "final_actor")}
    header = {"format": TRAINING, "meta": meta, **training_header(result["task"], protocol.to_dict())}
    save_npz(path, arrays, header)


def read_training(path):
    """(header, best actor state, final actor state) of a checkpoint, whatever its settings."""
    header, arrays = read_npz(path, TRAINING)
    meta = header.get("meta")
    if not isinstance(meta, dict) or meta.get("task") not in TASKS or "protocol" not in header:
        raise UnreadableFile(path, "its header has no task or protocol")
    parts = {part: {k.split("/", 1)[1]: v for k, v in arrays.items() if k.startswith(part + "/")}
             for part in ("best", "final")}
    if not parts["best"] or not parts["final"]:
        raise UnreadableFile(path, "missing the best or the final actor's arrays")
    return header, parts["best"], parts["final"]


def load_training(path, protocol):
    """train()'s result from save_training(); OtherSettings if made under other settings,
    UnreadableFile if the file is damaged."""
    header, best, final = read_training(path)
    task = header["meta"]["task"]
    expected = training_header(task, protocol.to_dict())
    changed = [key for key in expected if header.get(key) != expected[key]]
    if changed:
        raise OtherSettings(f"{path} was trained with other settings ({', '.join(changed)})")
    return {**header["meta"], "best_actor": best, "final_actor": final}


def actor_from_checkpoint(path, which="best", rng=None, task=None, agent=None):
    """(actor, header) of a training checkpoint (save_training): its best-check or final
    weights in an actor built as the checkpoint's protocol says. With `task` (and `agent`),
    a checkpoint of another is refused (ValueError)."""
    check_choice("weights", which, ("best", "final"))
    header, best, final = read_training(path)
    meta = header["meta"]
    if task not in (None, meta["task"]) or agent not in (None, meta["agent"]):
        raise ValueError(f"{path} is a {meta['task']} checkpoint of {meta['agent']}; "
                         f"{task or meta['task']}{f' of {agent}' if agent else ''} is needed here")
    protocol = Protocol.from_settings(header["protocol"], meta["task"])
    state = best if which == "best" else final
    return load_actor(meta["task"], meta["agent"], state, protocol, np.random.default_rng(rng)), header


# ---- evaluation records -------------------------------------------------------------

def save_records(path, results, extra=None):
    """evaluate()'s records (envs x trials) as flat arrays, and `extra` in the header."""
    flat = [(e, r) for e, env in enumerate(results) for r in env]
    paths = [r["path"] for _, r in flat]
    arrays = {
        "env": np.array([e for e, _ in flat], np.int32),
        "success": np.array([r["success"] for _, r in flat], bool),
        "event": np.array([str(r["event"]) for _, r in flat]),
        "time": np.array([np.nan if r["time"] is None else r["time"] for _, r in flat]),
        "path_len": np.array([len(p) for p in paths], np.int32),
        "paths": np.concatenate(paths) if paths else np.zeros((0, 2), np.float32),
    }
    save_npz(path, arrays, {"format": RECORDS, "extra": extra or {}})


def load_records(path):
    """(results, extra) as written by save_records; UnreadableFile if damaged."""
    header, a = read_npz(path, RECORDS, require=("env", "success", "event", "time", "path_len", "paths"))
    n = len(a["env"])
    if any(len(a[k]) != n for k in ("success", "event", "time", "path_len")) or \
            int(a["path_len"].sum()) != len(a["paths"]):
        raise UnreadableFile(path, "its arrays do not fit together")
    ends = np.cumsum(a["path_len"])
    results = [[] for _ in range(int(a["env"].max()) + 1 if n else 0)]
    for i, e in enumerate(a["env"]):
        results[e].append({"success": bool(a["success"][i]),
                           "event": None if a["event"][i] == "None" else str(a["event"][i]),
                           "time": None if np.isnan(a["time"][i]) else float(a["time"][i]),
                           "path": a["paths"][ends[i] - a["path_len"][i]:ends[i]]})
    return results, header["extra"]

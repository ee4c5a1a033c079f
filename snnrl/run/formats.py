"""Evaluation records, the other file format of a run (design §8); training checkpoints are
snnrl.checkpoints.

An evaluation record (`evals/<task>-<agent>-seed<s>.npz`) holds evaluate()'s trial
records as flat arrays (environment, success, event, time, path) and a header that
names the actor (`digest`) and the trial count it was made with. Written and read
through snnrl.files: atomic, and damage is `UnreadableFile`.
"""

import hashlib

import numpy as np

from snnrl.files import UnreadableFile, read_npz, save_npz

RECORDS = "snnrl.records"      # the format's name in the header, as files made before hold it


def digest(state):
    """A short fingerprint of a snapshot's weights: evaluation records name the actor."""
    h = hashlib.sha256()
    for key in sorted(state):
        h.update(key.encode())
        h.update(np.ascontiguousarray(state[key]).tobytes())
    return h.hexdigest()[:16]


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

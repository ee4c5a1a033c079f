"""Running reproduce.py from the tests: the tiny budgets and what to compare of metrics.json."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TINY = ["--quick", "--episodes", "1", "--trials", "1", "--jobs", "1"]   # every task and output
REACH = ["--quick", "--episodes", "1", "--trials", "1", "--only", "reach", "--jobs", "1"]   # cheaper


def reproduce(*args, **kwargs):
    return subprocess.run([sys.executable, str(ROOT / "reproduce.py"), *args],
                          capture_output=True, text=True, cwd=ROOT, timeout=300, **kwargs)


def with_jobs(args, jobs):
    """The same flags with --jobs `jobs` (it comes last in TINY and REACH)."""
    assert args[-2] == "--jobs"
    return [*args[:-1], str(jobs)]


def without_wall_clock(metrics):
    """metrics.json without what depends on the clock and the command line."""
    metrics = json.loads(json.dumps(metrics))
    for key in ("wall_s", "normalised_minutes", "budget_minutes", "speed", "job_seconds"):
        metrics.pop(key)
    assert metrics.pop("machine_speed") > 0
    metrics["config"].pop("command")
    for entries in metrics.values():
        for entry in entries.values() if isinstance(entries, dict) else ():
            if isinstance(entry, dict) and "training" in entry:
                entry["training"].pop("wall_s")
    return metrics


def metrics_of(out, drop=()):
    """A run's metrics.json without the wall clock, and without the config keys in `drop`."""
    metrics = without_wall_clock(json.loads((Path(out) / "metrics.json").read_text()))
    for key in drop:
        metrics["config"].pop(key)
    return metrics

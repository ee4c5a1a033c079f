"""Smoke test of benchmarks/tune.py (docs/tuning.md): the held-out sets follow their
recipe and stay as they are, and a tiny sweep runs, prints its table and resumes from
its cache."""

import importlib.util
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from snnrl.tasks import TASKS

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "tune.py"
TINY = ["--quick", "--episodes", "1", "--trials", "1", "--seeds", "3"]


@pytest.fixture(scope="module")
def tune():
    """benchmarks/tune.py as a module (benchmarks/ is not a package); importing it sets
    the BLAS thread variables, which are put back for the rest of the tests."""
    names = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
    saved = {name: os.environ.get(name) for name in names}
    spec = importlib.util.spec_from_file_location("tune", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    for name, value in saved.items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value
    return module


def known_boxes():
    return [c["box"][:2] for c in TASKS["reach"].train + TASKS["reach"].evaluation]


def test_the_sets_follow_the_recipe(tune):
    validation, low = tune.validation_configs(), tune.low_start_configs()
    assert (len(validation), len(low)) == (30, 20)
    for config in validation + low:
        assert min(math.dist(config["box"][:2], b) for b in known_boxes()) >= 0.05
    for config in low:
        dx = abs(config["box"][0] - config["start"][0])
        dy = abs(config["box"][1] - config["start"][1])
        assert dy < dx / 2
    # as counted in the historical validation set: 5 of its 30 are low starts
    assert sum(tune._is_low_start(c) for c in validation) == 5


def test_the_sets_stay_as_they_are(tune):
    assert tune.validation_configs()[0] == {"start": (0.086, 0.668), "box": (0.089, 0.241, 0.0),
                                            "goal": (-0.243, 0.252)}
    assert tune.low_start_configs()[0] == {"start": (-0.086, 0.636), "box": (0.228, 0.501, 0.0),
                                           "goal": (-0.263, 0.259)}
    assert tune.low_start_configs("transfer") == []


def test_a_reward_variant_trains_with_its_rewards_and_scores_with_the_defaults(tune):
    import snnrl.experiments as E
    import snnrl.tasks
    with tune.training_rewards({"am_y": 3.0}):
        assert E.make_env.func is snnrl.tasks.make_env and E.make_env.keywords == {"am_y": 3.0}
    assert E.make_env is snnrl.tasks.make_env


def run(*args):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=300)


def test_a_tiny_sweep_prints_its_table_and_resumes_from_its_cache(tmp_path):
    variant = ["--variant", '{"ddpg": {"tau": 0.005}}', "--out", str(tmp_path)]
    first = run(*TINY, *variant, "--jobs", "2")     # default and variant in a pool of 2
    assert first.returncode == 0, first.stderr[-3000:]
    assert "| seed | default best | variant best | default final | variant final |" in first.stdout
    assert "| 3 |" in first.stdout and "| mean |" in first.stdout
    assert "0 of 2 trainings cached" in first.stdout
    records = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines()]
    assert sorted(r["label"] for r in records) == ["default", "variant"]
    assert all(set(r["best"]) == {"validation", "low_start"} for r in records)

    second = run(*TINY, *variant, "--jobs", "1")
    assert second.returncode == 0, second.stderr[-3000:]
    assert "2 of 2 trainings cached" in second.stdout and "[default seed 3]" not in second.stdout
    table = "validation / low start, best check and final weights"
    assert second.stdout.split(table)[1] == first.stdout.split(table)[1]   # the same table
    assert len((tmp_path / "results.jsonl").read_text().splitlines()) == 2


def test_a_bad_variant_exits_2():
    done = run("--variant", '{"no_such_field": 1}', "--seeds", "3")
    assert done.returncode == 2 and "bad --variant" in done.stderr
    done = run("--variant", '{"rewards": {"no_such_constant": 1}}', "--seeds", "3")
    assert done.returncode == 2 and "bad --variant" in done.stderr

"""Smoke tests of the benchmark scripts with tiny budgets, and the
FLOP count of benchmarks/floor.py by hand."""

import importlib.util
import json
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from snnrl.ddpg import DDPG, DDPGConfig
from snnrl.nets import MLP

ROOT = Path(__file__).resolve().parents[1]


def run(script, *args):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), *args], capture_output=True,
                          text=True, cwd=ROOT, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_floor_counts_the_products_of_an_update():
    """An MLP actor 3-4-2 and twin critics 5-6-1, batch 8, policy delay 2."""
    floor = load("floor")
    agent = DDPG(MLP((3, 4, 2), "relu", "tanh", rng=np.random.default_rng(0)), 3, 2,
                 DDPGConfig(critic_hidden=(6,), batch_size=8, buffer_size=8))
    products = floor.update_products(agent)
    target = Counter({(8, 3, 4, "x W"): 1, (8, 4, 2, "x W"): 1,               # target actor
                      (8, 5, 6, "x W"): 2, (8, 6, 1, "x W"): 2})               # target critics
    critic = Counter({(8, 5, 6, "x W"): 2, (8, 6, 1, "x W"): 2, (5, 8, 6, "x^T g"): 2,
                      (6, 8, 1, "x^T g"): 2, (8, 1, 6, "g W^T"): 2})            # both critic steps
    actor = Counter({(8, 5, 6, "x W"): 1, (8, 6, 1, "x W"): 1, (8, 6, 5, "g W^T"): 1,
                     (8, 1, 6, "g W^T"): 1,                                     # Q(s, mu(s)) to the action
                     (8, 3, 4, "x W"): 1, (8, 4, 2, "x W"): 1, (3, 8, 4, "x^T g"): 1,
                     (4, 8, 2, "x^T g"): 1, (8, 2, 4, "g W^T"): 1})            # the actor
    expected = Counter({k: float(v) for k, v in (target + critic).items()})
    for k, v in actor.items():
        expected[k] += v / 2
    assert products == expected


def test_floor_and_budget_run(tmp_path):
    out = run("floor.py", "--updates", "2", "--repeats", "1", "--rounds", "1")
    assert "hybrid" in out and "ddpg" in out and "ratio" in out
    metrics = tmp_path / "metrics.json"
    metrics.write_text(json.dumps({"wall_s": 1800.0, "machine_speed": 6000.0}))
    out = run("budget.py", "--metrics", str(metrics))
    assert "budget: 30 min x 12,000 / speed" in out and "30.0 wall min at its S = 6,000: 15.0 normalised" in out
    metrics.write_text(json.dumps({"wall_s": 1800.0, "machine_speed": 6000.0, "speed": {
        "mean": 8000.0, "min": 7000.0, "max": 9000.0, "normalised_minutes": 20.0}}))
    out = run("budget.py", "--metrics", str(metrics))
    assert "30.0 wall min at its speed 8,000 (7,000 to 9,000): 20.0 normalised min (budget 30)" in out


def test_digests_of_a_training_repeat():
    """benchmarks/digest.py's fingerprint: the same seed, the same digests."""
    digest = load("digest")
    from snnrl.experiments import train
    protocol = digest.short_protocol(1)
    a, b = (digest.fingerprint(train("reach", "ddpg", 0, protocol)) for _ in range(2))
    assert a == b


def test_profile_run_prints_its_table():
    out = run("profile_run.py", "--tasks", "reach", "--agents", "ddpg", "--episodes", "1", "--trials", "1")
    for row in ("updates", "matrix products", "LIF passes", "Adam", "acting", "environment",
                "checks", "evaluations", "files", "total"):
        assert row in out
    env = {**os.environ, "PYTHONPATH": str(ROOT)}   # a task with a scheme: its fixed costs are not per step
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "profile_run.py"), "--tasks",
                           "end_to_end_learned"], capture_output=True, text=True, cwd=ROOT, env=env, timeout=120)
    assert done.returncode == 2 and "'end_to_end_learned' is not one this profile scales" in done.stderr


def test_ab_and_peer_run():
    out = run("ab.py", "HEAD", "WORK", "--rounds", "1", "--updates", "2", "--actions", "2")
    assert "hybrid update" in out and "ddpg act" in out
    out = run("peer.py", "--steps", "40", "--chunk", "20", "--trials", "1", "--envs", "1")
    assert "snnrl DDPG:" in out and ("ratio snnrl / SB3" in out or "not available" in out)


def test_the_seed_study_scores_a_run_as_its_own_metrics(tmp_path):
    """benchmarks/seeds.py on a run's evaluation records gives what metrics.json holds for
    the same seeds (snnrl.results.metrics: the same scores and the same interval generators)."""
    from snnrl.experiments import plain_variants
    from snnrl.run.jobs import job_path
    from snnrl.results.metrics import comparison_metrics, task_metrics
    from snnrl.run.formats import save_records
    draw = np.random.default_rng(5)
    runs = {}
    (tmp_path / "evals").mkdir()
    for key, labels in (("reach", {"hybrid": "hybrid", "ddpg": "ddpg"}),
                        ("reach_plain", {a: label for label, a in plain_variants().items()})):
        for agent, label in labels.items():
            for seed in range(4):
                records = [[{"success": bool(s), "event": "goal" if s else "timeout",
                             "time": float(draw.uniform(1, 2)) if s else None, "path": np.zeros((2, 2), np.float32)}
                            for s in draw.random(3) < 0.7] for _ in range(10)]
                save_records(job_path(tmp_path, "evals", "reach", label, seed), records)
                runs.setdefault((key, agent), []).append({"records": records, "extra": {}})
    seeds = load("seeds")
    for k in (2, 3, 4):
        scored = seeds.score(tmp_path, "reach", k)
        assert set(scored) == {"reach", "reach_plain"}
        for key, (entries, comparison) in scored.items():
            picked = {(key, a): runs[(key, a)][:k] for a in ("hybrid", "ddpg")}
            assert comparison == comparison_metrics(picked, key) and comparison["difference_ci"]
            for agent, entry in entries.items():
                expected = task_metrics(picked[(key, agent)], (key, agent))
                for field in ("success_mean", "success_ci", "time_ci", "seed_success"):
                    assert entry[field] == expected[field], (k, key, agent, field)
    assert seeds.score(tmp_path, "reach", 5) == {}
    out = run("seeds.py", "--out", str(tmp_path), "--counts", "3,5")
    assert "| default | 3 |" in out and "fewer than 5 seeds" in out


def test_the_fixed_point_study_prints_its_table(tmp_path):
    """Tiny trainings, two configurations, the remedy forced (a tolerance below any loss)."""
    out = run("fixed_point_study.py", "--quick", "--tasks", "reach", "--seeds", "3", "--bits", "8,4",
              "--configs", "2", "--trials", "1", "--models", str(tmp_path), "--finetune", "1",
              "--tolerance", "-1", "--json", str(tmp_path / "rows.json"))
    for row in ("| reach | float32 |", "| reach | 8 bits, pow2 |", "| reach | 4 bits, pow2 |",
                "| reach | 4 bits, pow2, finetune 1 |"):
        assert row in out, out
    rows = json.loads((tmp_path / "rows.json").read_text())
    assert len(rows) == 5 and (tmp_path / "reach-hybrid-seed3.npz").exists()


def test_run_floor_sums_each_row_s_updates_at_its_learner_s_cost(tmp_path):
    """benchmarks/run_floor.py on a two-row metrics.json: the rows' learners (the default
    protocol's, plain DDPG's), the CPU seconds, the floor in normalised minutes; and a row
    that names no task is refused by name."""
    floor = load("run_floor")
    assert floor.row_learner("reach_plain", "ddpg")[:2] == ("reach", "plain")
    assert floor.row_learner("end_to_end_learned", "hybrid")[:2] == ("end_to_end_learned", "default")
    assert floor.row_learner("transfer_lean", "hybrid")[2].actor_hidden == (32, 32)
    training = lambda n: {"training": {"updates": [n, n, n]}}  # noqa: E731
    metrics = tmp_path / "metrics.json"
    metrics.write_text(json.dumps({"wall_s": 60.0, "reach": {"ddpg": training(100)},
                                   "reach_plain": {"ddpg": training(200)}, "chained": {"ddpg": {}}}))
    out = run("run_floor.py", "--metrics", str(metrics), "--no-jax", "--updates", "2", "--rounds", "1")
    assert "2 rows of" in out and "reach_plain    ddpg      600" in out
    assert "floor, snnrl's updates:" in out and "normalised min at speed" in out and "(budget 30)" in out
    metrics.write_text(json.dumps({"reech": {"ddpg": training(1)}}))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "run_floor.py"), "--metrics", str(metrics),
                           "--no-jax"], capture_output=True, text=True, cwd=ROOT, env=env, timeout=120)
    assert done.returncode == 2 and "row 'reech' names no task" in done.stderr


def test_stacked_prints_its_estimate_per_agent():
    """benchmarks/stacked.py with tiny budgets and no JAX peer: a row per agent, its parts and
    the stacked estimate."""
    out = run("stacked.py", "--seeds", "2", "--updates", "2", "--rounds", "1", "--no-jax")
    rows = {line.split()[0]: line.split() for line in out.splitlines() if line.split()[:1] in (["hybrid"], ["ddpg"])}
    assert set(rows) == {"hybrid", "ddpg"} and all(len(r) == 9 for r in rows.values())
    assert float(rows["ddpg"][5]) == 0.0 < float(rows["hybrid"][5])    # LIF passes: the spiking actor's only

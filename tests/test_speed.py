"""The machine speed of snnrl.run.speed (design §8): its parts, how they combine, the run's
readings and what REPORT.md says of them. No test times anything: a speed is never asserted."""

import json

import numpy as np
import pytest

from snnrl.run import speed
from snnrl.run.jobs import timed
from snnrl.run.log import RunProgress

TINY = dict(steps=5, updates=1, actions=2, envs=2, evaluation_steps=1)   # each part runs, briefly


def test_the_weights_are_shares_of_every_part_and_sum_to_one():
    assert set(speed.SHARES) == set(speed.REFERENCE_RATES) == set(speed.PARTS)
    assert all(s > 0 for s in speed.SHARES.values())
    assert sum(speed.SHARES.values()) == pytest.approx(1.0, abs=1e-9)
    speed.check_rates(speed.REFERENCE_RATES, "reference")


def test_the_reference_machine_reads_the_reference_speed():
    assert speed.combine(dict(speed.REFERENCE_RATES)) == pytest.approx(speed.REFERENCE_SPEED, rel=1e-12)
    twice = {p: 2 * r for p, r in speed.REFERENCE_RATES.items()}
    assert speed.combine(twice) == pytest.approx(2 * speed.REFERENCE_SPEED, rel=1e-12)


def test_each_part_weighs_by_its_share():
    """One part k times slower: the reference run takes (1 - w + w k) times as long."""
    for part, share in speed.SHARES.items():
        rates = dict(speed.REFERENCE_RATES, **{part: speed.REFERENCE_RATES[part] / 3})
        assert speed.combine(rates) == pytest.approx(speed.REFERENCE_SPEED / (1 - share + 3 * share), rel=1e-12)
    shares = dict.fromkeys(speed.PARTS, 0.0) | {"pymunk": 1.0}   # all the weight on one part: its ratio
    rates = dict(speed.REFERENCE_RATES, pymunk=speed.REFERENCE_RATES["pymunk"] / 2)
    assert speed.combine(rates, shares) == pytest.approx(speed.REFERENCE_SPEED / 2, rel=1e-12)


@pytest.mark.parametrize("rates, words", [
    ({p: 1.0 for p in speed.PARTS if p != "acting"}, "a rate for each of"),
    (dict.fromkeys(speed.PARTS, 1.0) | {"extra": 1.0}, "a rate for each of"),
    (dict.fromkeys(speed.PARTS, 1.0) | {"evaluation": 0.0}, "positive finite"),
    (dict.fromkeys(speed.PARTS, 1.0) | {"pymunk": float("nan")}, "positive finite"),
    (dict.fromkeys(speed.PARTS, 1.0) | {"update_ddpg": float("inf")}, "positive finite"),
    (dict.fromkeys(speed.PARTS, 1.0) | {"pymunk": "fast"}, "positive finite"),
    ([1.0] * 5, "a rate for each of"),
])
def test_bad_rates_are_refused(rates, words):
    with pytest.raises(ValueError, match=words):
        speed.combine(rates)


@pytest.mark.parametrize("shares, words", [
    (dict.fromkeys(speed.PARTS, 0.3), "sum to 1"),
    (dict.fromkeys(speed.PARTS, 0.25) | {"pymunk": -0.0001, "acting": 0.2501}, "non-negative"),
    ({"pymunk": 1.0}, "a share for each of"),
])
def test_bad_shares_are_refused(shares, words):
    with pytest.raises(ValueError, match=words):
        speed.combine(dict(speed.REFERENCE_RATES), shares)


@pytest.mark.parametrize("counts, words", [({"updates": 0}, "updates"), ({"steps": 2.5}, "steps"),
                                           ({"envs": True}, "envs"), ({"evaluation_steps": -1}, "evaluation_steps")])
def test_bad_counts_are_refused(counts, words):
    with pytest.raises(ValueError, match=f"{words} must be a positive integer"):
        speed.measure_rates(np.random.default_rng(0), **counts)


def test_the_generator_is_required_and_no_global_state_is_drawn():
    with pytest.raises(TypeError, match="numpy.random.Generator"):
        speed.measure_rates(0, **TINY)
    before = np.random.get_state()[1].copy()
    rates = speed.measure_rates(np.random.default_rng(0), **TINY)
    assert np.array_equal(np.random.get_state()[1], before)
    assert set(rates) == set(speed.PARTS) and all(r > 0 and np.isfinite(r) for r in rates.values())


def test_every_reading_times_the_same_work():
    """The inputs come from the generator alone: two learners of one seed, one buffer."""
    a, b = (speed.learner("hybrid", np.random.default_rng(7)) for _ in range(2))
    assert np.array_equal(a.buffer.obs, b.buffer.obs) and np.array_equal(a.buffer.rew, b.buffer.rew)
    assert len(a.buffer) == speed.BUFFER and a.steps == a.config.warmup_steps   # acting uses the actor
    for x, y in zip(a.actor.parameters(), b.actor.parameters()):
        assert np.array_equal(x.data, y.data)


def test_the_evaluation_part_steps_every_environment_each_time():
    """A full lockstep batch every step, whatever the actor does: the rate's count is exact."""
    counted = []

    class Counting:
        def __init__(self, agent):
            self.agent, self.obs_dim = agent, agent.obs_dim

        @property
        def actor(self):
            def act(obs):
                counted.append(len(obs))
                return self.agent.actor(obs)
            return act

    agent = speed.learner("ddpg", np.random.default_rng(0))
    speed.evaluation_rate([Counting(agent)], np.random.default_rng(0), envs=3, steps=4)
    assert counted == [3, 3, 3, 3]


def reading(value, pymunk=None):
    rates = dict(speed.REFERENCE_RATES, pymunk=pymunk or speed.REFERENCE_RATES["pymunk"])
    return speed.Reading(value, rates)


def test_a_run_s_readings_give_its_mean_over_time_and_normalised_minutes():
    values, times, lines = iter([10_000.0, 14_000.0, 14_000.0]), iter([100.0, 160.0, 220.0]), []
    readings = speed.Readings(100.0, lines.append, measure=lambda: reading(next(values), 9_000.0),
                              clock=lambda: next(times))
    for at in ("at the start", "after the jobs", "after the outputs"):
        readings.read(at)
    assert [e["seconds"] for e in readings.entries] == [0.0, 60.0, 120.0]
    assert lines[0].startswith("[run] machine speed 10,000 at the start (design §8")
    assert "reach 9,000 control steps/s on one core, the older S" in lines[0]
    s = readings.summary(wall_s=1200.0)
    assert (s["min"], s["max"], s["mean"]) == (10_000.0, 14_000.0, 13_000.0)   # (12,000 + 14,000) / 2
    assert s["normalised_minutes"] == pytest.approx(20.0 * 13_000 / 12_000)
    assert s["budget_minutes"] == pytest.approx(30 * 12_000 / 13_000)
    assert s["reach_min"] == s["reach_max"] == 9_000.0 and len(s["readings"]) == 3


def test_readings_out_of_order_or_none_are_refused():
    with pytest.raises(ValueError, match="at least one reading"):
        speed.run_speed([], 60.0)
    entries = [{"at": a, "seconds": t, "speed": 1.0, "rates": {"pymunk": 1.0}} for a, t in (("a", 5.0), ("b", 1.0))]
    with pytest.raises(ValueError, match="in the order they were taken"):
        speed.run_speed(entries, 60.0)
    one = speed.run_speed(entries[:1], 60.0)
    assert one["mean"] == 1.0 and one["normalised_minutes"] == pytest.approx(1 / 12_000)


def test_jobs_report_their_cpu_and_wall_seconds():
    def work(n, log=None):
        return sum(i * i for i in range(n))

    result, cpu, wall = timed(work, 20_000)
    assert result == sum(i * i for i in range(20_000)) and cpu > 0 and wall > 0
    progress = RunProgress(["a", "b", "c"], log=lambda line: None)
    progress.finished("a", False, (2.0, 3.0))
    progress.finished("b", True)                 # a reused file: no seconds of its own
    progress.finished("c", False, (1.5, 2.0))
    assert (progress.jobs, progress.cpu_s, progress.wall_s) == (2, 3.5, 5.0)


def test_a_quick_run_reports_its_speed_in_both_units(tiny_run):
    out, stdout = tiny_run
    metrics = json.loads((out / "metrics.json").read_text())
    s = metrics["speed"]
    assert [r["at"] for r in s["readings"]] == ["at the start", "after the jobs", "after the outputs"]
    assert metrics["machine_speed"] == s["readings"][0]["rates"]["pymunk"]   # the older S, at the start
    assert s["normalised_minutes"] == pytest.approx(metrics["wall_s"] / 60 * s["mean"] / 12_000)
    jobs = metrics["job_seconds"]
    assert jobs["computed"] > 0 and 0 < jobs["cpu_s"] and 0 < jobs["wall_s"] <= metrics["wall_s"]
    report = (out / "REPORT.md").read_text()
    top = report.split("\n## ", 1)[0]
    assert f"{s['normalised_minutes']:.1f} normalised minutes (wall x the machine speed / 12,000)" in top
    assert f"**Machine speed** (design §8; 12,000 on the reference machine): {s['readings'][0]['speed']:,.0f} " \
           "at the start, " in top
    assert f"min {s['min']:,.0f}, max {s['max']:,.0f}" in top
    assert f"In the older unit S, reach control steps/s on one core at the start: {metrics['machine_speed']:,.0f}" in top
    assert f"{metrics['normalised_minutes']:.1f} normalised minutes (wall x S / 12,000)" in top
    assert f"The {jobs['computed']} computed jobs: {jobs['cpu_s']:,.0f} CPU-seconds over" in top
    lines = stdout.splitlines()
    assert lines[0].startswith("[run] machine speed ") and " at the start " in lines[0]
    assert lines[-1].startswith(f"[run] budget: {s['normalised_minutes']:.1f} normalised minutes of 30 ")
    assert lines[-1].endswith(f"in the older unit S ({metrics['machine_speed']:,.0f} at the start): "
                              f"{metrics['normalised_minutes']:.1f}")


def test_the_shares_are_derived_from_every_training_and_evaluation_of_a_run(tiny_run):
    """benchmarks/speed_shares.py on a run's folder: its counts are the run's, its shares sum to 1."""
    import ast
    import subprocess
    import sys
    from pathlib import Path

    from snnrl.run.formats import load_records

    out = tiny_run[0]
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run([sys.executable, str(root / "benchmarks" / "speed_shares.py"), "--results", str(out),
                           "--rounds", "1"], capture_output=True, text=True, cwd=root, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())
    trainings = [e["training"] for rows in metrics.values() if isinstance(rows, dict)
                 for e in rows.values() if isinstance(e, dict) and "training" in e]
    steps = sum(sum(t["env_steps"]) for t in trainings)
    updates = sum(sum(t["updates"]) for t in trainings)
    evaluated = sum(len(r["path"]) - 1 for path in (out / "evals").glob("*.npz")
                    for env in load_records(path)[0] for r in env)
    assert (f"counts: {sum(len(t['updates']) for t in trainings)} trainings, {steps:,} environment steps, "
            f"{updates:,} updates, {evaluated:,} evaluation steps") in done.stdout
    shares = ast.literal_eval(done.stdout.split("SHARES = ", 1)[1].splitlines()[0])
    assert set(shares) == set(speed.PARTS) and sum(shares.values()) == pytest.approx(1.0, abs=1e-9)


def counted_rates(counter):
    """A stand-in for measure_rates in forked readers: the k-th call reads k times the
    reference machine (each reader a different machine, so the mean is visible)."""
    def rates(rng, **counts):
        with counter.get_lock():
            counter.value += 1
            k = counter.value
        return {p: r * k for p, r in speed.REFERENCE_RATES.items()}
    return rates


def test_readers_at_once_give_the_mean_of_their_speeds_and_rates(monkeypatch):
    import multiprocessing
    counter = multiprocessing.get_context("fork").Value("i", 0)
    monkeypatch.setattr(speed, "measure_rates", counted_rates(counter))
    reading = speed.measure_together(3)
    assert counter.value == 3                                  # every reader measured once
    assert reading.speed == pytest.approx(speed.REFERENCE_SPEED * (1 + 2 + 3) / 3, rel=1e-12)
    assert reading.rates == pytest.approx({p: 2 * r for p, r in speed.REFERENCE_RATES.items()}, rel=1e-12)


def test_a_failing_reader_or_a_bad_count_is_named(monkeypatch):
    def broken(rng, **counts):
        raise MemoryError("no room")
    monkeypatch.setattr(speed, "measure_rates", broken)
    with pytest.raises(RuntimeError, match="a machine-speed reader failed: MemoryError: no room"):
        speed.measure_together(2)
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="processes must be a positive integer"):
            speed.measure_together(bad)


def test_a_run_of_several_processes_reads_with_as_many_readers(monkeypatch):
    asked, lines = [], []
    monkeypatch.setattr(speed, "measure_together", lambda n: asked.append(n) or reading(9_000.0))
    readings = speed.Readings(0.0, lines.append, measure=None, readers=2)
    readings.read("at the start")
    assert asked == [2] and readings.entries[0]["readers"] == 2
    assert "(design §8; 12,000 on the reference machine, 2 readers at once)" in lines[0]


def test_the_report_says_how_many_readers_read_at_once():
    from snnrl.results.report import speed_text
    entry = {"at": "at the start", "seconds": 0.0, "speed": 9_000.0, "rates": dict(speed.REFERENCE_RATES)}
    for readers, words in ((2, "reference machine, each reading 2 readers at once as the run's 2 processes): "),
                           (1, "(design §8; 12,000 on the reference machine): 9,000 at the start")):
        summary = speed.run_speed([dict(entry, readers=readers)], 60.0)
        text = speed_text({"speed": summary, "machine_speed": 11_000.0, "normalised_minutes": 1.0})[0]
        assert words in text

"""The energy-aware actors beside the default (experiments.LEAN, design §9): trained on the
tasks declared `lean`, evaluated in float and at 8 bits, counted like for like."""

import json
from pathlib import Path

import numpy as np

from snnrl.experiments import LEAN, lean_protocol, lean_variants
from snnrl.checkpoints import TRAINING
from snnrl.files import read_npz
from snnrl.results.energy import deep_counts, spiking_counts
from snnrl.run.formats import load_records
from snnrl.run.plan import Options, job_list, make_protocol
from snnrl.tasks import TASKS, make_env


def jobs_of(**options):
    options = Options(quick=True, **options)
    return {j.name for j in job_list(options, make_protocol(options), Path("out"), [0])}


def test_the_plan_trains_the_energy_aware_actors_on_the_tasks_declared_lean():
    names = jobs_of()
    lean = {t for t in TASKS if TASKS[t].lean}
    assert lean == {"reach", "transfer", "chained"}
    assert lean_variants() == {"hybrid-lean": "hybrid", "ddpg-lean": "ddpg"}
    for label in lean_variants():
        assert {n[1] for n in names if n[0] == "train" and n[2] == label} == {"reach", "transfer"}
        assert {n[1] for n in names if n[0] == "eval" and n[2] == label} == lean
        assert {n[1] for n in names if n[0] == "fixed_point" and n[2] == f"{label}-8bit"} == lean
    assert not [n for n in names if "lean" in n[2] and n[2].removesuffix("-8bit") not in lean_variants()]


def test_each_kind_has_its_own_changes():
    base = make_protocol(Options(quick=True))
    spiking, deep = lean_protocol("hybrid", base), lean_protocol("ddpg", base)
    assert spiking.actor_hidden == deep.actor_hidden == (32, 32)
    assert spiking.ddpg.spike_penalty == LEAN["spiking"]["ddpg"]["spike_penalty"] > 0
    assert deep.ddpg.spike_penalty == 0.0 and deep.ddpg == base.ddpg   # a deep actor reports no activity


def test_a_chain_asked_for_alone_brings_its_parts_and_a_task_not_lean_none():
    chained = jobs_of(only=("chained",))
    assert {n[1] for n in chained if n[0] == "train" and n[2] == "hybrid-lean"} == {"reach", "transfer"}
    assert ("eval", "chained", "hybrid-lean", 0) in chained
    assert not [n for n in jobs_of(only=("end_to_end",)) if "lean" in n[2]]
    assert {n[2] for n in jobs_of(agents=("ddpg",)) if "lean" in n[2]} == {"ddpg-lean", "ddpg-lean-8bit"}


def test_the_quick_run_writes_the_energy_aware_rows(tiny_run):
    out, _ = tiny_run
    metrics = json.loads((out / "metrics.json").read_text())
    for task in ("reach", "transfer", "chained"):
        assert set(metrics[f"{task}_lean"]) == {"hybrid", "ddpg"}
        for agent in ("hybrid", "ddpg"):
            assert set(metrics["energy_aware"][agent][task]) >= {"float", "8"}
    assert set(metrics["energy_aware"]["like_for_like"]) == {"reach", "transfer"}
    header, _ = read_npz(out / "checkpoints" / "reach-hybrid-lean-seed0.npz", TRAINING)
    assert header["protocol"]["actor_hidden"] == list(LEAN["spiking"]["actor_hidden"])
    assert header["protocol"]["ddpg"]["spike_penalty"] == LEAN["spiking"]["ddpg"]["spike_penalty"]
    header, _ = read_npz(out / "checkpoints" / "reach-ddpg-lean-seed0.npz", TRAINING)
    assert header["protocol"]["actor_hidden"] == list(LEAN["mlp"]["actor_hidden"])
    assert "spike_penalty" not in header["protocol"]["ddpg"]
    # like for like: each energy-aware actor's own sizes, its own evaluation's counts
    a = metrics["energy_aware"]["like_for_like"]["reach"]
    assert 0 <= metrics["reach_lean"]["hybrid"]["success_mean"] <= 1
    env = make_env("reach")
    extra = load_records(out / "evals" / "reach-hybrid-lean-seed0.npz")[1]
    per_layer = [np.asarray(c) for c in extra["spikes_per_action"]]
    sizes = (2 * env.obs_dim,) + tuple(LEAN["spiking"]["actor_hidden"]) + (len(per_layer[-1]),)
    assert a["sops"] == spiking_counts(sizes, 5, per_layer, len(per_layer[-1]))["sops"]
    extra = load_records(out / "evals" / "reach-ddpg-lean-seed0.npz")[1]
    deep = (env.obs_dim,) + tuple(LEAN["mlp"]["actor_hidden"]) + (env.act_dim,)
    assert a["effective_macs"] == deep_counts(deep, extra["nonzero_per_action"])["effective_macs"]
    report = (out / "REPORT.md").read_text()
    assert "**The energy-aware actors: spiking 32-32 with spike penalty" in report
    assert "| snnrl, energy-aware actors (design §9) |" in report

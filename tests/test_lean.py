"""The energy-aware spiking actor beside the default (experiments.LEAN, design §9): trained
on the tasks declared `lean`, evaluated in float and at 8 bits, counted like for like."""

import json
from pathlib import Path

import numpy as np

from snnrl.experiments import LEAN, lean_variants
from snnrl.checkpoints import TRAINING
from snnrl.files import read_npz
from snnrl.results.energy import spiking_counts
from snnrl.run.formats import load_records
from snnrl.run.plan import Options, job_list, make_protocol
from snnrl.tasks import TASKS, make_env


def jobs_of(**options):
    options = Options(quick=True, **options)
    return {j.name for j in job_list(options, make_protocol(options), Path("out"), [0])}


def test_the_plan_trains_the_energy_aware_actor_on_the_tasks_declared_lean():
    names = jobs_of()
    lean = {t for t in TASKS if TASKS[t].lean}
    assert lean == {"reach", "transfer", "chained"}
    assert {n[1] for n in names if n[0] == "train" and n[2] == "hybrid-lean"} == {"reach", "transfer"}
    assert {n[1] for n in names if n[0] == "eval" and n[2] == "hybrid-lean"} == lean
    assert {n[1] for n in names if n[0] == "fixed_point" and n[2] == "hybrid-lean-8bit"} == lean
    assert not [n for n in names if "lean" in n[2] and n[2] not in ("hybrid-lean", "hybrid-lean-8bit")]
    assert lean_variants() == {"hybrid-lean": "hybrid"}   # no energy-aware deep actor


def test_a_chain_asked_for_alone_brings_its_parts_and_a_task_not_lean_none():
    chained = jobs_of(only=("chained",))
    assert {n[1] for n in chained if n[0] == "train" and n[2] == "hybrid-lean"} == {"reach", "transfer"}
    assert ("eval", "chained", "hybrid-lean", 0) in chained
    assert not [n for n in jobs_of(only=("end_to_end",)) if "lean" in n[2]]
    assert not [n for n in jobs_of(agents=("ddpg",)) if "lean" in n[2]]


def test_the_quick_run_writes_the_energy_aware_rows(tiny_run):
    out, _ = tiny_run
    metrics = json.loads((out / "metrics.json").read_text())
    for task in ("reach", "transfer", "chained"):
        assert set(metrics[f"{task}_lean"]) == {"hybrid"}
        assert set(metrics["energy_aware"][task]) >= {"float", "8"}
    header, _ = read_npz(out / "checkpoints" / "reach-hybrid-lean-seed0.npz", TRAINING)
    settings = header["protocol"]
    assert settings["actor_hidden"] == list(LEAN["actor_hidden"])
    assert settings["ddpg"]["spike_penalty"] == LEAN["ddpg"]["spike_penalty"]
    # like for like: the energy-aware actor's own sizes, its own evaluation's spikes
    a = metrics["energy_aware"]["reach"]["like_for_like"]
    assert 0 <= metrics["reach_lean"]["hybrid"]["success_mean"] <= 1
    env = make_env("reach")
    extra = load_records(out / "evals" / "reach-hybrid-lean-seed0.npz")[1]
    per_layer = [np.asarray(c) for c in extra["spikes_per_action"]]
    sizes = (2 * env.obs_dim,) + tuple(LEAN["actor_hidden"]) + (len(per_layer[-1]),)
    assert a["sops"] == spiking_counts(sizes, 5, per_layer, len(per_layer[-1]))["sops"]
    assert a["effective_macs"] == metrics["energy"]["like_for_like"]["effective_macs"]   # the default deep actor
    report = (out / "REPORT.md").read_text()
    assert "**The energy-aware spiking actor: 32-32, spike penalty" in report
    assert "| snnrl, energy-aware spiking actor (design §9) |" in report

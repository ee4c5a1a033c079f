"""benchmarks/energy_study.py's cells: the penalty and pruning suffixes, the pruning itself
and the operations a pruned actor is counted for."""

import argparse
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from snnrl.lif import SpikingActor
from snnrl.nets import MLP
from snnrl.tasks import make_env

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
spec = importlib.util.spec_from_file_location("energy_study", ROOT / "benchmarks" / "energy_study.py")
study = importlib.util.module_from_spec(spec)
spec.loader.exec_module(study)


def test_a_cell_names_its_kind_width_steps_penalty_and_pruning():
    assert study.parse_cell("spiking-32-5-p0.5-x80") == study.Cell("spiking", 32, 5, 0.5, 80)
    assert study.parse_cell("mlp-64-x50") == study.Cell("mlp", 64, None, 0.0, 50)
    assert study.trained_cell("spiking-32-5-p0.5-x80") == "spiking-32-5-p0.5"
    assert study.cell_protocol("spiking-32-5-p0.5").ddpg.spike_penalty == 0.5
    assert study.cell_protocol("spiking-32-5").ddpg.spike_penalty == 0.0
    assert study.label("spiking-32-5-p2-x50") == "spiking 32-32, T=5, penalty 2, 50% pruned"
    for bad in ("mlp-64-p2", "spiking-32-5-x100", "spiking-32-5-q1", "spiking-32"):
        with pytest.raises(argparse.ArgumentTypeError, match="a cell is"):
            study.parse_cell(bad)


def test_pruning_zeroes_the_smallest_weights_of_each_layer():
    actor = MLP((6, 40, 40, 3), "relu", "tanh", rng=np.random.default_rng(0))
    before = [layer.weight.data.copy() for layer in actor.layers]
    study.prune(actor, 80)
    for layer, w in zip(actor.layers, before):
        kept = layer.weight.data != 0
        assert kept.mean() == pytest.approx(0.2, abs=0.01)
        assert np.abs(w[kept]).min() >= np.abs(w[~kept]).max()      # the largest kept
        np.testing.assert_array_equal(layer.weight.data[kept], w[kept])
    assert [len(f) for f in study.fan_outs(actor)] == [6, 40, 40]


def test_a_pruned_actor_is_counted_for_its_remaining_synapses():
    env = make_env("reach")
    actor = SpikingActor(env.obs_dim, env.act_dim, hidden=(32, 32), rng=np.random.default_rng(1))
    n_out = actor.act_dim * actor.population
    per_layer = [np.full(2 * env.obs_dim, 2.0), np.full(32, 1.0), np.full(32, 3.0), np.full(n_out, 1.0)]
    dense = study.cell_counts("spiking-32-5", "reach", per_layer)
    assert dense["sops"] == 2 * 18 * 32 + 1 * 32 * 32 + 3 * 32 * n_out
    study.prune(actor, 50)
    synapses = study.fan_outs(actor)
    pruned = study.cell_counts("spiking-32-5-x50", "reach", per_layer, synapses=synapses)
    assert pruned["sops"] == sum(np.dot(n, f) for n, f in zip(per_layer, synapses))
    assert pruned["sops"] == pytest.approx(dense["sops"] / 2, rel=0.02)
    assert pruned["parameters"] == sum(map(sum, synapses)) + 32 + 32 + n_out
    deep = study.cell_counts("mlp-32", "reach", [np.ones(env.obs_dim), np.ones(32), np.ones(32)],
                             synapses=[[1] * env.obs_dim, [2] * 32, [0] * 32])
    assert deep["effective_macs"] == env.obs_dim + 64

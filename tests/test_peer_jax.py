"""The JAX peer of benchmarks/peer_jax.py computes what snnrl computes: its spiking actor's
spikes equal SpikingActor's, layer by layer, and an update of either peer lands where
snnrl's lands, from the same weights, batches and noise (small sizes).

Needs the extra `bench` (jax, optax): skipped without it, unless SNNRL_REQUIRE_JAX=1
(.ci/run), which turns the skip into a failure.
"""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from snnrl.ddpg import DDPG, PLAIN, DDPGConfig
from snnrl.lif import SpikingActor, surrogate
from snnrl.nets import MLP

ROOT = Path(__file__).resolve().parents[1]
INSTALL = 'pip install -e ".[bench]"'


@pytest.fixture(scope="module")
def peer():
    try:
        import jax  # noqa: F401
        import optax  # noqa: F401
    except ImportError:
        reason = f"needs jax and optax: {INSTALL}"
        if os.environ.get("SNNRL_REQUIRE_JAX") == "1":
            pytest.fail(f"{reason} (SNNRL_REQUIRE_JAX=1 makes this a failure, not a skip)")
        pytest.skip(reason)
    spec = importlib.util.spec_from_file_location("peer_jax", ROOT / "benchmarks" / "peer_jax.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def spiking_actor(seed=0, gain=3.0):
    actor = SpikingActor(4, 2, hidden=(12, 10), encoding="deterministic", decoding="population",
                         population=5, rng=np.random.default_rng(seed))
    for layer in actor.layers:
        layer.weight.data *= gain   # enough spikes in every layer
    return actor


@pytest.mark.parametrize("time_major", [False, True])
@pytest.mark.parametrize("seed", [0, 1])
def test_the_jax_spiking_actor_spikes_as_snnrl_s(peer, seed, time_major):
    actor = spiking_actor(seed)
    obs = np.random.default_rng(seed + 10).uniform(-1, 1, (16, 4)).astype(np.float32)
    mismatches, action_diff = peer.check_spiking_actor(actor, obs, time_major)
    assert mismatches == [0, 0, 0, 0]
    counts = [s.sum() for s in actor.last_spikes[1:]]
    assert all(0 < c < s.size for c, s in zip(counts, actor.last_spikes[1:])), counts
    assert action_diff < 1e-6


def test_the_jax_surrogate_is_snnrl_s_rectangle(peer):
    import jax
    v = np.linspace(-0.5, 1.5, 401).astype(np.float32)
    spikes, vjp = jax.vjp(peer.spike, v)
    np.testing.assert_array_equal(np.asarray(spikes), (v > 0.5).astype(np.float32))
    np.testing.assert_array_equal(np.asarray(vjp(np.ones_like(v))[0]), surrogate(v))


def small_agent(kind, rng, plain=False):
    actor = spiking_actor() if kind == "hybrid" else MLP((4, 12, 10, 2), "relu", "tanh", rng=rng)
    config = DDPGConfig(critic_hidden=(16, 12), batch_size=8, buffer_size=8, **(PLAIN if plain else {}))
    return DDPG(actor, 4, 2, config, rng)


def small_batches(rng, n, config):
    batches = [(rng.uniform(-1, 1, (8, 4)).astype(np.float32), rng.uniform(-1, 1, (8, 2)).astype(np.float32),
                rng.normal(0, 1, 8).astype(np.float32), rng.uniform(-1, 1, (8, 4)).astype(np.float32),
                (rng.random(8) < 0.2).astype(np.float32)) for _ in range(n)]
    return batches, [rng.normal(0.0, config.target_noise, (8, 2)) for _ in range(n)]


@pytest.mark.parametrize("kind, plain", [("ddpg", False), ("hybrid", False), ("ddpg", True), ("hybrid", True)])
def test_an_update_of_the_peer_lands_where_snnrl_s_does(peer, kind, plain):
    """Four updates (two actor steps, the targets moved twice; plain DDPG's one critic: four
    of each) by both, from one set of weights: every parameter within float32 rounding of
    snnrl's. (peer_jax.py checks its time-major layout's updates too, before it times them.)"""
    rng = np.random.default_rng(3)
    agent = small_agent(kind, rng, plain)
    batches, noise = small_batches(rng, 4, agent.config)
    diffs, moved = peer.check_updates(agent, [peer.JaxPeer(agent)], batches, noise)
    assert moved > 1e-4
    assert max(diffs) < 1e-5, diffs


@pytest.mark.parametrize("kind", ["ddpg", "hybrid"])
def test_the_vmapped_peer_updates_each_seed_as_the_peer_alone(peer, kind):
    """Two seeds side by side (StackedPeer, one vmapped call): after four updates each
    seed's parameters are the lone peer's on that seed's weights and batches, to float32
    rounding, and the two seeds differ (their slices are not one seed's copied)."""
    import jax
    rng = np.random.default_rng(5)
    agents = [small_agent(kind, rng) for _ in range(2)]
    data = [small_batches(rng, 4, agents[0].config) for _ in agents]
    stacked, alone = peer.StackedPeer(agents), [peer.JaxPeer(a) for a in agents]
    for i in range(4):
        stacked.update([d[0][i] for d in data], np.stack([d[1][i] for d in data]).astype(np.float32))
        for one, d in zip(alone, data):
            one.update(d[0][i], d[1][i].astype(np.float32))
    leaves = [np.asarray(x) for x in jax.tree_util.tree_leaves(stacked.state)]
    for seed, one in enumerate(alone):
        for ours, theirs in zip(leaves, jax.tree_util.tree_leaves(one.state)):
            np.testing.assert_allclose(ours[seed], np.asarray(theirs), rtol=0, atol=1e-6)
    assert max(float(np.abs(x[0] - x[1]).max()) for x in leaves) > 1e-3


def test_the_script_runs(peer):
    """benchmarks/peer_jax.py with tiny budgets: the checks and the table."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "peer_jax.py"), "--agents", "ddpg",
                           "--rounds", "1", "--updates", "2", "--check-updates", "2", "--seeds", "2"],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "largest |parameter difference| from snnrl's" in done.stdout
    assert "snnrl/peer" in done.stdout and "CPUs [" in done.stdout
    assert "vmapped over 2 seeds" in done.stdout and "snnrl/vmapped" in done.stdout

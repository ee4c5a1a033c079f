import numpy as np
import pytest

from snnrl.results.energy import deep_energy, energy_table, spiking_energy
from snnrl.lif import SpikingActor


def test_hand_counted_tiny_network():
    """Sizes (2, 3, 1), T = 2, one action: input neurons fire 1 and 2 times, hidden 0, 1, 2.
    SOPs = 3 input spikes x fan-out 3 + 3 hidden spikes x fan-out 1 = 12;
    neuron updates = T x (3 + 1) = 8."""
    counts = [np.array([[1, 2]]), np.array([[0, 1, 2]]), np.array([[1]])]
    e = spiking_energy((2, 3, 1), 2, counts)
    assert e["sops"] == 12 and e["neuron_updates"] == 8
    assert e["firing_rate"] == [0.75, 0.5, 0.5]
    assert e["energy_45nm_J"] == pytest.approx(12 * 0.9e-12)
    assert e["energy_loihi_J"] == pytest.approx(12 * 23.6e-12 + 8 * 81e-12)
    d = deep_energy((2, 3, 1))
    assert d["macs"] == 9 and d["energy_45nm_J"] == pytest.approx(9 * 4.6e-12)
    assert energy_table(e, d)["ratio_45nm"] == pytest.approx(12 * 0.9 / (9 * 4.6))


def test_counts_average_over_actions_and_readout_counts_as_macs():
    counts = [np.array([[2, 0], [0, 0]]), np.array([[1, 1, 1], [0, 0, 0]]), np.array([[0], [0]])]
    e = spiking_energy((2, 3, 1), 2, counts, readout_macs=10)
    assert e["sops"] == (2 / 2) * 3 + (3 / 2) * 1
    assert e["energy_45nm_J"] == pytest.approx(e["sops"] * 0.9e-12 + 10 * 4.6e-12)


def test_from_a_real_actor_call():
    actor = SpikingActor(3, 2, hidden=(8,), timesteps=4, encoding="deterministic", rng=np.random.default_rng(0))
    obs = np.array([[1.0, -0.5, 0.0]], np.float32)
    actor(obs)
    e = spiking_energy((6, 8, 2), 4, actor.spike_counts())
    hidden_spikes = actor.last_spikes[1].sum()
    assert e["sops"] == (4 + 2) * 8 + hidden_spikes * 2   # x = 1 fires 4 of 4 steps, -0.5 fires 2
    with pytest.raises(ValueError, match="2 spike-count arrays for 3 layers"):
        spiking_energy((6, 8, 2), 4, actor.spike_counts()[:2])

"""Energy per action of the two actors, from operation counts (SPEC §9).

The paper motivates the spiking actor by its energy on neuromorphic hardware (§1, §5)
but reports no figure; this estimate counts operations on the evaluation rollouts:

- spiking actor: synaptic operations SOP = sum_t sum_layers (spikes into the layer x
  its fan-out), each an accumulate; neuron updates = T x (LIF neurons). A population
  readout adds act_dim x population MACs;
- deep actor: MACs = sum_layers (in x out); activations are not counted.

Energy per operation: 45 nm CMOS (Horowitz, ISSCC 2014): 0.9 pJ per 32-bit float add
(an accumulate), 4.6 pJ per 32-bit float multiply-accumulate (3.7 pJ mult + 0.9 pJ add);
Intel Loihi (Davies et al., IEEE Micro 2018): 23.6 pJ per synaptic spike op, 81 pJ per
neuron update. The ratio hybrid / DDPG compares both actors on the 45 nm figures.
"""

import numpy as np

E_AC_45NM = 0.9e-12       # J per accumulate (Horowitz 2014, fp32 add)
E_MAC_45NM = 4.6e-12      # J per multiply-accumulate (Horowitz 2014, fp32 mult + add)
E_SOP_LOIHI = 23.6e-12    # J per synaptic op (Davies et al. 2018)
E_NEURON_LOIHI = 81e-12   # J per neuron update (Davies et al. 2018)


def spiking_energy(layer_sizes, timesteps, spike_counts, readout_macs=0):
    """Per-action figures of a spiking actor.

    layer_sizes: (n_in, hidden..., n_out) neuron counts, input spike generators first;
    spike_counts: one array per layer (input first), shape (actions, n_l), spikes per
    neuron over the T steps of each action; readout_macs: MACs of a non-spiking readout.
    """
    if len(spike_counts) != len(layer_sizes):
        raise ValueError(f"{len(spike_counts)} spike-count arrays for {len(layer_sizes)} layers")
    per_layer = [np.asarray(c, np.float64).sum(axis=1).mean() for c in spike_counts]  # spikes per action
    fan_out = layer_sizes[1:]
    sops = float(sum(s * n for s, n in zip(per_layer[:-1], fan_out)))   # spikes x fan-out
    neuron_updates = float(timesteps * sum(fan_out))                    # every LIF neuron, every step
    rates = [s / (timesteps * n) for s, n in zip(per_layer, layer_sizes)]
    return {
        "sops": sops,
        "neuron_updates": neuron_updates,
        "readout_macs": float(readout_macs),
        "firing_rate": [float(r) for r in rates],
        "energy_45nm_J": sops * E_AC_45NM + readout_macs * E_MAC_45NM,
        "energy_loihi_J": sops * E_SOP_LOIHI + neuron_updates * E_NEURON_LOIHI,
    }


def deep_energy(layer_sizes):
    """Per-action figures of an MLP actor: MACs = sum in x out."""
    macs = float(sum(a * b for a, b in zip(layer_sizes[:-1], layer_sizes[1:])))
    return {"macs": macs, "energy_45nm_J": macs * E_MAC_45NM}


def energy_table(hybrid, ddpg):
    """Both actors' figures and the ratio hybrid / DDPG of their 45 nm energy."""
    return {"hybrid": hybrid, "ddpg": ddpg,
            "ratio_45nm": hybrid["energy_45nm_J"] / ddpg["energy_45nm_J"]}

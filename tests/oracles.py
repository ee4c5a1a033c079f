"""Run a NIR graph in snnTorch and in Norse, step by step, and record every CubaLIF layer's
spikes: the oracles of tests/test_neuromorphic.py (needs torch, snntorch, norse, nirtorch).

    python -m snnrl.neuromorphic CHECKPOINT.npz OUT.nir --readout
    python tests/oracles.py CHECKPOINT.npz OUT.nir     # spike mismatches, layer by layer

Both frameworks are fed the same input spike trains as the SpikingActor, one step per call
with the states kept between steps and zeroed per batch. Spikes are compared, not voltages:
ours are stored before the reset, theirs after it.
"""

import sys

import numpy as np
import snntorch
import torch
from norse.torch import from_nir as norse_from_nir
from norse.torch.utils.import_nir import CubaLIF as NorseCubaLIF
from snntorch.import_nir import import_from_nir

torch.set_num_threads(1)   # small matmuls; a 2-core machine shared with other work


def record(net, kind, spikes_of):
    """Forward hooks on the modules of `kind`: {name: [spikes per step]}, in graph order."""
    names = [(name, m) for name, m in net.named_modules() if isinstance(m, kind)]
    recorded = {name: [] for name, _ in names}
    for name, module in names:
        module.register_forward_hook(
            lambda mod, inputs, out, name=name: recorded[name].append(spikes_of(out).numpy().copy()))
    return recorded, [m for _, m in names]


def as_arrays(recorded, outputs):
    """(each layer's spikes [T, B, n], the graph's outputs [T, B, n_out])."""
    layers = [np.stack(steps) for steps in recorded.values()]
    return layers, np.stack([o.numpy() for o in outputs])


def run_snntorch(graph, spikes):
    """snntorch.import_nir.import_from_nir(graph) on spikes [T, B, n_in] (its dt is 1e-4)."""
    net = import_from_nir(graph)
    recorded, lifs = record(net, snntorch.Synaptic, lambda out: out)
    for lif in lifs:
        lif.reset_mem()                                   # states zeroed, as ours per action
    with torch.no_grad():
        outputs = [net(torch.from_numpy(np.ascontiguousarray(s)))[0] for s in spikes]
    return as_arrays(recorded, outputs)


def run_norse(graph, spikes, dt):
    """norse.torch.from_nir(graph, dt=dt) on spikes [T, B, n_in] (dt must be passed)."""
    net = norse_from_nir(graph, dt=dt)
    recorded, _ = record(net, NorseCubaLIF, lambda out: out[0])
    state, outputs = None, []                             # None: zero states
    with torch.no_grad():
        for s in spikes:
            out, state = net(torch.from_numpy(np.ascontiguousarray(s)), state)
            outputs.append(out)
    return as_arrays(recorded, outputs)


def mismatches(layers, actor):
    """Spikes that differ from the actor's last call, per layer."""
    return [int(np.sum(theirs != ours)) for theirs, ours in zip(layers, actor.last_spikes[1:])]


def readout_actions(outputs):
    """PopSAN's actions from the readout node's outputs [T, B, act_dim]: tanh of the sum."""
    return np.tanh(outputs.astype(np.float64).sum(axis=0))


def visited(actor, task, envs=32, steps=10):
    """Observations [envs x steps, obs_dim] that the actor meets on the task, noise-free,
    from sampled configurations (an episode that ends starts again)."""
    from snnrl.autograd import no_grad
    from snnrl.tasks import make_env

    envs = [make_env(task, seed=i) for i in range(envs)]
    obs = np.stack([env.reset()[0] for env in envs])
    seen = []
    for _ in range(steps):
        seen.append(obs.copy())
        with no_grad():
            actions = actor(obs).data
        for i, (env, action) in enumerate(zip(envs, actions)):
            obs[i], _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                obs[i] = env.reset()[0]
    return np.concatenate(seen)


def main(checkpoint, exported):
    """The file that `python -m snnrl.neuromorphic CHECKPOINT EXPORTED` wrote, in both
    frameworks, against the checkpoint's best actor in snnrl, on observations it meets."""
    from snnrl import neuromorphic
    from snnrl.checkpoints import actor_from_checkpoint

    actor, header = actor_from_checkpoint(checkpoint, "best", rng=0)
    graph = neuromorphic.read(exported)
    obs = visited(actor, header["meta"]["task"])
    spikes = actor.encode(obs)
    ours = actor.run(spikes).data
    for name, (layers, outputs) in (("snnTorch", run_snntorch(graph, spikes)),
                                    ("Norse", run_norse(graph, spikes, neuromorphic.DT))):
        line = (f"{name}: {mismatches(layers, actor)} spike mismatches per layer over {len(obs)} observations "
                f"x {actor.timesteps} steps ({sum(int(s.sum()) for s in actor.last_spikes[1:])} spikes of ours)")
        if graph.metadata["readout"]:
            line += f", actions within {np.abs(readout_actions(outputs) - ours).max():.1e}"
        print(line)


if __name__ == "__main__":
    main(*sys.argv[1:3])

"""The agent registry's declarations (snnrl.registry.Agent): "hybrid" (spiking actor, deep
critic: the paper's) and "ddpg" (deep actor, deep critic: classical DDPG), both trained by
DDPG with the same settings, and the comparison the tables draw, hybrid against DDPG.

An agent is an actor and a learner (design §11): the actor factories are below, the
learner is `DDPG_ALGORITHM` unless an agent declares its own (examples/custom_agent.py
declares SAC). The paper's algorithm (plain DDPG) and the reach ablations are variants
of these agents under other protocols (snnrl.experiments.ablation_protocol).
"""

from snnrl.ddpg import DDPG
from snnrl.demo_ddpg import DemoDDPG
from snnrl.her_ddpg import HerDDPG
from snnrl.lif import SpikingActor
from snnrl.nets import MLP
from snnrl.registry import AGENTS, COMPARISONS, Agent, Algorithm, Comparison, register  # noqa: F401


def ddpg_learner(actor, obs_dim, act_dim, protocol, rng, update_every):
    """DDPG (snnrl.ddpg) with the run's DDPGConfig."""
    return DDPG(actor, obs_dim, act_dim, protocol.ddpg, rng, update_every)


def demo_ddpg_learner(actor, obs_dim, act_dim, protocol, rng, update_every, **levers):
    """DDPG from demonstrations (snnrl.demo_ddpg), with a task scheme's levers."""
    return DemoDDPG(actor, obs_dim, act_dim, protocol.ddpg, rng, update_every, **levers)


def her_ddpg_learner(actor, obs_dim, act_dim, protocol, rng, update_every, **levers):
    """DDPG with hindsight relabelling (snnrl.her_ddpg), with a task scheme's levers."""
    return HerDDPG(actor, obs_dim, act_dim, protocol.ddpg, rng, update_every, **levers)


# its hyperparameters are the Protocol's DDPGConfig, which checkpoints record already
DDPG_ALGORITHM = Algorithm("ddpg", ddpg_learner, demonstrations=demo_ddpg_learner,
                           relabelling=her_ddpg_learner)


def algorithm_of(agent):
    """The Algorithm that trains `agent` (an Agent): its own, or DDPG."""
    return agent.algorithm or DDPG_ALGORITHM


def spiking_actor(obs_dim, act_dim, protocol, rng):
    """The hybrid agent's actor: LIF layers trained by STBP (lif.SpikingActor; §3)."""
    return SpikingActor(obs_dim, act_dim, protocol.actor_hidden, protocol.timesteps,
                        protocol.encoding, rng=rng, decoding=protocol.decoding)


def deep_actor(obs_dim, act_dim, protocol, rng):
    """Classical DDPG's actor: an MLP with ReLU hidden layers and a tanh output."""
    return MLP((obs_dim,) + tuple(protocol.actor_hidden) + (act_dim,), "relu", "tanh", rng=rng)


register(Agent("hybrid", spiking_actor, "Hybrid DDPG", short="hybrid", noun="the hybrid agent",
               kind="spiking", color="tab:blue", training_cost=2.0))   # a hybrid update costs ~2x
register(Agent("ddpg", deep_actor, "DDPG", short="DDPG", noun="classical DDPG", kind="mlp",
               color="tab:orange"))
register(Comparison("hybrid", "ddpg", claim="the paper's claim that the hybrid agent beats classical DDPG"))

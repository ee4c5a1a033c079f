"""The JAX/XLA peer: snnrl's two DDPG updates written in JAX in CleanRL's shape (one
`jax.jit`-compiled function per update), beside snnrl's own, at the default sizes.

    python benchmarks/peer_jax.py [--updates N] [--rounds N] [--check-updates N] [--seeds K]

Needs the extra `bench` (pip install -e ".[bench]": jax, jaxlib, optax), never a
dependency of the package. What one call computes is what one DDPG.update computes
(design §6; snnrl.ddpg): TD3's twin critics 256-256 ReLU on concat(obs, act), the smaller
target estimate, target smoothing noise 0.2 clipped at 0.5, y = r + gamma (1 - done)
min Q', each critic's squared TD error, Adam (Kingma & Ba, optax.adam) at snnrl's learning
rates; every second call also the actor step, L = -Q_1(s, mu(s)) + 0.2 mean(z^2) on the
actor's pre-activation z, with the updated Q_1, and the soft target updates, tau 0.01.
The two variants are compiled separately. The actor is either

    deep      256-256 ReLU, tanh out (z: the pre-tanh output)
    hybrid    snnrl.lif's spiking actor: LIF layers 256-256 and 10 output neurons per
              action, T = 5, c_t = 0.5 c_{t-1} + W x_t + b, v_t = 0.75 v_{t-1} (1 - o_{t-1})
              + c_t, o_t = H(v_t - 0.5) (strict >), the gradient through the reset (1 - o),
              the rectangular surrogate (1 on |v - 0.5| < 0.5) as a jax.custom_vjp, each
              layer's time loop a jax.lax.scan (its input current for all T steps one
              product, as snnrl's stbp), PopSAN's readout (a learned linear map per action
              of its 10 rates, tanh; z: the pre-tanh readout)

The spiking actor's input spikes come from snnrl.lif.encode_deterministic, in numpy, inside
the timed call (a float32 re-implementation in XLA differs from its float64 arithmetic on
values within 1e-6 of a step; the encoding's cost is printed apart).

Before timing, once: the JAX spiking actor's spikes, layer by layer, against snnrl's
SpikingActor on the same weights and observations, and its actions; then a few updates of
each peer against snnrl's from the same weights, batches and smoothing noise (both
agents), as the largest difference of any parameter afterwards.

Timing: one thread each (one BLAS thread for snnrl; XLA_FLAGS below, set before jax is
imported, and the CPU time of the JAX rounds against their wall time to show that it ran
on one core), the same batches and noise, in interleaved rounds (snnrl then JAX, then JAX
then snnrl, ...), each call waited for (a training loop acts after every update); min and
median of the wall time over the rounds, and the min of the CPU time (on a shared machine
the time a process waits for its core drops out of it); the FLOP floor of an update from benchmarks/floor.py.
Then, with --seeds K > 1 (default 3), seeds side by side: the peer alone and `jax.vmap`ped over
K seeds (one compiled call for all, `StackedPeer`), per seed, against snnrl's update alone.
"""

import os

# One thread for XLA, set before jax is imported. The flags alone leave XLA's CPU client a
# thread pool as large as the CPUs the process may run on (measured: four threads busy in
# turns), so the script also pins itself to one CPU (the pool then has one thread); an
# import of this module (the tests) sets the flags only.
XLA_ONE_THREAD = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
if XLA_ONE_THREAD not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {XLA_ONE_THREAD}".strip()
os.environ.setdefault("JAX_PLATFORMS", "cpu")
if __name__ == "__main__" and hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from functools import partial, reduce  # noqa: E402
from pathlib import Path  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optax  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import floor  # noqa: E402  (benchmarks/floor.py: the products of an update, the floor)

from snnrl.blas import single_thread  # noqa: E402
from snnrl.lif import (CURRENT_DECAY, SURROGATE_HALF_WIDTH, SURROGATE_SCALE, V_TH,  # noqa: E402
                       VOLTAGE_DECAY, SpikingActor, encode_deterministic)


# ---- networks ------------------------------------------------------------------------

def mlp_params(net):
    """Copies of an snnrl MLP's weights, [(W, b), ...] (W of shape (in, out), as snnrl stores it)."""
    return [(jnp.array(layer.weight.data), jnp.array(layer.bias.data)) for layer in net.layers]


def mlp(params, x):
    """The last layer's pre-activation of a ReLU MLP."""
    for W, b in params[:-1]:
        x = jax.nn.relu(x @ W + b)
    W, b = params[-1]
    return x @ W + b


def deep_actor(params, obs):
    """(action, pre-tanh z) of the deep actor."""
    z = mlp(params, obs)
    return jnp.tanh(z), z


@jax.custom_vjp
def spike(v):
    """o = H(v - V_th), strict >, with the rectangular surrogate as its derivative."""
    return (v > V_TH).astype(v.dtype)


def _spike_forward(v):
    return spike(v), v


def _spike_backward(v, g):
    return (g * (jnp.abs(v - V_TH) < SURROGATE_HALF_WIDTH).astype(v.dtype) * SURROGATE_SCALE,)


spike.defvjp(_spike_forward, _spike_backward)


def lif_step(carry, i_t):
    """One step of a LIF layer: states (c, v, o) at t - 1 and the input current I_t."""
    c, v, o = carry
    c = CURRENT_DECAY * c + i_t                           # c_t = 0.5 c_{t-1} + W x_t + b
    v = VOLTAGE_DECAY * v * (1 - o) + c                   # v_t = 0.75 v_{t-1} (1 - o_{t-1}) + c_t
    o = spike(v)                                          # o_t = H(v_t - 0.5)
    return (c, v, o), o


def lif_layer(current):
    """Spikes [T, B, n] of a LIF layer for input currents I_t [T, B, n], states from zero
    (the scan unrolled: measured faster than a loop of T = 5 steps in XLA)."""
    zero = jnp.zeros_like(current[0])
    return jax.lax.scan(lif_step, (zero, zero, zero), current, unroll=True)[1]


def spiking_params(actor):
    """An snnrl SpikingActor's state_dict as {"layers": [(W, b), ...], "decoder": (w, b)}."""
    state = actor.state_dict()
    layers = [(jnp.array(state[f"layers.{i}.weight"].data), jnp.array(state[f"layers.{i}.bias"].data))
              for i in range(len(actor.layers))]
    return {"layers": layers, "decoder": (jnp.array(actor.decoder_weight.data),
                                          jnp.array(actor.decoder_bias.data))}


def spiking_layers(params, spikes, time_major=False):
    """Every layer's spikes [T, B, n], the input's first, for input spikes [T, B, n_in]:
    layer by layer, each layer's input current for all T steps one product (snnrl's
    stbp), or `time_major`, one scan over time through all layers (PopSAN's loop)."""
    if not time_major:
        out = [spikes]
        for W, b in params["layers"]:
            out.append(lif_layer(out[-1] @ W + b))        # I_t = o^{l-1}_t W + b, all t at once
        return out

    def step(states, x):
        states, out = list(states), []
        for l, (W, b) in enumerate(params["layers"]):
            states[l], x = lif_step(states[l], x @ W + b)
            out.append(x)
        return states, out
    zeros = [(jnp.zeros((spikes.shape[1], W.shape[1]), spikes.dtype),) * 3 for W, _ in params["layers"]]
    return [spikes] + jax.lax.scan(step, zeros, spikes, unroll=True)[1]


def spiking_actor(params, spikes, time_major=False):
    """(action, pre-tanh z) of the spiking actor with population decoding (PopSAN)."""
    w, b = params["decoder"]
    rate = spiking_layers(params, spikes, time_major)[-1].mean(axis=0)          # count / T, [B, act pop]
    z = (rate.reshape(rate.shape[0], *w.shape) * w).sum(axis=-1) + b
    return jnp.tanh(z), z


# ---- the TD3 update ------------------------------------------------------------------

def make_update(actor_fn, cfg):
    """(critic step, critic + actor + target step), both jitted: (state, batch, eps) ->
    (state, losses). `batch` is (actor input of s, obs, act, rew, actor input of s', next_obs,
    terminated): the actor input is obs for the deep actor, its input spikes for the spiking one."""
    critic_tx, actor_tx = optax.adam(cfg.critic_lr), optax.adam(cfg.actor_lr)

    def critic_step(state, batch, eps):
        _, obs, act, rew, next_in, next_obs, terminated = batch
        next_act = actor_fn(state["target_actor"], next_in)[0]
        noise = jnp.clip(eps, -cfg.target_noise_clip, cfg.target_noise_clip)   # TD3 smoothing
        next_act = jnp.clip(next_act + noise, -1, 1)
        next_sa = jnp.concatenate([next_obs, next_act], axis=1)
        next_q = reduce(jnp.minimum, [mlp(p, next_sa)[:, 0] for p in state["target_critics"]])  # one: plain DDPG
        y = (rew + cfg.gamma * (1.0 - terminated) * next_q)[:, None]
        sa = jnp.concatenate([obs, act], axis=1)
        critics, opts, losses = [], [], []
        for params, opt in zip(state["critics"], state["critic_opts"]):
            loss, grads = jax.value_and_grad(lambda p: jnp.mean((mlp(p, sa) - y) ** 2))(params)
            updates, opt = critic_tx.update(grads, opt)
            critics.append(optax.apply_updates(params, updates))
            opts.append(opt)
            losses.append(loss)
        return {**state, "critics": critics, "critic_opts": opts}, losses

    def full_step(state, batch, eps):
        state, losses = critic_step(state, batch, eps)
        actor_in, obs = batch[0], batch[1]
        critic = state["critics"][0]

        def actor_loss(params):
            action, z = actor_fn(params, actor_in)
            q = mlp(critic, jnp.concatenate([obs, action], axis=1))
            return -jnp.mean(q) + cfg.preact_penalty * jnp.mean(z * z)
        loss, grads = jax.value_and_grad(actor_loss)(state["actor"])
        updates, actor_opt = actor_tx.update(grads, state["actor_opt"])
        actor = optax.apply_updates(state["actor"], updates)
        soft = partial(optax.incremental_update, step_size=cfg.tau)   # tau new + (1 - tau) old
        state = {**state, "actor": actor, "actor_opt": actor_opt,
                 "target_actor": soft(actor, state["target_actor"]),
                 "target_critics": [soft(c, t) for c, t in zip(state["critics"], state["target_critics"])]}
        return state, losses + [loss]

    return jax.jit(critic_step, donate_argnums=0), jax.jit(full_step, donate_argnums=0)


class JaxPeer:
    """The JAX twin of an snnrl DDPG agent, from its current weights; `update(batch, eps)`
    is one call of DDPG.update's (the actor step every policy_delay calls)."""

    def __init__(self, agent, time_major=False):
        cfg = agent.config
        self.config, self.spiking = cfg, isinstance(agent.actor, SpikingActor)
        self.timesteps = agent.actor.timesteps if self.spiking else None
        params = spiking_params if self.spiking else mlp_params
        critic_tx, actor_tx = optax.adam(cfg.critic_lr), optax.adam(cfg.actor_lr)
        critics = [mlp_params(c) for c in agent.critics]
        actor = params(agent.actor)
        self.state = {"actor": actor, "actor_opt": actor_tx.init(actor),
                      "critics": critics, "critic_opts": [critic_tx.init(c) for c in critics],
                      "target_actor": params(agent.target_actor),
                      "target_critics": [mlp_params(c) for c in agent.target_critics]}
        actor_fn = partial(spiking_actor, time_major=time_major) if self.spiking else deep_actor
        self.steps = make_update(actor_fn, cfg)
        self.calls = 0

    def actor_input(self, obs):
        return encode_deterministic(obs, self.timesteps) if self.spiking else obs

    def update(self, batch, eps):
        obs, act, rew, next_obs, terminated = batch
        inputs = (self.actor_input(obs), obs, act, rew, self.actor_input(next_obs), next_obs, terminated)
        self.calls += 1
        step = self.steps[self.calls % self.config.policy_delay == 0]
        self.state, losses = step(self.state, inputs, eps)
        return jax.block_until_ready(losses)


class StackedPeer:
    """JaxPeer for K agents at once: their states stacked on a leading axis, each step
    `jax.vmap`ped over it and compiled once (seeds side by side, PureJaxRL's way)."""

    def __init__(self, agents):
        peers = [JaxPeer(a) for a in agents]
        self.config, self.peer = peers[0].config, peers[0]
        self.state = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *[p.state for p in peers])
        actor_fn = partial(spiking_actor, time_major=False) if peers[0].spiking else deep_actor
        self.steps = [jax.jit(jax.vmap(step), donate_argnums=0) for step in make_update(actor_fn, self.config)]
        self.calls = 0

    def update(self, batches, eps):
        """One update of every seed: `batches` one (obs, act, rew, next_obs, terminated) per seed."""
        rows = [(self.peer.actor_input(o), o, a, r, self.peer.actor_input(o2), o2, d) for o, a, r, o2, d in batches]
        inputs = tuple(np.stack(column) for column in zip(*rows))
        self.calls += 1
        step = self.steps[self.calls % self.config.policy_delay == 0]
        self.state, losses = step(self.state, inputs, eps)
        return jax.block_until_ready(losses)


def stacked_parts(kind, stack, updates, rounds):
    """(seconds per update of the peer alone, per seed of it vmapped over `stack` seeds),
    min over interleaved rounds; each seed's agent has weights of its own."""
    agents = [floor.filled_agent("reach", kind)[0] for _ in range(stack)]
    for seed, agent in enumerate(agents[1:], 1):   # other weights per seed, as other seeds have
        for p in agent.actor.parameters() + [q for c in agent.critics for q in c.parameters()]:
            p.data += np.random.default_rng(seed).normal(0, 1e-3, p.shape).astype(p.dtype)
    single, stacked = JaxPeer(agents[0]), StackedPeer(agents)
    cfg, rng = agents[0].config, np.random.default_rng(2)
    n = max(cfg.policy_delay, updates - updates % cfg.policy_delay)
    batches = [[a.buffer.sample(cfg.batch_size, rng) for a in agents] for _ in range(n)]
    noise = [rng.normal(0, cfg.target_noise, (stack, cfg.batch_size, agents[0].act_dim)).astype(np.float32)
             for _ in range(n)]

    def run(peer_update, one):
        start = time.perf_counter()
        for batch, eps in zip(batches, noise):
            peer_update(batch[0], eps[0]) if one else peer_update(batch, eps)
        return (time.perf_counter() - start) / n
    sides = [("alone", lambda: run(single.update, True)), ("vmapped", lambda: run(stacked.update, False))]
    for _, side in sides:   # compile both variants
        side()
    times = {"alone": [], "vmapped": []}
    for r in range(rounds):
        for name, side in sides if r % 2 == 0 else sides[::-1]:
            times[name].append(side())
    return min(times["alone"]), min(times["vmapped"]) / stack


# ---- the checks ----------------------------------------------------------------------

def check_spiking_actor(actor, obs, time_major=False):
    """(spike mismatches per layer, the largest |action difference|) of the JAX spiking actor
    against snnrl's `actor` (deterministic encoding, population decoding) on `obs`."""
    expected = actor(obs).data
    spikes = jnp.asarray(encode_deterministic(np.asarray(obs, actor.dtype), actor.timesteps, actor.dtype))
    params = spiking_params(actor)
    layers = jax.jit(spiking_layers, static_argnums=2)(params, spikes, time_major)
    action = np.asarray(jax.jit(spiking_actor, static_argnums=2)(params, spikes, time_major)[0])
    mismatches = [int((np.asarray(ours) != theirs).sum()) for ours, theirs in zip(layers, actor.last_spikes)]
    return mismatches, float(np.abs(action - expected).max())


class Draws:
    """An rng whose normal() returns the given arrays in turn: DDPG.update's smoothing noise."""

    def __init__(self, arrays):
        self.arrays, self.i = arrays, 0

    def normal(self, loc, scale, size):
        out = self.arrays[self.i % len(self.arrays)]
        self.i += 1
        assert out.shape == tuple(size)
        return out


def snnrl_weights(agent):
    """Every parameter of an snnrl agent: actor, critics, target actor, target critics."""
    nets = [agent.actor, *agent.critics, agent.target_actor, *agent.target_critics]
    return [p.data.copy() for net in nets for p in net.parameters()]


def peer_weights(peer):
    s = peer.state
    leaves = lambda tree: [np.asarray(x) for x in jax.tree_util.tree_leaves(tree)]  # noqa: E731
    if peer.spiking:   # snnrl's order: layers, then the decoder
        actor = lambda p: leaves(p["layers"]) + leaves(p["decoder"])  # noqa: E731
    else:
        actor = leaves
    return (actor(s["actor"]) + leaves(s["critics"]) + actor(s["target_actor"])
            + leaves(s["target_critics"]))


def check_updates(agent, peers, batches, noise):
    """The largest |difference| of any parameter after the same updates by snnrl's `agent`
    and by each of `peers` (made from its weights), and the largest parameter change the
    updates made, for scale."""
    start = snnrl_weights(agent)
    agent.rng = Draws(noise)
    for batch in batches:
        agent.update(*batch)
    ours, diffs = snnrl_weights(agent), []
    for peer in peers:
        for batch, eps in zip(batches, noise):
            peer.update(batch, eps.astype(np.float32))
        theirs = peer_weights(peer)
        assert [a.shape for a in ours] == [b.shape for b in theirs]
        diffs.append(max(float(np.abs(a - b).max()) for a, b in zip(ours, theirs)))
    return diffs, max(float(np.abs(a - b).max()) for a, b in zip(ours, start))


# ---- timing --------------------------------------------------------------------------

def time_snnrl(agent, batches, noise):
    """(wall seconds per update, CPU seconds of the process per update)."""
    agent.rng = Draws(noise)
    start, cpu = time.perf_counter(), time.process_time()
    for batch in batches:
        agent.update(*batch)
    return (time.perf_counter() - start) / len(batches), (time.process_time() - cpu) / len(batches)


def time_jax(peer, batches, noise32):
    """(wall seconds per update, CPU seconds of all the process's threads per update)."""
    start, cpu = time.perf_counter(), time.process_time()
    for batch, eps in zip(batches, noise32):
        peer.update(batch, eps)
    return (time.perf_counter() - start) / len(batches), (time.process_time() - cpu) / len(batches)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=100, help="updates per round")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--check-updates", type=int, default=4, help="updates of the update check")
    parser.add_argument("--agents", default="ddpg,hybrid")
    parser.add_argument("--seeds", type=int, default=3,
                        help="K: also the peer vmapped over K seeds, per seed (1: alone only)")
    args = parser.parse_args()
    if args.seeds < 1:
        parser.error("--seeds must be a positive integer")
    from snnrl.run.plan import machine_speed
    print(f"jax {jax.__version__} ({jax.default_backend()}), optax {optax.__version__}; "
          f"XLA_FLAGS={os.environ['XLA_FLAGS']!r}")
    print(f"S = {machine_speed():,.0f} reach control steps/s on one core (snnrl.run.plan.machine_speed); "
          f"load average {os.getloadavg()[0]:.2f}")
    rows = []
    with single_thread():
        for kind in args.agents.split(","):
            agent, rng = floor.filled_agent("reach", kind)
            cfg = agent.config
            n = max(cfg.policy_delay, args.updates - args.updates % cfg.policy_delay)
            batches = [agent.buffer.sample(cfg.batch_size, rng) for _ in range(n)]
            noise = [rng.normal(0.0, cfg.target_noise, (cfg.batch_size, agent.act_dim)) for _ in range(n)]
            noise32 = [e.astype(np.float32) for e in noise]
            layouts = {"JAX": False, "JAX time-major": True} if kind == "hybrid" else {"JAX": False}
            if kind == "hybrid":
                for name, time_major in layouts.items():
                    mismatches, action_diff = check_spiking_actor(agent.actor, batches[0][0], time_major)
                    print(f"[check] {name} spiking actor against snnrl's, batch {cfg.batch_size}: spike "
                          f"mismatches per layer {mismatches}, largest |action difference| {action_diff:.2e}")
            peers = {name: JaxPeer(agent, time_major) for name, time_major in layouts.items()}
            k = args.check_updates - args.check_updates % cfg.policy_delay or cfg.policy_delay
            diffs, moved = check_updates(agent, list(peers.values()), batches[:k], noise[:k])
            for name, diff in zip(peers, diffs):
                print(f"[check] {kind}, {name}: after {k} updates from the same weights, batches and "
                      f"noise, the largest |parameter difference| from snnrl's is {diff:.2e} (the "
                      f"updates moved parameters by up to {moved:.2e})")
            for _ in range(2):   # warm up: both compiled variants, snnrl's caches
                for peer in peers.values():
                    time_jax(peer, batches[:2 * cfg.policy_delay], noise32)
                time_snnrl(agent, batches[:2 * cfg.policy_delay], noise)
            encode_s = 0.0
            if kind == "hybrid":
                start = time.perf_counter()
                for b in batches:
                    encode_deterministic(b[0], agent.actor.timesteps), encode_deterministic(b[3], agent.actor.timesteps)
                encode_s = (time.perf_counter() - start) / n
            times = {name: [] for name in ("snnrl", *peers)}
            cpu = {name: [] for name in times}
            floors, products = [], floor.update_products(agent)
            sides = [("snnrl", lambda: time_snnrl(agent, batches, noise))] + [
                (name, lambda p=peer: time_jax(p, batches, noise32)) for name, peer in peers.items()]
            for r in range(args.rounds):
                for name, run in sides if r % 2 == 0 else sides[::-1]:
                    seconds, cpu_seconds = run()
                    times[name].append(seconds)
                    cpu[name].append(cpu_seconds)
                floors.append(floor.floor_seconds(products, 3))
            floor_s, flops = min(f for f, _ in floors), floors[0][1]
            for name in peers:
                rows.append((kind, name, times["snnrl"], times[name], cpu["snnrl"], cpu[name], floor_s, flops))
            jax_share = max(c / w for name in peers for c, w in zip(cpu[name], times[name]))
            print(f"[{kind}] {args.rounds} rounds of {n} updates; JAX: CPU time / wall time at most "
                  f"{jax_share:.2f} (1.0: one core); the process may run on "
                  f"CPUs {sorted(os.sched_getaffinity(0))}; load average {os.getloadavg()[0]:.2f}",
                  flush=True)
            if encode_s:
                print(f"[{kind}] of each JAX update, {encode_s * 1e3:.3f} ms is the numpy encoding of s "
                      "and s' (snnrl's update does it too)")
    print(f"\nms per update, {args.rounds} interleaved rounds, min / median; one thread each")
    print(f"{'agent':>7} {'peer':>15} {'snnrl':>15} {'peer':>15} {'snnrl/peer':>10} {'CPU ms snnrl':>13} "
          f"{'peer':>6} {'ratio':>6} {'MFLOP':>7} {'floor ms':>9} {'snnrl/floor':>11} {'peer/floor':>10}")
    for kind, name, ours, theirs, ours_cpu, theirs_cpu, floor_s, flops in rows:
        a, b, fl = min(ours) * 1e3, min(theirs) * 1e3, floor_s * 1e3
        ca, cb = min(ours_cpu) * 1e3, min(theirs_cpu) * 1e3
        print(f"{kind:>7} {name:>15} {a:7.2f} {statistics.median(ours) * 1e3:7.2f} {b:7.2f} "
              f"{statistics.median(theirs) * 1e3:7.2f} {a / b:10.2f} {ca:13.2f} {cb:6.2f} {ca / cb:6.2f} "
              f"{flops / 1e6:7.1f} {fl:9.2f} {a / fl:11.2f} {b / fl:10.2f}")
    print("wall ms min / median, then the min of the CPU ms per update (the process's, so the time it "
          "waited for a core drops out) and their ratio; floor: the update's matrix products timed "
          "alone with numpy (benchmarks/floor.py), min of the rounds; snnrl/peer from the mins")
    if args.seeds > 1:
        print(f"\nseeds side by side: ms per update and seed, the peer alone and vmapped over {args.seeds} "
              f"seeds ({args.rounds} interleaved rounds, min), against snnrl's update alone above (snnrl "
              f"trains one seed per process; benchmarks/stacked.py estimates a stacked snnrl update)")
        print(f"{'agent':>7} {'snnrl':>7} {'peer alone':>11} {'vmapped':>8} {'vmapped/alone':>14} "
              f"{'snnrl/alone':>12} {'snnrl/vmapped':>14}")
        for kind in args.agents.split(","):
            ours = min(min(r[2]) for r in rows if r[0] == kind)
            with single_thread():
                alone, vmapped = stacked_parts(kind, args.seeds, args.updates, args.rounds)
            print(f"{kind:>7} {ours * 1e3:7.2f} {alone * 1e3:11.2f} {vmapped * 1e3:8.2f} {vmapped / alone:14.2f} "
                  f"{ours / alone:12.2f} {ours / vmapped:14.2f}", flush=True)
    print(f"S = {machine_speed():,.0f} at the end; load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()

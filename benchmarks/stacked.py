"""What training seeds side by side could save: per seed and update, the networks of K seeds
stacked on a leading axis against one seed alone, for both agents at the default sizes.

    python benchmarks/stacked.py [--seeds K] [--updates N] [--rounds N] [--no-jax]

snnrl trains one seed per process. A stacked update would run each layer as one batched
product for all K seeds and each elementwise pass as one call, so what it can save is what
an update spends per call, not per number. This script measures the three parts of an
update that stacking touches, one thread each, in interleaved rounds (min over rounds):

    update      DDPG.update at the default sizes, one seed (benchmarks/floor.py's timing)
    per call    the same update at tiny sizes (widths 4-4, batch 2): its Python, autograd
                and NumPy call overheads, which K stacked seeds would share
    products    the update's matrix products at their shapes (floor.py's list), alone and
                as K-slice batched products (np.matmul on a leading axis), per seed
    LIF passes  (hybrid) lif_forward and lif_backward on the spiking actor's layers, one
                seed and K stacked (their loops run over T, elementwise on any shape)

and estimates a stacked update per seed as update - per call (1 - 1/K) - (products alone -
products stacked / K) - (LIF alone - LIF stacked / K): Adam, the soft updates and the
other elementwise passes cost the same per number stacked or not. With jax installed (the
extra `bench`), the JAX peer of benchmarks/peer_jax.py is timed alone and `jax.vmap`ped
over K seeds (one compiled call for all), per seed: whether stacking pays on this CPU for
compiled code either.
"""

import argparse
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import floor  # noqa: E402  (the update's products and their timing)

from snnrl.blas import single_thread  # noqa: E402
from snnrl.experiments import Protocol  # noqa: E402
from snnrl.lif import SpikingActor, lif_backward, lif_forward  # noqa: E402


def tiny_protocol():
    """The default protocol at widths 4-4 and batch 2: an update that is nearly all overhead."""
    p = Protocol()
    return replace(p, actor_hidden=(4, 4),
                   ddpg=replace(p.ddpg, critic_hidden=(4, 4), batch_size=2, buffer_size=2000))


def product_seconds(products, stack, repeats, rng):
    """Seconds of the update's products, each at its shape, with `stack` slices (1: 2-D)."""
    total = 0.0
    for (m, k, n, layout), count in products.items():
        lead = (stack,) if stack > 1 else ()
        a = rng.standard_normal(lead + ((k, m) if layout == "x^T g" else (m, k))).astype(np.float32)
        b = rng.standard_normal(lead + ((n, k) if layout == "g W^T" else (k, n))).astype(np.float32)
        a = np.swapaxes(a, -1, -2) if layout == "x^T g" else a
        b = np.swapaxes(b, -1, -2) if layout == "g W^T" else b
        run = (lambda: np.multiply(a, b)) if k == 1 else (lambda: np.matmul(a, b))
        loops = max(1, int(2e6 / (stack * m * k * n + 1e4)))
        total += count * best_seconds(lambda: [run() for _ in range(loops)], repeats) / loops
    return total


def lif_passes(agent, stack, rng):
    """A function that runs two updates' LIF passes (policy_delay 2): the target actor's
    forward twice, the actor's forward and backward once, with `stack` seeds stacked."""
    actor, cfg = agent.actor, agent.config
    if cfg.policy_delay != 2:
        raise ValueError(f"lif_passes counts two updates of policy_delay 2, got {cfg.policy_delay}")
    widths = [layer.weight.shape[1] for layer in actor.layers]
    lead = (actor.timesteps,) + ((stack,) if stack > 1 else ()) + (cfg.batch_size,)
    currents = [rng.normal(0.5, 0.5, lead + (w,)).astype(np.float32) for w in widths]
    grads = [rng.normal(0.0, 0.01, lead + (w,)).astype(np.float32) for w in widths]

    def run():
        for _ in range(2):
            for current in currents:
                lif_forward(current)
        for current, g in zip(currents, grads):
            lif_backward(g, *lif_forward(current))
    return run


def best_seconds(run, repeats):
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


def snnrl_parts(kind, stack, updates, rounds):
    """{part: seconds per update and seed}, the min over interleaved rounds."""
    agent, rng = floor.filled_agent("reach", kind)
    tiny, tiny_rng = floor.filled_agent("reach", kind, protocol=tiny_protocol())
    products, part_rng = floor.update_products(agent), np.random.default_rng(1)
    spiking = isinstance(agent.actor, SpikingActor)
    lif = {k: lif_passes(agent, k, part_rng) for k in (1, stack)} if spiking else None
    parts = {name: [] for name in ("update", "per call", "products", "products stacked", "LIF", "LIF stacked")}
    for _ in range(rounds):
        parts["update"].append(floor.update_seconds(agent, rng, updates, 1))
        parts["per call"].append(floor.update_seconds(tiny, tiny_rng, updates, 1))
        parts["products"].append(product_seconds(products, 1, 3, part_rng))
        parts["products stacked"].append(product_seconds(products, stack, 3, part_rng) / stack)
        parts["LIF"].append(best_seconds(lif[1], 3) / 2 if spiking else 0.0)
        parts["LIF stacked"].append(best_seconds(lif[stack], 3) / 2 / stack if spiking else 0.0)
    return {name: min(values) for name, values in parts.items()}


def estimate(parts, stack):
    """A stacked update's seconds per seed from the parts (module docstring)."""
    return (parts["update"] - parts["per call"] * (1 - 1 / stack)
            - (parts["products"] - parts["products stacked"]) - (parts["LIF"] - parts["LIF stacked"]))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="K, the seeds stacked")
    parser.add_argument("--updates", type=int, default=60, help="updates per timing")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--no-jax", action="store_true", help="skip the JAX peer")
    args = parser.parse_args()
    if args.seeds < 2:
        parser.error("--seeds must be at least 2")
    use_jax = not args.no_jax
    if use_jax:
        try:
            import peer_jax  # (sets XLA's one-thread flags before jax is imported)
        except ImportError as err:
            parser.error(f"the JAX peer needs the extra bench (pip install -e \".[bench]\"): {err}; or --no-jax")
        if hasattr(os, "sched_setaffinity"):   # one CPU: XLA's pool then has one thread (peer_jax.py)
            os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    from snnrl.run.speed import measure
    print(f"machine speed {measure().speed:,.0f} (snnrl.run.speed); load average {os.getloadavg()[0]:.2f}; "
          f"K = {args.seeds}, {args.rounds} rounds of {args.updates} updates", flush=True)
    print(f"{'agent':>7} {'update':>8} {'per call':>9} {'products':>9} {'stacked':>8} {'LIF':>7} {'stacked':>8} "
          f"{'estimate':>9} {'ratio':>6} {'JAX':>7} {'vmapped':>8} {'ratio':>6} {'est./vmapped':>13}")
    with single_thread():
        for kind in ("hybrid", "ddpg"):
            parts = snnrl_parts(kind, args.seeds, args.updates, args.rounds)
            est = estimate(parts, args.seeds)
            ms = {k: v * 1e3 for k, v in parts.items()}
            line = (f"{kind:>7} {ms['update']:8.2f} {ms['per call']:9.2f} {ms['products']:9.2f} "
                    f"{ms['products stacked']:8.2f} {ms['LIF']:7.2f} {ms['LIF stacked']:8.2f} {est * 1e3:9.2f} "
                    f"{est / parts['update']:6.2f}")
            if use_jax:
                alone, vmapped = peer_jax.stacked_parts(kind, args.seeds, args.updates, args.rounds)
                line += f" {alone * 1e3:7.2f} {vmapped * 1e3:8.2f} {vmapped / alone:6.2f} {est / vmapped:13.2f}"
            print(line, flush=True)
    print(f"ms per update and seed, min of the rounds, one thread each; 'stacked': per seed of {args.seeds} "
          f"stacked; estimate: a stacked snnrl update per seed (module docstring), ratio against the "
          f"update alone; JAX: benchmarks/peer_jax.py's update alone and vmapped over {args.seeds} seeds "
          f"(per seed), ratio vmapped / alone; est./vmapped: snnrl's estimate against the vmapped peer")
    print(f"machine speed {measure().speed:,.0f} at the end; load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()

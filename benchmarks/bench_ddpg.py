"""Milliseconds per DDPG update for both agents, and training steps per second with the
environment, at the default sizes (design §5, §6): float32, batch 128.

    python benchmarks/bench_ddpg.py [--updates N] [--steps N]
"""

import argparse
import time

import numpy as np

from snnrl.blas import single_thread
from snnrl.experiments import Protocol, make_agent
from snnrl.tasks import make_env


def fill(agent, env, n, rng):
    obs, _ = env.reset()
    for _ in range(n):
        action = rng.uniform(-1, 1, env.act_dim).astype(np.float32)
        next_obs, reward, terminated, truncated, _ = env.step(action)
        agent.buffer.add(obs, action, reward, next_obs, terminated)
        obs = env.reset()[0] if terminated or truncated else next_obs


def time_updates(agent, n, rng):
    batches = [agent.buffer.sample(agent.config.batch_size, rng) for _ in range(n + 5)]
    for b in batches[:5]:
        agent.update(*b)
    start = time.perf_counter()
    for b in batches[5:]:
        agent.update(*b)
    return (time.perf_counter() - start) / n


def time_training(agent, env, steps):
    """Acting with noise, stepping the env, storing, updating: what train() does per step."""
    agent.steps = agent.config.warmup_steps  # past warm-up: every step updates
    obs, _ = env.reset()
    start = time.perf_counter()
    for _ in range(steps):
        action = agent.act(obs, explore=True)
        next_obs, reward, terminated, truncated, _ = env.step(action)
        agent.observe(obs, action, reward, next_obs, terminated, truncated)
        obs = env.reset()[0] if terminated or truncated else next_obs
    return steps / (time.perf_counter() - start)


@single_thread()   # as train() runs: one BLAS thread
def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=200)
    parser.add_argument("--steps", type=int, default=1000)
    args = parser.parse_args()
    protocol = Protocol()
    print(f"actor hidden {protocol.actor_hidden}, critic {protocol.ddpg.critic_hidden}, "
          f"batch {protocol.ddpg.batch_size}, twin critics {protocol.ddpg.twin_critics}, "
          f"policy delay {protocol.ddpg.policy_delay}")
    for task in ("reach", "end_to_end"):
        for kind in ("hybrid", "ddpg"):
            rng = np.random.default_rng(0)
            agent, env = make_agent(task, kind, protocol, rng), make_env(task, seed=0)
            fill(agent, env, 2000, rng)
            ms = time_updates(agent, args.updates, rng) * 1e3
            sps = time_training(agent, env, args.steps)
            print(f"{task:>10} {kind:>6}: update {ms:6.2f} ms, training {sps:6.0f} steps/s "
                  f"(env + act + store + update)")


if __name__ == "__main__":
    main()

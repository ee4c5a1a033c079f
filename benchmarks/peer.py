"""snnrl's classical DDPG agent beside Stable-Baselines3's TD3 (PyTorch), side by side on
one machine: ms per environment step of training, and success by snnrl's own evaluation.

    python benchmarks/peer.py [--steps N] [--chunk N] [--trials N] [--envs N] [--seed N]

Both train on snnrl/Reach-v0's training environments (TASKS["reach"].train in turn,
jittered, as snnrl.experiments.train does) for the same `--steps` environment steps,
in alternating chunks of `--chunk` steps (a shared machine's speed comes and goes: both
meet it alike)
(18,835: a full run's reach DDPG seed 0), one thread each (torch.set_num_threads(1), one
BLAS thread for numpy), with the same sizes and settings: actor and critic 256-256,
twin critics, batch 128, one gradient step per environment step after 1,000 random
ones, policy delay 2, target noise 0.2 clipped at 0.5, gamma 0.95, tau 0.01, actor lr
1e-4, critic lr 3e-4, replay 100,000, and snnrl's exploration noise (AR(1), std 0.3 ->
0.1). SB3 has no pre-activation penalty (snnrl's 0.2 mean square of the pre-tanh output,
a few elementwise ops). Then both are evaluated by snnrl.experiments.evaluate, SB3's
policy behind an adapter. Needs stable-baselines3 (pip install torch==2.13.0
stable-baselines3: the CPU wheel); without it, snnrl's side runs alone.
"""

import argparse
import time
import types

import numpy as np

from snnrl.blas import set_threads
from snnrl.placements import jitter
from snnrl.experiments import Protocol, evaluate, make_agent, summarise
from snnrl.tasks import TASKS, make_env

TASK = "reach"


class SnnrlTraining:
    """snnrl's DDPG agent on the training environments, `run(n)` steps at a time."""

    def __init__(self, seed):
        agent_rng, env_rng, self.jitter_rng = np.random.default_rng(seed).spawn(3)
        self.agent = make_agent(TASK, "ddpg", Protocol(), agent_rng)
        self.env = make_env(TASK, seed=int(env_rng.integers(2 ** 31)))
        self.episode = 0
        self.obs, _ = self.env.reset(options=jitter(TASKS[TASK].train[0], self.jitter_rng))

    def run(self, steps):
        agent, env, configs = self.agent, self.env, TASKS[TASK].train
        for _ in range(steps):
            action = agent.act(self.obs, explore=True)
            next_obs, reward, terminated, truncated, _ = env.step(action)
            agent.observe(self.obs, action, reward, next_obs, terminated, truncated)
            self.obs = next_obs
            if terminated or truncated:
                self.episode += 1
                self.obs, _ = env.reset(options=jitter(configs[self.episode % len(configs)], self.jitter_rng))


def sb3_model(seed):
    """SB3's TD3 with snnrl's settings, or None without SB3; `.learn(n, reset_num_timesteps=False)`
    trains n more steps."""
    try:
        import gymnasium
        import torch
        from stable_baselines3 import TD3
        from stable_baselines3.common.noise import ActionNoise
    except ImportError as err:
        print(f"Stable-Baselines3 not available ({err}): pip install torch==2.13.0 stable-baselines3")
        return None
    import snnrl.gym  # noqa: F401  (registers snnrl/Reach-v0)
    torch.set_num_threads(1)
    cfg = Protocol().ddpg

    class TrainingConfigs(gymnasium.Wrapper):
        """Resets cycle through the training environments, jittered, as train() does."""

        def __init__(self, env, rng):
            super().__init__(env)
            self.rng, self.episode = rng, 0

        def reset(self, *, seed=None, options=None):
            options = jitter(TASKS[TASK].train[self.episode % len(TASKS[TASK].train)], self.rng)
            self.episode += 1
            return self.env.reset(seed=seed, options=options)

    class SnnrlNoise(ActionNoise):
        """snnrl's exploration noise (DDPG.noise_std, DDPG._unit_noise): AR(1), decaying std."""

        def __init__(self, act_dim, rng):
            super().__init__()
            self.rng, self.state, self.steps = rng, np.zeros(act_dim), cfg.warmup_steps

        def reset(self):
            self.state[:] = 0.0

        def __call__(self):
            theta = cfg.noise_theta
            eps = self.rng.normal(0.0, 1.0, self.state.shape)
            self.state = (1 - theta) * self.state + np.sqrt(1 - (1 - theta) ** 2) * eps
            frac = min(1.0, self.steps / cfg.noise_decay_steps)
            self.steps += 1
            return (cfg.noise_start + frac * (cfg.noise_end - cfg.noise_start)) * self.state

    class TwoRates(TD3):
        """TD3 with snnrl's two learning rates (SB3 has one for both optimisers)."""

        def _update_learning_rate(self, optimizers):
            for optimizer, lr in zip(optimizers, (cfg.actor_lr, cfg.critic_lr)):
                for group in optimizer.param_groups:
                    group["lr"] = lr

    rng = np.random.default_rng(seed)
    env = TrainingConfigs(gymnasium.make("snnrl/Reach-v0"), rng)
    model = TwoRates("MlpPolicy", env, learning_rate=cfg.critic_lr, buffer_size=cfg.buffer_size,
                     learning_starts=cfg.warmup_steps, batch_size=cfg.batch_size, tau=cfg.tau,
                     gamma=cfg.gamma, train_freq=1, gradient_steps=1, policy_delay=cfg.policy_delay,
                     target_policy_noise=cfg.target_noise, target_noise_clip=cfg.target_noise_clip,
                     action_noise=SnnrlNoise(env.action_space.shape[0], rng), seed=seed,
                     policy_kwargs={"net_arch": {"pi": [256, 256], "qf": [256, 256]}}, device="cpu")
    return model


class SB3Actor:
    """SB3's deterministic policy as a snnrl actor: obs [B, 9] -> an object with .data [B, 2]."""

    def __init__(self, model):
        self.model = model

    def __call__(self, obs):
        import torch
        with torch.no_grad():
            actions = self.model.policy.actor(torch.as_tensor(np.asarray(obs, np.float32)))
        return types.SimpleNamespace(data=actions.numpy())


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=18_835, help="environment steps of training")
    parser.add_argument("--trials", type=int, default=50, help="evaluation trials per environment")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--chunk", type=int, default=1000, help="steps per turn")
    parser.add_argument("--envs", type=int, default=len(TASKS[TASK].evaluation), help="evaluation environments")
    args = parser.parse_args()
    set_threads(1)
    ours, model = SnnrlTraining(args.seed), sb3_model(args.seed)
    seconds = {"snnrl": 0.0, "sb3": 0.0}
    done, turn = 0, 0
    while done < args.steps:
        n = min(args.chunk, args.steps - done)
        sides = [("snnrl", ours.run), ("sb3", lambda k: model.learn(k, reset_num_timesteps=False))]
        for name, run in (sides if turn % 2 == 0 else sides[::-1]):
            if name == "sb3" and model is None:
                continue
            start = time.perf_counter()
            run(n)
            seconds[name] += time.perf_counter() - start
        done, turn = done + n, turn + 1
    print(f"snnrl DDPG: {seconds['snnrl'] / args.steps * 1e3:.2f} ms per environment step "
          f"({ours.agent.updates} updates in {seconds['snnrl']:.0f} s)")
    if model is not None:
        print(f"SB3 TD3:    {seconds['sb3'] / args.steps * 1e3:.2f} ms per environment step "
              f"({model.num_timesteps} steps in {seconds['sb3']:.0f} s)")
        print(f"ratio snnrl / SB3: {seconds['snnrl'] / seconds['sb3']:.2f}")
    for name, actor in (("snnrl DDPG", ours.agent.actor), ("SB3 TD3", model and SB3Actor(model))):
        if actor is not None:
            s = summarise(evaluate(TASK, actor, args.trials, args.seed, TASKS[TASK].evaluation[:args.envs]))
            print(f"{name}: success {s['success_mean']:.3f} ± {s['success_std']:.3f} "
                  f"(snnrl's evaluation, {args.trials} trials x {args.envs} environments)")


if __name__ == "__main__":
    main()

"""DDPG from demonstrations (Nair et al. 2018) for either actor, a learner like DDPG
(design §16): a demonstration buffer whose transitions join every critic batch, a
behaviour-cloning loss on them, kept only where the critic rates the demonstrated action
above the actor's (the Q-filter), the actor pretrained on them by that loss alone, and
the critics warmed up after it (Rajeswaran et al. 2018). Which demonstrations fill the
buffer is a task's business (snnrl.tasks.pick_place.DemoScheme).

Per update, N_R transitions from the replay buffer and N_D from the demonstration buffer
form one batch; the critics learn the TD error on all of it (snnrl.ddpg), and the actor

    L = -Q(s, mu(s))                                        over all N_R + N_D rows (Eq. 1)
      + preact_penalty mean(z^2) + spike_penalty mean(activity)   (snnrl.ddpg)
      + bc_weight / N_D sum_demo ||mu(s_i) - a_i||^2 1[Q(s_i, a_i) > Q(s_i, mu(s_i))]

The loss is composed of snnrl.autograd primitives, so it back-propagates through the
spiking actor's STBP op as through the deep actor. An action label a_i may differ from
the action the transition executed (a noisy demonstration labelled by the clean one,
DART: Laskey et al. 2017): the critic learns from what was done, the actor copies the label.
"""

import numpy as np

from snnrl.autograd import Tensor, no_grad
from snnrl.ddpg import DDPG, ReplayBuffer, _set_requires_grad, activity_cost


def bc_loss(actions, labels, keep):
    """1/N_D sum_i ||mu(s_i) - a_i||^2 keep_i (Nair et al. 2018, Eq. 4 with the Q-filter)."""
    diff = actions - Tensor(np.asarray(labels, actions.data.dtype))
    return ((diff * diff).sum(axis=1) * Tensor(np.asarray(keep, actions.data.dtype))).mean()


class DemoBuffer(ReplayBuffer):
    """A ReplayBuffer whose transitions also carry the demonstrator's action label."""

    def __init__(self, obs_dim, act_dim, capacity):
        super().__init__(obs_dim, act_dim, capacity)
        self.label = np.zeros((self.capacity, act_dim), np.float32)

    def add(self, obs, act, rew, next_obs, terminated, label=None):
        self.label[self.index] = act if label is None else label
        super().add(obs, act, rew, next_obs, terminated)

    def sample(self, batch_size, rng):
        idx = rng.integers(0, self.size, batch_size)
        return (self.obs[idx], self.act[idx], self.rew[idx], self.next_obs[idx],
                self.terminated[idx], self.label[idx])


class DemoDDPG(DDPG):
    """snnrl.ddpg.DDPG with a demonstration buffer and the Q-filtered BC loss (module
    docstring). demo_batch: N_D; bc_weight: the loss's weight (0: the demonstrations only
    feed the critic); q_filter: False clones every demonstrated action."""

    def __init__(self, actor, obs_dim, act_dim, config=None, rng=None, update_every=1,
                 demo_batch=32, bc_weight=1.0, q_filter=True, demo_capacity=50_000, critic_warmup=0):
        super().__init__(actor, obs_dim, act_dim, config, rng, update_every)
        self.demo = DemoBuffer(obs_dim, act_dim, demo_capacity)
        self.demo_batch, self.bc_weight, self.q_filter = int(demo_batch), float(bc_weight), bool(q_filter)
        self.critic_warmup = int(critic_warmup)
        self._demo_part = None           # (first demo row, labels) of the batch being updated
        self.bc_stats = {"kept": 0.0, "bc": 0.0}

    def add_demo(self, obs, act, rew, next_obs, terminated, label=None):
        self.demo.add(obs, act, rew, next_obs, terminated, label)

    def pretrain(self, steps, batch_size, lr):
        """`steps` of the BC loss alone on the demonstrations, every label kept, then the
        target actor set to the actor: learning starts near the demonstrator (Rajeswaran
        et al. 2018 pretrain so before their demonstration-augmented policy gradient)."""
        keep, actor_lr = np.ones(batch_size, np.float32), self.actor_opt.lr
        self.actor_opt.lr = lr
        for _ in range(int(steps)):
            obs, *_, labels = self.demo.sample(batch_size, self.rng)
            self.actor_opt.zero_grad()
            bc_loss(self.actor(obs), labels, keep).backward()
            self.actor_opt.step()
        self.actor_opt.lr = actor_lr
        target, source = self.soft_pairs[0]    # (target actor, actor): flat, laid out alike
        np.copyto(target, source)

    def update(self, obs, act, rew, next_obs, terminated):
        """One update on the replay batch joined by demo_batch demonstration transitions."""
        if len(self.demo) == 0 or self.demo_batch == 0:
            self._demo_part = None
            return super().update(obs, act, rew, next_obs, terminated)
        d_obs, d_act, d_rew, d_next, d_term, d_label = self.demo.sample(self.demo_batch, self.rng)
        self._demo_part = (len(obs), d_label)
        return super().update(np.concatenate([obs, d_obs]), np.concatenate([act, d_act]),
                              np.concatenate([rew, d_rew]), np.concatenate([next_obs, d_next]),
                              np.concatenate([terminated, d_term]))

    def _actor_step(self, obs):
        """L = -Q(s, mu(s)) + the pre-activation penalty + the Q-filtered BC loss; none in
        the first critic_warmup updates, while the critic learns what the actor does."""
        if self.critic_warmup and self.updates <= self.critic_warmup:
            return 0.0
        if self._demo_part is None or self.bc_weight == 0:
            return super()._actor_step(obs)
        cfg, (n, labels) = self.config, self._demo_part
        critic = self.critics[0]
        critic_params = critic.parameters()
        _set_requires_grad(critic_params, False)   # the critic is a constant here
        try:
            self.actor_opt.zero_grad()
            actions = self.actor(obs)
            loss = -critic(obs, actions).mean()                        # L = -Q (Eq. 1)
            z = getattr(self.actor, "preactivation", None)
            if cfg.preact_penalty > 0 and z is not None:
                loss = loss + cfg.preact_penalty * (z * z).mean()
            loss = activity_cost(loss, self.actor, cfg.spike_penalty)
            keep = np.ones(len(labels), np.float32)
            if self.q_filter:                                          # Nair et al.'s Q-filter
                with no_grad():
                    q_demo = critic(obs[n:], labels).data[:, 0]
                    q_actor = critic(obs[n:], actions.data[n:]).data[:, 0]
                keep = (q_demo > q_actor).astype(np.float32)
            bc = bc_loss(actions[n:], labels, keep)
            loss = loss + self.bc_weight * bc
            loss.backward()
            self.actor_opt.step()
            self.bc_stats = {"kept": float(keep.mean()), "bc": float(bc.data)}
        finally:
            _set_requires_grad(critic_params, True)
        return float(loss.data)

"""Exploration other than DDPG's noise on every action, for a task's training scheme to
choose (design §17): a learner that wraps a DDPG-like learner and changes only how it acts
when exploring; what it stores and how it learns stay the learner's.

    FingerNoise      the learner's own noise (its std schedule and stream), added to the
                     fingers' set-point only: the gantry moves as the policy says
    ParameterNoise   the actor's weights perturbed once per episode, the perturbation's
                     scale adapted so that its actions differ from the actor's by about
                     `target` (Plappert et al. 2018, adaptive parameter-space noise)

Before the learner's warm-up ends both act as it does (uniform random actions).
"""

import copy

import numpy as np

from snnrl.autograd import no_grad


class Exploring:
    """A learner (registry.Learner) that acts as `learner` does except when exploring past
    its warm-up; every other attribute is the learner's."""

    def __init__(self, learner):
        self.learner = learner

    def __getattr__(self, name):          # actor, steps, updates, takes_info, config, ...
        return getattr(self.__dict__["learner"], name)

    def warming_up(self):
        return self.learner.steps < self.learner.config.warmup_steps

    def observe(self, *args, **kwargs):
        return self.learner.observe(*args, **kwargs)


class FingerNoise(Exploring):
    """The learner's exploration noise on the action entries `dims` only (the fingers)."""

    def __init__(self, learner, dims):
        super().__init__(learner)
        self.mask = np.zeros(learner.act_dim, bool)
        self.mask[list(dims)] = True

    def act(self, obs, explore=False):
        if not explore or self.warming_up():
            return self.learner.act(obs, explore)
        action = self.learner.act(obs, explore=False)
        noise = self.learner.noise_std() * self.learner._unit_noise()   # its stream, its AR(1) state
        return np.clip(action + np.where(self.mask, noise, 0.0), -1, 1).astype(np.float32)


class ParameterNoise(Exploring):
    """Acts with a copy of the actor whose parameters are the actor's plus N(0, sigma^2),
    drawn at each episode's first exploring step. After each episode sigma is multiplied by
    `adapt` if the perturbed actions on that episode's observations were within `target`
    of the actor's (root mean square), else divided by it (Plappert et al. 2018, §3, who
adapt every 50 steps; here once an episode)."""

    def __init__(self, learner, rng, target=0.2, sigma=0.05, adapt=1.01):
        super().__init__(learner)
        for name, value in (("target", target), ("sigma", sigma)):
            if not (isinstance(value, (int, float)) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if not (isinstance(adapt, (int, float)) and adapt > 1):
            raise ValueError(f"adapt must be a number > 1, got {adapt!r}")
        self.rng, self.target, self.sigma, self.adapt = rng, float(target), float(sigma), float(adapt)
        self.perturbed, self.seen = None, []     # the episode's perturbed actor, its observations
        self.sigmas, self.distances = [], []     # per episode: the scale used, the distance measured

    def act(self, obs, explore=False):
        if not explore or self.warming_up():
            return self.learner.act(obs, explore)
        if self.perturbed is None:
            self.perturbed = self._perturb()
        self.seen.append(np.asarray(obs, np.float32))
        with no_grad():
            action = self.perturbed(np.asarray(obs, np.float32)[None]).data[0]
        return np.clip(action, -1, 1).astype(np.float32)

    def _perturb(self):
        actor = copy.deepcopy(self.learner.actor)
        if isinstance(getattr(actor, "rng", None), np.random.Generator):   # an encoder's stream of its own
            actor.rng = np.random.default_rng(self.rng.integers(2 ** 63))
        for p in actor.parameters():
            p.data += (self.sigma * self.rng.standard_normal(p.data.shape)).astype(p.data.dtype)
        return actor

    def observe(self, obs, action, reward, next_obs, terminated, truncated=False, **kwargs):
        losses = self.learner.observe(obs, action, reward, next_obs, terminated, truncated, **kwargs)
        if (terminated or truncated) and self.perturbed is not None:
            self._adapt()
        return losses

    def _adapt(self):
        """sigma up if the episode's perturbed actions stayed within target, else down."""
        states = np.stack(self.seen)
        with no_grad():
            own, perturbed = self.learner.actor(states).data, self.perturbed(states).data
        distance = float(np.sqrt(np.mean((own - perturbed) ** 2)))
        self.sigmas.append(self.sigma)
        self.distances.append(distance)
        self.sigma = self.sigma * self.adapt if distance <= self.target else self.sigma / self.adapt
        self.perturbed, self.seen = None, []

"""Exploration other than DDPG's noise on every action, for a task's training scheme to
choose (design §17): a learner that wraps a DDPG-like learner and changes only how it acts
when exploring; what it stores and how it learns stay the learner's.

    FingerNoise      the learner's own noise (its std schedule and stream), added to the
                     fingers' set-point only: the gantry moves as the policy says
    ParameterNoise   the actor's weights perturbed once per episode, the perturbation's
                     scale adapted so that its actions differ from the actor's by about
                     `target` (Plappert et al. 2018, adaptive parameter-space noise)
    EntropyNoise     the learner's noise scaled per state by a small network sigma(s),
                     trained with soft actor-critic's entropy-regularised objective at the
                     learner's mean noise level (Haarnoja et al. 2018; design §17 item 7)

Before the learner's warm-up ends each acts as it does (uniform random actions).
"""

import copy
import math

import numpy as np

from snnrl.autograd import Tensor, no_grad
from snnrl.ddpg import actor_loss
from snnrl.nets import MLP
from snnrl.optim import Adam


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


class EntropyNoise(Exploring):
    """Acts with the actor's action plus sigma(s) times the learner's unit noise (its
    stream and AR(1) state), where log sigma(s) is a ReLU network's tanh output mapped onto
    [log sigma_min, log sigma_max]. After each of the learner's updates, one step of
    soft actor-critic's actor objective restricted to the noise (Haarnoja et al. 2018, Eq. 7,
    with a = mu(s) + sigma(s) eps reparameterised and mu(s) held): L = -mean Q_1(s, a)
    - alpha mean sum_j log sigma_j(s), on a batch of its own from the learner's replay. The
    temperature alpha follows SAC's automatic tuning (Haarnoja et al. 2018b, §5) towards a
    mean log sigma of log noise_std(): the learner's amount of exploration, placed by the
    critic where noise costs least (design §17 item 7)."""

    def __init__(self, learner, rng, hidden=(64, 64), sigma_range=(0.01, 1.0), lr=3e-4, alpha_lr=3e-3):
        super().__init__(learner)
        low, high = sigma_range
        if not (0 < low < high):
            raise ValueError(f"sigma_range must be (low, high) with 0 < low < high, got {sigma_range!r}")
        self.rng, self.log_low, self.log_high = rng, math.log(low), math.log(high)
        self.net = MLP((learner.obs_dim, *hidden, learner.act_dim), "relu", "tanh", rng=rng)
        self.opt, self.log_alpha, self.alpha_lr = Adam(self.net.parameters(), lr=lr), 0.0, float(alpha_lr)
        self.mean_log_sigmas, self.alphas = [], []     # after each step: the batch's mean log sigma, alpha

    def log_sigma(self, obs):
        """log sigma(s) for a batch of observations, a Tensor in [log_low, log_high]."""
        y = self.net(obs)
        return (y + 1.0) * (0.5 * (self.log_high - self.log_low)) + self.log_low

    def act(self, obs, explore=False):
        if not explore or self.warming_up():
            return self.learner.act(obs, explore)
        action = self.learner.act(obs, explore=False)
        with no_grad():
            sigma = np.exp(self.log_sigma(np.asarray(obs, np.float32)[None]).data[0])
        return np.clip(action + sigma * self.learner._unit_noise(), -1, 1).astype(np.float32)

    def observe(self, *args, **kwargs):
        losses = self.learner.observe(*args, **kwargs)
        if losses:                      # the learner updated: the noise takes its step too
            self._step()
        return losses

    def _step(self):
        learner = self.learner
        obs = learner.buffer.sample(learner.config.batch_size, self.rng)[0]
        with no_grad():
            mu = learner.actor(obs).data
        eps = self.rng.standard_normal(mu.shape).astype(np.float32)
        self.opt.zero_grad()
        log_sigma = self.log_sigma(obs)
        sigma = log_sigma.exp()
        raw = mu + sigma.data * eps
        inside = (np.abs(raw) < 1.0).astype(np.float32)       # a clipped entry gets no gradient
        action = sigma * Tensor(eps * inside) + Tensor((np.clip(raw, -1, 1) - sigma.data * eps * inside))
        alpha = math.exp(self.log_alpha)
        mean_log = log_sigma.sum(axis=1).mean()
        loss = actor_loss(learner.critics[0], obs, action) - mean_log * alpha
        loss.backward()
        self.opt.step()
        target = learner.act_dim * math.log(learner.noise_std())
        self.log_alpha += self.alpha_lr * (target - float(mean_log.data))   # alpha up while sigma is below
        self.mean_log_sigmas.append(float(mean_log.data) / learner.act_dim)
        self.alphas.append(alpha)

"""DDPG (Lillicrap et al. 2015) for either actor: the hybrid agent (spiking actor, deep
critic; Tang et al. 2020, the paper §3) and classical DDPG (deep actor, deep critic).

Only the actor differs; the critic, the replay buffer, the targets and the losses are
the same. The actor minimises L = -Q(s, mu(s)) (Eq. 1); the critic minimises the
squared TD error (§3). Four documented options, TD3's stabilisers (Fujimoto et al.
2018) and a pre-activation penalty, are on by default for both agents, because plain
DDPG with the deep actor did not learn reach within the paper's budget (design §6;
docs/tuning.md#td3-stabilisers); `DDPGConfig.plain()` switches them off.
"""

import copy
from dataclasses import asdict, dataclass

import numpy as np

from snnrl.autograd import Tensor, no_grad, op
from snnrl.nets import MLP, relu_mlp_backward, relu_mlp_forward
from snnrl.optim import Adam, flatten
from snnrl.validate import at_least, check_fields, fraction, positive_int, whole, widths

# The four options that make TD3 of DDPG, switched off (`DDPGConfig.plain()`).
LATER_OPTIONS = {"spike_penalty": 0.0}   # DDPGConfig fields added later, with their "off" value
PLAIN = dict(twin_critics=False, target_noise=0.0, policy_delay=1, preact_penalty=0.0)


@dataclass
class DDPGConfig:
    """Hyperparameters. (*) marks a default that departs from Tang et al. 2020 / the paper;
    docs/tuning.md holds the measurements behind each choice."""

    gamma: float = 0.95
    """discount factor (*) Tang et al.: 0.99; reach succeeds in ~25 steps (docs/tuning.md#discount)"""
    tau: float = 0.01
    """soft target update rate (Tang et al.: 0.01; docs/tuning.md#target-update-rate)"""
    actor_lr: float = 1e-4
    """Adam step size of the actor (*) Tang et al.: 1e-5, too slow for 20k steps
    (docs/tuning.md#actor-learning-rate)"""
    critic_lr: float = 3e-4
    """Adam step size of the critic (*) Tang et al.: 1e-4"""
    batch_size: int = 128
    """transitions per update (*) Tang et al.: 256 (design §5: sizes for 2 cores)"""
    buffer_size: int = 100_000
    """replay capacity in transitions (Tang et al.: 1e5)"""
    critic_hidden: tuple = (256, 256)
    """critic MLP widths, ReLU (*) Tang et al.: 512-512-512 (design §5)"""
    warmup_steps: int = 1000
    """uniformly random actions before the first update"""
    noise_start: float = 0.3
    """std of the exploration noise at step 0 (*) Tang et al.: Gaussian, decayed
    (docs/tuning.md#exploration-noise)"""
    noise_end: float = 0.1
    """... decayed linearly to this std at `noise_decay_steps`"""
    noise_decay_steps: int = 20_000
    """length of that decay, in environment steps"""
    noise_theta: float = 0.15
    """0: independent noise per step; in (0, 1]: AR(1) noise x <- (1 - theta) x +
    sqrt(1 - (1 - theta)^2) N(0, 1), Lillicrap et al.'s Ornstein-Uhlenbeck process
    discretised, reset each episode, times the std (*) Tang et al.: independent
    (docs/tuning.md#exploration-noise)"""
    twin_critics: bool = True
    """two critics, the target is the smaller estimate (TD3) (*)"""
    target_noise: float = 0.2
    """std of the clipped noise on the target action (TD3 smoothing); 0 = off (*)"""
    target_noise_clip: float = 0.5
    """the clip of that noise"""
    policy_delay: int = 2
    """actor and targets update every this many critic updates (TD3) (*)"""
    preact_penalty: float = 0.2
    """weight of mean(z^2) on the actor's pre-activation z (DDPG._actor_step), which keeps
    a tanh or the output neurons out of saturation (*)"""
    spike_penalty: float = 0.0
    """weight of the actor's mean `activity` in its loss (a spiking actor's synaptic
    operations over their dense count, lif.stbp): a rate regulariser (design §9); 0 = off"""

    def __post_init__(self):
        check_fields(self, {
            "gamma": (fraction, "in (0, 1]"), "tau": (fraction, "in (0, 1]"),
            "noise_theta": (lambda v: at_least(0)(v) and v <= 1, "in [0, 1]"),
            **{name: (at_least(0), "a number >= 0") for name in (   # a zero lr freezes a net
                "actor_lr", "critic_lr", "noise_start", "noise_end", "target_noise",
                "target_noise_clip", "preact_penalty", "spike_penalty")},
            **{name: (positive_int, "a positive integer") for name in ("batch_size", "buffer_size",
                                                                          "policy_delay")},
            **{name: (whole, "an integer >= 0") for name in ("warmup_steps", "noise_decay_steps")},
            "twin_critics": (lambda v: isinstance(v, bool), "True or False"),
            "critic_hidden": (widths, "a non-empty sequence of positive integers"),
        })
        check_fields(self, {"buffer_size": (lambda v: v >= self.batch_size,
                                            f"at least batch_size ({self.batch_size})")})

    @classmethod
    def plain(cls, **overrides):
        """Lillicrap et al.'s DDPG: one critic, no target smoothing, no delay, no penalty."""
        return cls(**{**PLAIN, **overrides})

    def to_dict(self):
        """The settings as a checkpoint records them; an option added later is recorded
        only when it is on (LATER_OPTIONS), so the checkpoints made before it stay valid."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()
                if not (k in LATER_OPTIONS and v == LATER_OPTIONS[k])}


class ReplayBuffer:
    """A preallocated float32 ring of transitions (Spinning Up's layout)."""

    def __init__(self, obs_dim, act_dim, capacity):
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.act = np.zeros((capacity, act_dim), np.float32)
        self.rew = np.zeros(capacity, np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.terminated = np.zeros(capacity, np.float32)
        self.capacity, self.index, self.size = int(capacity), 0, 0

    def add(self, obs, act, rew, next_obs, terminated):
        i = self.index
        self.obs[i], self.act[i], self.rew[i] = obs, act, rew
        self.next_obs[i], self.terminated[i] = next_obs, terminated
        self.index = (i + 1) % self.capacity   # overwrite the oldest once full
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size, rng):
        idx = rng.integers(0, self.size, batch_size)
        return self.obs[idx], self.act[idx], self.rew[idx], self.next_obs[idx], self.terminated[idx]

    def __len__(self):
        return self.size


# ---- the losses (§3, Eq. 1), composed from autograd primitives: the reference ----------

def td_loss_composed(critic, obs, act, target):
    """The critic's squared TD error ((Q(s, a) - y)^2).mean() for the Tensor y [B, 1]."""
    return ((critic(obs, act) - target) ** 2).mean()


def actor_loss_composed(critic, obs, action, z=None, penalty=0.0):
    """L = -Q(s, a).mean() (Eq. 1) for the actor's action Tensor a, plus penalty * mean(z^2)
    on its pre-activation z. Differentiates the critic's parameters too (unless their
    requires_grad is off, as DDPG's composed step had it)."""
    loss = -critic(obs, action).mean()
    if penalty > 0 and z is not None:
        loss = loss + penalty * (z * z).mean()
    return loss


def activity_cost(loss, actor, weight):
    """loss + weight * mean(actor.activity), the rate regulariser of design §9 (Sorbaro et
    al. 2020): unchanged if the weight is 0 or the actor reports no activity."""
    activity = getattr(actor, "activity", None)
    if weight > 0 and activity is not None:
        loss = loss + activity.mean() * weight
    return loss


# ---- the same, fused for speed ----------------------------------------------------------
# One op of the graph each, on a critic MLP (ReLU, so nets.relu_mlp's forward and backward),
# instead of a node per step above (concat, the MLP, sub, power, sum, mul, neg, add, ...):
# each line does what the composed node does, on the same operands in the same order, so
# the tests find the same bits.

def td_loss(critic, obs, act, target):
    """Fused op: td_loss_composed(); its parents are the critic's parameters. (A critic
    other than a ReLU MLP: the composed loss.)"""
    if not getattr(critic, "fused", False):
        return td_loss_composed(critic, obs, act, target)
    params = critic.parameters()
    hidden, q = relu_mlp_forward(np.concatenate([obs, act], axis=-1), params)
    d = q - target.data                                  # Q(s, a) - y
    inv_count = np.asarray(1.0 / d.size, d.dtype)        # mean() = sum() * (1 / count)
    loss = np.asarray((d ** 2.0).sum()) * inv_count

    def vjp(g):
        g_sum = np.broadcast_to(g * inv_count, d.shape)  # d mean / d (Q - y)^2
        g_q = g_sum * 2.0 * d ** 1.0                     # d (Q - y)^2 / dQ = 2 (Q - y), power's form
        return relu_mlp_backward(g_q, hidden, params, [p.requires_grad for p in params], False)[1]
    return op(loss, params, vjp)


def actor_loss(critic, obs, action, z=None, penalty=0.0):
    """Fused op: actor_loss_composed() with the critic a constant; its parents are the
    action and, with the penalty, z. Added in the composed graph's order: the penalty's
    gradient reaches z before the action's (through z's own op, e.g. tanh) is added to it."""
    if not getattr(critic, "fused", False):
        return actor_loss_composed(critic, obs, action, z, penalty)
    params = critic.parameters()
    hidden, q = relu_mlp_forward(np.concatenate([obs, action.data], axis=-1), params)
    inv_q = np.asarray(1.0 / q.size, q.dtype)
    loss = -(np.asarray(q.sum()) * inv_q)                 # -Q(s, a).mean()
    penalised = penalty > 0 and z is not None
    if penalised:
        weight, inv_z = np.asarray(penalty, z.dtype), np.asarray(1.0 / z.data.size, z.dtype)
        loss = loss + weight * (np.asarray((z.data * z.data).sum()) * inv_z)

    def vjp(g):
        g_q = np.broadcast_to(-g * inv_q, q.shape)           # d (-mean Q) / dQ
        dx = relu_mlp_backward(g_q, hidden, params, [False] * len(params), True)[0]
        g_action = dx[:, obs.shape[-1]:]                     # concat's split: the action's columns
        if not penalised:
            return (g_action,)
        g_zz = np.broadcast_to(g * weight * inv_z, z.shape)  # d penalty / d (z z)
        return g_action, g_zz * z.data + g_zz * z.data       # z z: one term per factor
    return op(loss, (action, z) if penalised else (action,), vjp)


def soft_update(target, source, tau, scratch=None):
    """theta' <- tau theta + (1 - tau) theta' (Lillicrap et al. 2015, Algorithm 1), in place,
    on two networks' flat parameter buffers of the same layout (optim.flatten); `scratch`,
    an array like them, holds tau theta (else a temporary is allocated)."""
    target *= 1.0 - tau
    target += np.multiply(source, tau, out=scratch)


def _set_requires_grad(params, flag):
    """Switch the gradient of `params` on or off (a composed actor loss holds the critic
    constant this way; subclasses that compose their own loss use it too)."""
    for p in params:
        p.requires_grad = flag


class DDPG:
    """The agent. `actor`: anything with __call__(obs) -> Tensor in [-1, 1], parameters(),
    state_dict(), load_state_dict() and an optional `preactivation` Tensor of the last call.
    `update_every`: environment steps per gradient update (the Protocol sets it per task)."""

    def __init__(self, actor, obs_dim, act_dim, config=None, rng=None, update_every=1):
        self.config = config or DDPGConfig()
        self.rng = np.random.default_rng() if rng is None else rng
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        if not positive_int(update_every):
            raise ValueError(f"update_every must be a positive integer, got {update_every!r}")
        self.update_every = update_every
        cfg = self.config
        self.actor = actor
        sizes = (self.obs_dim + self.act_dim,) + tuple(cfg.critic_hidden) + (1,)
        self.critics = [MLP(sizes, "relu", rng=self.rng) for _ in range(2 if cfg.twin_critics else 1)]
        self.target_actor = copy.deepcopy(actor)
        self.target_critics = copy.deepcopy(self.critics)
        self.actor_opt = Adam(actor.parameters(), lr=cfg.actor_lr)
        self.critic_opts = [Adam(c.parameters(), lr=cfg.critic_lr) for c in self.critics]
        # (target, source) flat buffers, laid out alike: a soft update is one pass each
        self.soft_pairs = [(flatten(self.target_actor.parameters()), self.actor_opt.flat)] + [
            (flatten(t.parameters()), opt.flat) for t, opt in zip(self.target_critics, self.critic_opts)]
        self.soft_scratch = [np.empty_like(source) for _, source in self.soft_pairs]
        self.buffer = ReplayBuffer(obs_dim, act_dim, cfg.buffer_size)
        self.steps, self.updates = 0, 0
        self.noise_state = np.zeros(self.act_dim)   # the AR(1) noise of this episode

    # ---- acting ------------------------------------------------------------------
    def noise_std(self):
        """Exploration std: linear from noise_start to noise_end over noise_decay_steps."""
        cfg = self.config
        frac = min(1.0, self.steps / max(1, cfg.noise_decay_steps))
        return cfg.noise_start + frac * (cfg.noise_end - cfg.noise_start)

    def act(self, obs, explore=False):
        """One action for one observation; `explore` adds noise of std noise_std(), either
        independent per step (TD3, Spinning Up) or correlated in time (noise_theta > 0, as
        Lillicrap's OU). Evaluation is noise-free."""
        obs = np.asarray(obs, np.float32)
        if obs.shape != (self.obs_dim,):
            raise ValueError(f"obs must have shape ({self.obs_dim},), got {obs.shape}")
        if explore and self.steps < self.config.warmup_steps:
            return self.rng.uniform(-1, 1, self.act_dim).astype(np.float32)
        with no_grad():
            action = self.actor(obs[None]).data[0]
        if explore:
            action = action + self.noise_std() * self._unit_noise()
        return np.clip(action, -1, 1).astype(np.float32)

    def _unit_noise(self):
        """Unit-variance exploration noise: independent per step, or AR(1) if noise_theta > 0."""
        eps = self.rng.normal(0.0, 1.0, self.act_dim)
        theta = self.config.noise_theta
        if theta <= 0:
            return eps
        self.noise_state = (1.0 - theta) * self.noise_state + np.sqrt(1.0 - (1.0 - theta) ** 2) * eps
        return self.noise_state

    # ---- learning ----------------------------------------------------------------
    def observe(self, obs, act, rew, next_obs, terminated, truncated=False):
        """Store a transition; after warm-up, update every `update_every` steps. Returns losses.
        `truncated` marks a time-limit end (no terminal state, but the episode is over)."""
        self.buffer.add(obs, act, rew, next_obs, terminated)
        self.steps += 1
        if terminated or truncated:
            self.noise_state[:] = 0.0   # correlated noise starts afresh each episode
        cfg = self.config
        if self.steps < cfg.warmup_steps or len(self.buffer) < cfg.batch_size or self.steps % self.update_every:
            return {}
        return self.update(*self.buffer.sample(cfg.batch_size, self.rng))

    def update(self, obs, act, rew, next_obs, terminated):
        """One critic step (and, every policy_delay, one actor step and target update)."""
        cfg = self.config
        with no_grad():
            next_act = self.target_actor(next_obs).data
            if cfg.target_noise > 0:   # TD3 target policy smoothing
                eps = self.rng.normal(0.0, cfg.target_noise, next_act.shape)
                next_act = np.clip(next_act + np.clip(eps, -cfg.target_noise_clip, cfg.target_noise_clip), -1, 1)
            next_act = next_act.astype(np.float32)
            # TD3: the smaller of the twin target critics (one critic: its estimate)
            next_q = np.min([c(next_obs, next_act).data[:, 0] for c in self.target_critics], axis=0)
        # y = r + gamma (1 - terminated) Q'(s', mu'(s')): bootstrap unless the episode really
        # ended; a time-limit truncation is stored as terminated = 0 and does bootstrap.
        y = rew + cfg.gamma * (1.0 - terminated) * next_q
        target = Tensor(y[:, None].astype(np.float32))
        losses = {}
        for k, (critic, opt) in enumerate(zip(self.critics, self.critic_opts)):
            opt.zero_grad()
            loss = td_loss(critic, obs, act, target)    # squared TD error (§3)
            loss.backward()
            opt.step()
            losses[f"critic{k}"] = float(loss.data)
        self.updates += 1
        if self.updates % cfg.policy_delay == 0:
            losses["actor"] = self._actor_step(obs)
            for (target, source), scratch in zip(self.soft_pairs, self.soft_scratch):
                soft_update(target, source, cfg.tau, scratch)
        return losses

    def _actor_step(self, obs):
        """L = -Q(s, mu(s)) (Eq. 1), plus preact_penalty * mean(z^2) on the actor's
        pre-activation z: the pre-tanh output of a deep actor or of a population readout;
        for rate decoding, the output neurons' mean voltage minus V_th (lif.SpikingActor);
        plus spike_penalty * mean(activity) if the actor reports an activity (design §9).
        The critic is a constant here (actor_loss() fused; composed, its gradient is off)."""
        critic_params = self.critics[0].parameters()
        _set_requires_grad(critic_params, False)
        try:
            self.actor_opt.zero_grad()
            action = self.actor(obs)
            z = getattr(self.actor, "preactivation", None)
            loss = actor_loss(self.critics[0], obs, action, z, self.config.preact_penalty)
            loss = activity_cost(loss, self.actor, self.config.spike_penalty)
            loss.backward()
            self.actor_opt.step()
        finally:
            _set_requires_grad(critic_params, True)
        return float(loss.data)

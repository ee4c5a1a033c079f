"""DDPG (Lillicrap et al. 2015) for either actor: the hybrid agent (spiking actor, deep
critic; Tang et al. 2020, the paper §3) and classical DDPG (deep actor, deep critic).

Only the actor differs; the critic, the replay buffer, the targets and the losses are
the same. The actor minimises L = -Q(s, mu(s)) (Eq. 1); the critic minimises the
squared TD error (§3). Four documented options, TD3's stabilisers (Fujimoto et al.
2018) and a pre-activation penalty, are on by default because plain DDPG with the deep
actor did not learn reach within the paper's budget (SPEC §6). They were chosen with white
exploration noise: then, on reach's tuning seeds 3-8 and validation configurations, the
spiking actor scored 0.71 plain against 0.92, and `reproduce.py --ablations` (seeds 0-2)
gave the deep actor 0.64 plain against 0.83. With the correlated noise of DDPGConfig the
spiking actor on tuning seeds 3-8 scores 0.99 0.83 0.99 1.00 0.94 0.00 plain (mean 0.79,
one training collapsing) against 0.98, while the ablation on seeds 0-2 favours plain (hybrid
0.94 against 0.88, DDPG 0.66 against 0.64); they stay on for both agents.
`DDPGConfig.plain()` switches them off.
"""

import copy
import json
import math
import numbers
import os
from collections import deque
from dataclasses import asdict, dataclass, fields

import numpy as np

from snnrl.autograd import Tensor, no_grad
from snnrl.nets import MLP
from snnrl.optim import Adam


def _is_int(value):
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


# The four options that make TD3 of DDPG, switched off (`DDPGConfig.plain()`).
PLAIN = dict(twin_critics=False, target_noise=0.0, policy_delay=1, preact_penalty=0.0)


@dataclass
class DDPGConfig:
    """Hyperparameters. Departures from Tang et al. 2020 / the paper are marked (*).

    gamma:            discount factor (*: Tang et al. 0.99; a horizon of ~20 steps, and
                      reach succeeds in ~25). Measured on reach, hybrid, evaluation
                      success on tuning seeds 3-5 (the report uses 0-2): 0.99 -> 0.00,
                      0.27 (seeds 3, 4); 0.95 -> 0.94, 0.70, 0.86 (with the white
                      exploration noise of that time). (The reach shaping's own gamma,
                      tasks.RewardConfig.gamma, stays 0.99.)
    tau:              soft target update rate (Tang et al. 0.01). Measured on reach, hybrid,
                      tuning seeds 3-14, validation / low start as in tasks.RewardConfig's
                      table, with configs.LOW_STARTS: TD3's 0.005 (the former default) 0.99 /
                      0.94 (low start per seed 0.65 to 1.00), 0.01 0.99 / 0.97 (0.86 to 1.00).
                      In the default run (seeds 0-2, evaluation environments), reach: hybrid
                      0.951 with 0.005, 0.919 with 0.01 (seeds 1.00 1.00 0.85 / 1.00 0.76
                      1.00); DDPG 0.633 and 0.819. Within the spread over seeds both ways.
                      The other measurements here were made with 0.005.
    actor_lr:         Adam step size of the actor (*: Tang et al. 1e-5, too slow for 20k steps;
                      3e-4 on reach's tuning seeds 3, 4: 0.87 / 0.29 against 0.97 / 0.88,
                      measured with tau 0.005 and ties to the later check, then stopped).
                      Tried, not adopted: decaying it linearly to 1e-5 over the second half
                      of reach's training (validation / low start, best check and final
                      weights): seeds 3-8 0.97 / 0.93 and 0.86 / 0.56 constant against
                      0.99 / 0.96 and 0.93 / 0.78 decayed, but seeds 9-13 0.94 / 0.69 and
                      0.92 / 0.64 against 0.93 / 0.68 and 0.87 / 0.63.
    critic_lr:        Adam step size of the critic (*: Tang et al. 1e-4).
    batch_size:       transitions per update (*: Tang et al. 256; SPEC §5 sizes for 2 cores).
    buffer_size:      replay capacity in transitions (Tang et al.: 1e5).
    critic_hidden:    critic MLP widths, ReLU (*: Tang et al. 512-512-512).
    warmup_steps:     uniformly random actions before the first update.
    noise_start:      std of the exploration noise added to actions at step 0 (*; see below).
    noise_end:        ... decayed linearly to this value at `noise_decay_steps` (*).
    noise_decay_steps: length of that linear decay, in environment steps.
    noise_theta:      0 = independent Gaussian noise per step; in (0, 1], noise correlated in
                      time, an AR(1) (Lillicrap et al.'s Ornstein-Uhlenbeck process, discretised;
                      their theta is 0.15) x <- (1 - theta) x + sqrt(1 - (1 - theta)^2) N(0, 1),
                      reset each episode, times the std above (so the std means the same) (*:
                      Tang et al. Gaussian; see below).
    twin_critics:     two critics, the target is the smaller estimate (TD3) (*).
    target_noise:     std of clipped noise on the target action (TD3 smoothing); 0 = off (*).
    target_noise_clip: the clip of that noise.
    policy_delay:     actor and targets update every this many critic updates (TD3) (*).
    preact_penalty:   weight of mean(z^2) on the actor's pre-tanh z (keeps tanh unsaturated) (*).
    update_every:     environment steps between gradient updates (1: every step).
    reward_scale:     rewards are multiplied by this before learning (Q in smaller units).
    n_step:           transitions carry n-step returns sum_k gamma^k r_{t+k} and bootstrap
                      from s_{t+n} with gamma^n (Sutton & Barto §7.1; 1 = Lillicrap et al.).

    Exploration, correlated noise starting at std 0.3. White noise of std 0.5 moves the
    gripper about 12 mm per step whatever the policy does, more than the half-width of reach's
    corridor (10 mm): a noisy policy seldom holds the corridor while it descends, finds few
    goals, and in some trainings learns to hover and time out until the end ("collapse").
    Correlated noise is a slowly drifting bias that the closed-loop policy corrects, so it
    still explores far without knocking the gripper out of the corridor at every step.
    Measured on reach, best check, success on 30 validation configurations (apart from the
    evaluation ones, 5 trials each), tuning seeds 3-8 (the report uses 0-2):
        hybrid, white 0.5 (the former default)  0.66 1.00 1.00 1.00 1.00 0.87  mean 0.92
        hybrid, white 0.3                       0.85 0.87 1.00 0.83 0.98 0.85  mean 0.90
        hybrid, theta 0.15, 0.5                 0.90 0.91 1.00 0.58 1.00 0.52  mean 0.82
        hybrid, theta 0.15, 0.3 (default)       0.97 0.97 0.96 0.99 0.99 0.99  mean 0.98
        DDPG, white 0.5                         0.90 0.00 0.97 0.78 0.36 0.52  mean 0.59
        DDPG, theta 0.15, 0.3 (default)         0.90 0.93 0.88 1.00 1.00 1.00  mean 0.95
    and hybrid on seeds 9-14: white 0.5 -> 0.99 0.85 0.69 0.81 1.00 0.65 (mean 0.83);
    the default -> 0.93 1.00 0.93 0.99 1.00 0.93 (mean 0.97). Trainings whose final
    weights score below 0.5 (collapsed): 7 of 18 with white 0.5, none of 18 with the default.
    Its neighbours, hybrid, seeds 3-5 (the default: 0.97 0.97 0.96): theta 0.05 -> 0.86 0.97
    1.00; std 0.2 -> 0.82 0.87 0.70. In the default run (seeds 0-2, evaluation environments)
    no hybrid training collapses (with white 0.5 seed 1 did: `--ablations`, hybrid-white);
    DDPG's seed 2 does.
    """

    gamma: float = 0.95
    tau: float = 0.01
    actor_lr: float = 1e-4
    critic_lr: float = 3e-4
    batch_size: int = 128
    buffer_size: int = 100_000
    critic_hidden: tuple = (256, 256)
    warmup_steps: int = 1000
    noise_start: float = 0.3
    noise_end: float = 0.1
    noise_decay_steps: int = 20_000
    noise_theta: float = 0.15
    twin_critics: bool = True
    target_noise: float = 0.2
    target_noise_clip: float = 0.5
    policy_delay: int = 2
    preact_penalty: float = 0.2
    update_every: int = 1
    reward_scale: float = 1.0
    n_step: int = 1

    def __post_init__(self):
        """Refuse settings that would train silently wrong (a negative noise_theta used to
        mean white noise, a zero batch an error deep in the update), naming the field."""
        def check(name, ok, want):
            if not ok(getattr(self, name)):
                raise ValueError(f"DDPGConfig.{name} must be {want}, got {getattr(self, name)!r}")

        def real(v):
            return isinstance(v, numbers.Real) and math.isfinite(v)

        for name in ("gamma", "tau"):
            check(name, lambda v: real(v) and 0 < v <= 1, "in (0, 1]")
        check("noise_theta", lambda v: real(v) and 0 <= v <= 1, "in [0, 1]")
        check("reward_scale", lambda v: real(v) and v > 0, "a positive number")
        for name in ("actor_lr", "critic_lr", "noise_start", "noise_end",       # a zero lr freezes
                     "target_noise", "target_noise_clip", "preact_penalty"):
            check(name, lambda v: real(v) and v >= 0, "a number >= 0")
        for name in ("batch_size", "buffer_size", "policy_delay", "update_every", "n_step"):
            check(name, lambda v: _is_int(v) and v >= 1, "a positive integer")
        for name in ("warmup_steps", "noise_decay_steps"):
            check(name, lambda v: _is_int(v) and v >= 0, "an integer >= 0")
        check("buffer_size", lambda v: v >= self.batch_size, f"at least batch_size ({self.batch_size})")
        check("critic_hidden", lambda v: isinstance(v, (tuple, list)) and len(v) > 0 and
              all(_is_int(h) and h >= 1 for h in v), "a non-empty sequence of positive integers")

    @classmethod
    def plain(cls, **overrides):
        """Lillicrap et al.'s DDPG: one critic, no target smoothing, no delay, no penalty."""
        return cls(**{**PLAIN, **overrides})

    def to_dict(self):
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d):
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown DDPGConfig fields {unknown}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


class ReplayBuffer:
    """A preallocated float32 ring of transitions (Spinning Up's layout)."""

    def __init__(self, obs_dim, act_dim, capacity):
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.act = np.zeros((capacity, act_dim), np.float32)
        self.rew = np.zeros(capacity, np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.terminated = np.zeros(capacity, np.float32)
        self.discount = np.zeros(capacity, np.float32)   # gamma^m of an m-step transition
        self.capacity, self.index, self.size = int(capacity), 0, 0

    def add(self, obs, act, rew, next_obs, terminated, discount):
        i = self.index
        self.obs[i], self.act[i], self.rew[i] = obs, act, rew
        self.next_obs[i], self.terminated[i], self.discount[i] = next_obs, terminated, discount
        self.index = (i + 1) % self.capacity   # overwrite the oldest once full
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size, rng):
        idx = rng.integers(0, self.size, batch_size)
        return (self.obs[idx], self.act[idx], self.rew[idx], self.next_obs[idx],
                self.terminated[idx], self.discount[idx])

    def __len__(self):
        return self.size


class NStep:
    """Turns one-step transitions into n-step ones: (s_t, a_t, sum_{k<m} gamma^k r_{t+k},
    s_{t+m}, terminated, gamma^m), m = n, or fewer at the end of an episode."""

    def __init__(self, n, gamma):
        self.n, self.gamma, self.pending = int(n), float(gamma), deque()

    def push(self, obs, act, rew, next_obs, terminated, truncated):
        self.pending.append((obs, act, rew, next_obs, terminated))
        ready = [self._emit()] if len(self.pending) == self.n else []
        if terminated or truncated:   # the episode is over: flush with shorter horizons
            while self.pending:
                ready.append(self._emit())
        return ready

    def _emit(self):
        total, discount = 0.0, 1.0
        for _, _, r, _, _ in self.pending:
            total += discount * r
            discount *= self.gamma
        obs, act = self.pending[0][:2]
        next_obs, terminated = self.pending[-1][3:]
        self.pending.popleft()
        return obs, act, total, next_obs, terminated, discount


def soft_update(target, source, tau):
    """theta' <- tau theta + (1 - tau) theta' (Lillicrap et al. 2015, Algorithm 1)."""
    for t, s in zip(target.parameters(), source.parameters()):
        t.data *= 1.0 - tau
        t.data += tau * s.data


def _set_requires_grad(params, flag):
    for p in params:
        p.requires_grad = flag


class DDPG:
    """The agent. `actor`: anything with __call__(obs) -> Tensor in [-1, 1], parameters(),
    state_dict(), load_state_dict() and an optional `preactivation` Tensor of the last call."""

    def __init__(self, actor, obs_dim, act_dim, config=None, rng=None):
        self.config = config or DDPGConfig()
        self.rng = np.random.default_rng() if rng is None else rng
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        cfg = self.config
        self.actor = actor
        sizes = (self.obs_dim + self.act_dim,) + tuple(cfg.critic_hidden) + (1,)
        self.critics = [MLP(sizes, "relu", rng=self.rng) for _ in range(2 if cfg.twin_critics else 1)]
        self.target_actor = copy.deepcopy(actor)
        self.target_critics = copy.deepcopy(self.critics)
        self.actor_opt = Adam(actor.parameters(), lr=cfg.actor_lr)
        self.critic_opts = [Adam(c.parameters(), lr=cfg.critic_lr) for c in self.critics]
        self.buffer = ReplayBuffer(obs_dim, act_dim, cfg.buffer_size)
        self.nstep = NStep(cfg.n_step, cfg.gamma)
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
        for transition in self.nstep.push(obs, act, rew, next_obs, terminated, truncated):
            self.buffer.add(*transition)
        self.steps += 1
        if terminated or truncated:
            self.noise_state[:] = 0.0   # correlated noise starts afresh each episode
        cfg = self.config
        if self.steps < cfg.warmup_steps or len(self.buffer) < cfg.batch_size or self.steps % cfg.update_every:
            return {}
        return self.update(*self.buffer.sample(cfg.batch_size, self.rng))

    def update(self, obs, act, rew, next_obs, terminated, discount=None):
        """One critic step (and, every policy_delay, one actor step and target update).
        `discount` is gamma^m per transition (n-step returns); None means gamma."""
        cfg = self.config
        with no_grad():
            next_act = self.target_actor(next_obs).data
            if cfg.target_noise > 0:   # TD3 target policy smoothing
                eps = self.rng.normal(0.0, cfg.target_noise, next_act.shape)
                next_act = np.clip(next_act + np.clip(eps, -cfg.target_noise_clip, cfg.target_noise_clip), -1, 1)
            next_act = next_act.astype(np.float32)
            next_q = np.min([c(next_obs, next_act).data[:, 0] for c in self.target_critics], axis=0)
        # y = r + gamma (1 - terminated) Q'(s', mu'(s')) (gamma^n, r the n-step return, for
        # n-step transitions): bootstrap unless the episode really ended; a time-limit
        # truncation is stored as terminated = 0 and does bootstrap.
        discount = cfg.gamma if discount is None else discount
        y = cfg.reward_scale * rew + discount * (1.0 - terminated) * next_q
        target = Tensor(y[:, None].astype(np.float32))
        losses = {}
        for k, (critic, opt) in enumerate(zip(self.critics, self.critic_opts)):
            opt.zero_grad()
            loss = ((critic(obs, act) - target) ** 2).mean()    # squared TD error (§3)
            loss.backward()
            opt.step()
            losses[f"critic{k}"] = float(loss.data)
        self.updates += 1
        if self.updates % cfg.policy_delay == 0:
            losses["actor"] = self._actor_step(obs)
            soft_update(self.target_actor, self.actor, cfg.tau)
            for target_critic, critic in zip(self.target_critics, self.critics):
                soft_update(target_critic, critic, cfg.tau)
        return losses

    def _actor_step(self, obs):
        cfg = self.config
        critic_params = self.critics[0].parameters()
        _set_requires_grad(critic_params, False)   # the critic is a constant here
        try:
            self.actor_opt.zero_grad()
            loss = -self.critics[0](obs, self.actor(obs)).mean()   # L = -Q (Eq. 1)
            z = getattr(self.actor, "preactivation", None)
            if cfg.preact_penalty > 0 and z is not None:
                loss = loss + cfg.preact_penalty * (z * z).mean()
            loss.backward()
            self.actor_opt.step()
        finally:
            _set_requires_grad(critic_params, True)
        return float(loss.data)

    # ---- checkpoints -------------------------------------------------------------
    def networks(self):
        nets = {"actor": self.actor, "target_actor": self.target_actor}
        for k, (c, t) in enumerate(zip(self.critics, self.target_critics)):
            nets[f"critic{k}"], nets[f"target_critic{k}"] = c, t
        return nets

    def save(self, path, meta=None):
        """Write the networks and `meta` (e.g. task, agent, episode) to an .npz, atomically."""
        arrays = {f"{name}/{key}": t.data for name, net in self.networks().items()
                  for key, t in net.state_dict().items()}
        header = {"config": self.config.to_dict(), "obs_dim": self.obs_dim,
                  "act_dim": self.act_dim, "meta": meta or {}}
        arrays["header"] = np.array(json.dumps(header))
        save_npz_atomic(path, arrays)

    def load(self, path, expect_meta=None):
        """Load networks from `save()`; refuse a checkpoint of other sizes or other `meta`."""
        header, arrays = read_checkpoint(path)
        if (header["obs_dim"], header["act_dim"]) != (self.obs_dim, self.act_dim):
            raise ValueError(f"checkpoint {path} is for obs_dim={header['obs_dim']}, act_dim="
                             f"{header['act_dim']}; this agent has {self.obs_dim}, {self.act_dim}")
        for key, value in (expect_meta or {}).items():
            if header["meta"].get(key) != value:
                raise ValueError(f"checkpoint {path} has {key}={header['meta'].get(key)!r}, expected {value!r}")
        for name, net in self.networks().items():
            prefix = name + "/"
            state = {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)}
            try:
                net.load_state_dict(state)
            except ValueError as err:
                raise ValueError(f"checkpoint {path}, {name}: {err}") from None
        return header["meta"]


def save_npz_atomic(path, arrays):
    """np.savez to a temporary file beside `path`, then rename: never a half-written file."""
    path = os.fspath(path)
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
    os.replace(tmp, path)


def read_checkpoint(path):
    """(header dict, {name: array}) of a checkpoint written by DDPG.save()."""
    with np.load(path, allow_pickle=False) as data:
        if "header" not in data:
            raise ValueError(f"{path} is not an snnrl checkpoint (no header)")
        arrays = {k: data[k] for k in data.files if k != "header"}
        return json.loads(str(data["header"])), arrays

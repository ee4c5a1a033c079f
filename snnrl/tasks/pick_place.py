"""Pick and place learned end to end (beyond the paper, design §16): one policy, Eq. 6's
task and 3-D action, an observation that shows the gripper, potential-based shaping, a
scripted demonstrator whose states training episodes may restart from, and the training
scheme that learns from its demonstrations (`DemoScheme`).

The paper's end-to-end scheme (§5.3, Eq. 5, Eq. 6) failed (Fig. 11), and so does
snnrl's `end_to_end` task, kept as it is. `end_to_end_learned` (PickPlaceEnv, an
EndToEndEnv) departs from it in the observation and the reward here, and in its training
(DemoScheme, below, with the demonstration learner snnrl.demo_ddpg); the world, the
action, the evaluation placements, the knock, the goal and the time limit are end_to_end's:

- the observation (below) shows what Eq. 5 hides: the fingers' opening and the contact
  sensors (§3: the box has them), the signed offsets of Eq. 3 (reach) and the box's
  offset to the goal (Eq. 4's, for the box), Eq. 2's collinearity and both velocities;
- the reward is Eq. 6 plus potential-based shaping gamma Phi(s') - Phi(s) (Ng, Harada
  and Russell 1999), which leaves the optimal policy as it is (Phi = 0 on termination);
- `reset(options={"handover": k})` lets the scripted demonstrator (`demo_action`) act
  for the first k steps and hands the episode over from its state: a restart along a
  demonstration (Salimans and Chen 2018; Nair et al. 2018). Evaluation never uses it:
  the arm starts up and away, the box on the table.

Geometry as in snnrl.tasks.paper: g the grasp point, b the box centre, G the goal for the box,
s(d) = sign(d) dist(|d|) the signed log compression of snnrl.env.

| obs | value                                   | normalisation                       |
|-----|-----------------------------------------|-------------------------------------|
| 0,1 | b_x - g_x, b_y - g_y (Eq. 3 with signs) | s                                   |
| 2   | half-opening of the fingers             | 2 g / 42.5 mm - 1                   |
| 3,4 | contact left, right (§3.2's sensors)    | +1 touching, -1 not                 |
| 5   | c (Eq. 2)                               | tanh(2c / abs(l - r) / 5 mm), as reach |
| 6,7 | G_x - b_x, G_y - b_y (Eq. 5's B_dis, B_dir as offsets) | s                    |
| 8,9 | u_x, u_y (gripper)                      | vel                                 |

Reward, Eq. 6 in the order written (EndToEndEnv's), plus the shaping term:

    B_dis(t) <= d_th and s_c          -> R_goal - Phi(s), terminated, event "goal"
    R_dis(t) <= d_th                  -> am (B_dis(t-1) - B_dis(t))          + F
    box knocked while not held        -> R_col - Phi(s),  terminated, event "collision"
    otherwise                            am (R_dis(t-1) - R_dis(t))          + F
    F = gamma Phi(s') - Phi(s), Phi(terminal) = 0
    Phi = w_reach (1 - dist(R_dis))           reach: the box nearer
        + w_open [open and over the box]      the fingers open where they must be
        + w_hold [s_c]                        both fingers on the box
        + w_carry [s_c] (1 - dist(B_dis))     the held box nearer the goal

Ends: the goal or a knock (terminated), 400 steps (end_to_end's; truncated).
"""

import math
from dataclasses import asdict, dataclass

import numpy as np

from snnrl.env import dist, vel
from snnrl.placements import jitter, sample_away
from snnrl.tasks.paper import EndToEndEnv
from snnrl.world import BOX_SIZE, CONTROL_DT, MAX_SPEED, OPENING_MAX, clip

OPEN_ENOUGH = 0.027             # m, half-opening that lets the box (26.2 mm at yaw 0.05) pass


def signed(d):
    """sign(d) dist(|d|): snnrl.env's log compression with the sign kept (obs 0, 1, 6, 7)."""
    return math.copysign(dist(abs(d)), d)


@dataclass(frozen=True)
class Shaping:
    """Weights of the potential Phi (module docstring); all 0 is Eq. 6 alone."""

    gamma: float = 0.95
    """the learner's discount (DDPGConfig.gamma): F = gamma Phi(s') - Phi(s)"""
    w_reach: float = 0.0
    w_open: float = 0.0
    w_hold: float = 0.0
    w_carry: float = 0.0


# the default potential, chosen on tuning seeds (docs/tuning.md#learned-end-to-end)
DEFAULT_SHAPING = Shaping(w_reach=5.0, w_open=2.0, w_hold=5.0, w_carry=10.0)


# ---- the scripted demonstrator --------------------------------------------------------

HOVER = 0.075         # m above the box centre: the fingers' lower ends clear its top face
ALIGN = 0.004         # m, |b_x - g_x| below which the demonstrator comes down
AT_POSE = 0.003       # m, the grasp point this near the box centre: stop and close
GAIN = 0.6            # proportional gain: 60 % of the remaining error per control step


def toward(current, target, gain=GAIN):
    """Axis command in [-1, 1] that moves current towards target (examples/world_strip.py)."""
    return clip(gain * (target - current) / (MAX_SPEED * CONTROL_DT), -1.0, 1.0)


def gripping(world):
    """The box sits between closed fingers (both contacts, or about to regain them)."""
    (gx, gy), (bx, by, _) = world.grasp_xy, world.box_pose
    closed = world.opening < 0.5 * BOX_SIZE + 0.004
    return world.holding or (closed and abs(bx - gx) < 0.008 and abs(by - gy) < 0.015)


def demo_action(world, goal):
    """The demonstrator's action (a_1, a_2, a_g) in the state of `world`: x first and
    fingers open, down onto the box (the paper's elliptical approach, §3.1), stop and
    close (§3.2's scripted grasp), carry the box to the goal. A function of the state."""
    (gx, gy), (bx, by, _) = world.grasp_xy, world.box_pose
    if gripping(world):                                  # carry: the box's centre to the goal
        return toward(gx, goal[0] - (bx - gx)), toward(gy, goal[1] - (by - gy)), -1.0
    if abs(bx - gx) <= AT_POSE and abs(by - gy) <= AT_POSE:
        return 0.0, 0.0, -1.0                            # at the grasp pose: hold still, close
    if world.opening < OPEN_ENOUGH and abs(bx - gx) < 0.05 and gy - by < HOVER:
        return 0.0, 0.0, 1.0                             # fingers not open beside the box: wait
    if abs(bx - gx) > ALIGN:                             # x first, down to hover height
        return toward(gx, bx), toward(gy, by + HOVER), 1.0
    return toward(gx, bx), toward(gy, by), 1.0           # aligned: down onto the box


# ---- the environment -------------------------------------------------------------------

class PickPlaceEnv(EndToEndEnv):
    """Reach, grasp and carry in one policy with the gripper observed (module docstring):
    EndToEndEnv's world, action and Eq. 6, with the shaping and the observation here.
    `shaping` and `observation` are class settings: an ablation subclasses (design §16)."""

    task, obs_dim = "end_to_end_learned", 10
    obs_names = ("dx", "dy", "opening", "contact_l", "contact_r", "c", "Gx-bx", "Gy-by", "u_x", "u_y")
    option_keys = ("start", "box", "goal", "handover")
    option_hint = " (handover: steps the scripted demonstrator acts first)"
    shaping = DEFAULT_SHAPING
    observation = "gripper"                      # the table above, or "eq5": Eq. 5's 7 values

    def __init__(self, rewards=None, seed=None, max_episode_steps=None):
        if self.observation == "eq5":
            self.obs_dim, self.obs_names = EndToEndEnv.obs_dim, EndToEndEnv.obs_names
        elif self.observation != "gripper":
            raise ValueError(f"unknown observation {self.observation!r}; valid: gripper, eq5")
        self.extra_settings = {"shaping": asdict(self.shaping), "observation": self.observation}
        super().__init__(rewards, seed, max_episode_steps)

    def _setup(self, options):
        handover = int(options.pop("handover", 0))
        if handover < 0:
            raise ValueError(f"handover must be >= 0 steps, got {handover}")
        super()._setup(options)               # EndToEndEnv's world and knock reference
        self.demo_steps = 0
        self.demo_ended = None                # the demonstrator's episode ended before handover
        if handover > 0:
            self._handover(handover)

    def _handover(self, k):
        """Run the demonstrator k steps from the start; the agent takes over from there."""
        self._steps, self._done = 0, False
        self._sense()
        for _ in range(k):
            _, _, terminated, truncated, info = self.step(demo_action(self.world, self.goal))
            self.demo_steps += 1
            if terminated or truncated:       # the demonstrator finished (or failed): start over
                self.demo_ended = info["event"]
                break
        if self.demo_ended is not None:
            super()._setup({"start": self._start, "box": self._box0, "goal": self.goal})
        self._steps = 0                       # the time limit counts from the handover

    def _open_world(self, options):
        super()._open_world(options)
        self._start, self._box0 = tuple(self.world.grasp_xy), tuple(self.world.box_pose)

    def _measure(self):
        """(R_dis, B_dis) as EndToEndEnv's, and the potential Phi."""
        w, s = self.world, self.shaping
        r_dis, b_dis = super()._measure()
        (gx, gy), (bx, by, _) = w.grasp_xy, w.box_pose
        over = abs(bx - gx) < 0.5 * BOX_SIZE and 0.0 < gy - by < HOVER + 0.02
        phi = (s.w_reach * (1.0 - dist(r_dis))
               + s.w_open * (w.opening >= OPEN_ENOUGH and over)
               + (s.w_hold + s.w_carry * (1.0 - dist(b_dis))) * w.holding)
        return r_dis, b_dis, phi

    def _reward(self, before, after):
        """Eq. 6 (EndToEndEnv) plus F = gamma Phi(s') - Phi(s), Phi(terminal) = 0."""
        reward, terminated, event = super()._reward(before, after)
        phi0, phi1 = before[2], after[2]
        if terminated:
            return reward - phi0, True, event
        return reward + self.shaping.gamma * phi1 - phi0, False, event

    def _observe(self):
        if self.observation == "eq5":
            return super()._observe()                            # Eq. 5, as EndToEndEnv
        w = self.world
        (gx, gy), (bx, by, _) = w.grasp_xy, w.box_pose
        line_dist = 2.0 * self.collinearity / self.finger_span if self.finger_span > 1e-9 else abs(by - gy)
        vx, vy = w.velocity
        return np.array([signed(bx - gx), signed(by - gy),
                         clip(2.0 * w.opening / OPENING_MAX - 1.0, -1.0, 1.0),
                         1.0 if w.contact[0] else -1.0, 1.0 if w.contact[1] else -1.0,
                         math.tanh(line_dist / self.rewards.collinear_band),
                         signed(self.goal[0] - bx), signed(self.goal[1] - by),
                         vel(vx), vel(vy)], dtype=np.float32)


# ---- the training scheme: learning from the demonstrator (design §16) -------------------------

@dataclass(frozen=True)
class DemoScheme:
    """The levers of end_to_end_learned's training (design §16), chosen on tuning seeds
    (docs/tuning.md#learned-end-to-end); a Task's `scheme` (snnrl.registry.Scheme). It trains
    with the agent's algorithm's demonstration learner (Algorithm.demonstrations: for DDPG,
    snnrl.demo_ddpg.DemoDDPG). Levers off: the agent's own learner on the placements."""

    restart_prob: float = 0.5
    """share of episodes restarted along the demonstration, at a uniform fraction of it"""
    workspace: float = 0.5
    """share of episodes, and of demonstrations, placed over the whole workspace rather than
    on the training placements (every box EVAL_SEPARATION from each evaluation box)"""
    demo_episodes: int = 200
    """demonstrator episodes in the demonstration buffer (0: none, no BC loss)"""
    demo_noise: float = 0.1
    """std of the Gaussian noise on the demonstrator's executed actions (DART)"""
    demo_batch: int = 32
    """demonstration transitions joined to every update's batch"""
    pretrain_steps: int = 4000
    """steps of behaviour cloning on the demonstrations before the first episode"""
    pretrain_lr: float = 1e-3
    """the actor's learning rate in those steps (DDPG's afterwards)"""
    critic_warmup: int = 1000
    """updates at the start in which only the critics learn (the actor as pretrained)"""
    bc_weight: float = 100.0
    """weight of the Q-filtered behaviour-cloning loss (0: the demonstrations feed the critic
    only)"""
    q_filter: bool = True
    """keep the BC loss only where Q(s, a_demo) > Q(s, mu(s))"""

    def settings(self):
        return asdict(self)

    def begin(self, task, seed):
        """The per-training state: its own random stream, so the agent's stay as they are."""
        return DemoTraining(self, task, np.random.default_rng([seed, 0x5eed]))


class DemoTraining:
    """One training's demonstrations and restarts (snnrl.registry.SchemeRun)."""

    def __init__(self, scheme, task, rng):
        self.scheme, self.task, self.rng = scheme, task, rng
        self.demo_success = None

    def learner(self, algorithm, actor, obs_dim, act_dim, protocol, rng, update_every):
        """The algorithm's demonstration learner, its buffer filled and the actor pretrained
        (the algorithm's own learner without demonstrations)."""
        s = self.scheme
        if not s.demo_episodes:
            return algorithm.build(actor, obs_dim, act_dim, protocol, rng, update_every)
        if algorithm.demonstrations is None:
            raise ValueError(f"task {self.task.name!r} learns from demonstrations; the algorithm "
                             f"{algorithm.name!r} has no demonstration learner (Algorithm.demonstrations)")
        learner = algorithm.demonstrations(actor, obs_dim, act_dim, protocol, rng, update_every,
                                           demo_batch=s.demo_batch, bc_weight=s.bc_weight,
                                           q_filter=s.q_filter, critic_warmup=s.critic_warmup)
        self.demo_success = fill_demos(learner, self.task, s, self.rng)
        if s.pretrain_steps:
            learner.pretrain(s.pretrain_steps, protocol.ddpg.batch_size, s.pretrain_lr)
        return learner

    def start(self, options):
        """The episode's reset options: over the workspace, `workspace` of them; a restart
        along the demonstration, restart_prob of them."""
        if self.scheme.workspace and self.rng.random() < self.scheme.workspace:
            options = workspace_placement(self.task, self.rng)
        if self.rng.random() >= self.scheme.restart_prob:
            return options
        handover = int(self.rng.random() * demo_length(self.task, options))
        return {**options, "handover": handover} if handover else options

    def end(self, info):
        """Nothing to do after an episode: the shares of restarts are fixed."""


def workspace_placement(task, rng):
    """A jittered placement drawn over the workspace (snnrl.placements.sample), its box
    before the jitter at least EVAL_SEPARATION from every evaluation box, as the training
    boxes are."""
    return jitter(sample_away(rng, 1, task.evaluation)[0], rng)


def demo_length(task, options):
    """Steps the demonstrator takes to the goal from `options` (its whole episode if it fails)."""
    env = task.env()
    env.reset(options=options)
    for steps in range(1, env.max_episode_steps + 1):
        _, _, terminated, truncated, _ = env.step(demo_action(env.world, env.goal))
        if terminated or truncated:
            return steps
    return env.max_episode_steps


def fill_demos(learner, task, scheme, rng):
    """scheme.demo_episodes demonstrator episodes on the jittered training placements into
    learner's demonstration buffer, the executed action noisy, the label clean. Returns
    their success rate."""
    env, wins = task.env(), 0
    for k in range(scheme.demo_episodes):
        if scheme.workspace and rng.random() < scheme.workspace:
            options = workspace_placement(task, rng)
        else:
            options = jitter(task.train[k % len(task.train)], rng)
        obs, _ = env.reset(options=options)
        while True:
            label = np.asarray(demo_action(env.world, env.goal), np.float32)
            act = np.clip(label + scheme.demo_noise * rng.normal(size=3), -1, 1).astype(np.float32)
            next_obs, reward, terminated, truncated, info = env.step(act)
            learner.add_demo(obs, act, reward, next_obs, terminated, label)
            obs = next_obs
            if terminated or truncated:
                wins += info["success"]
                break
    return wins / max(1, scheme.demo_episodes)

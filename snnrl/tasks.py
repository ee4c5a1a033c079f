"""The three tasks of the paper as Gymnasium-style environments (SPEC §4), without
importing gymnasium: reach (paper §3.1), transfer (§3.2) and end_to_end (§5.3).

    env = make_env("reach", seed=0)
    obs, info = env.reset(seed=0, options={"start": (x, y), "box": (x, y, yaw)})
    obs, reward, terminated, truncated, info = env.step(action)

Geometry: g is the grasp point (midpoint of the fingertips l, r), b the box centre,
G the goal (for the grasp point in transfer, for the box in end_to_end). Actions are
in [-1, 1]: a_1, a_2 are joint velocities (fractions of 0.5 m/s); in end_to_end a_g
sets the fingers' half-opening to (a_g + 1) / 2 * 42.5 mm. Observations are float32
in [-1, 1]. Distances pass through a log compression that keeps millimetres visible
near the grasp pose and still tells 10 cm from 50 cm:

    dist(d) = min(1, ln(1 + d / 3 mm) / ln(1 + 1 m / 3 mm))
            = 0.049 at 1 mm, 0.17 at 5 mm, 0.25 at 1 cm, 0.49 at 5 cm, 0.61 at 10 cm,
              0.88 at 50 cm
    pos_x(x) = x / 0.45,  pos_y(y) = (y - 0.35) / 0.35,  vel(v) = v / 0.5 m/s,
    angle(dy, dx) = atan2(dy, dx) / pi                        (SPEC §2.7), all clipped

| task       | obs | value (paper)            | normalisation                           |
|------------|-----|--------------------------|-----------------------------------------|
| reach      | 0   | D_x = abs(b_x - g_x)     | dist                                    |
| (Eq. 3)    | 1   | Dir_x = sign(b_x - g_x)  | -1, 0, +1 (SPEC §2.7)                   |
|            | 2   | D_y = abs(b_y - g_y)     | dist                                    |
|            | 3   | Dir_y = sign(b_y - g_y)  | -1, 0, +1                               |
|            | 4   | c (Eq. 2)                | tanh(2c / abs(l - r) / 5 mm): the box   |
|            |     |                          | centre's distance from the fingertip    |
|            |     |                          | line, in units of the collinear band    |
|            | 5,6 | u_x, u_y (gripper)       | vel                                     |
|            | 7,8 | b_x, b_y                 | REACH_BOX_GAIN (0.2) x pos_x, pos_y     |
| transfer   | 0   | D = abs(G - g)           | dist                                    |
| (Eq. 4)    | 1   | Dir, g -> G              | angle                                   |
|            | 2,3 | u_x, u_y                 | vel                                     |
|            | 4,5 | b_x, b_y                 | pos_x, pos_y                            |
| end_to_end | 0   | R_dis = abs(b - g)       | dist                                    |
| (Eq. 5)    | 1   | R_dir, g -> b            | angle                                   |
|            | 2   | B_dis = abs(G - b)       | dist                                    |
|            | 3   | B_dir, b -> G            | angle                                   |
|            | 4,5 | p = g                    | pos_x, pos_y                            |
|            | 6   | u (velocity of joint 2)  | vel                                     |

Rewards (constants in `RewardConfig`; first matching line wins):

reach, Algorithm 1 with SPEC §2.4 (corridor: D_x <= d_th; collinear: SPEC §2.5):
    corridor and collinear (the grasp pose)    -> R_goal, terminated, event "goal"
    box knocked (SPEC §2.2)                    -> R_col,  terminated, event "collision"
    g_y < b_y - 25 mm (past the far edge)      -> R_col,  terminated, event "collision"
    otherwise  am_x (D_x(t-1) - D_x(t)) + am_y (D_y(t-1) - D_y(t)) + (gamma Phi(t) - Phi(t-1)),
               Phi = R_goal / 2 in the corridor with g_y > b_y, 0 elsewhere in it; beside it
               (D_x > d_th), 0 by default; with RewardConfig's clearance option
               Phi = -clearance_penalty * min(1, (D_x - d_th) / clearance_ramp)
                     * max(0, clearance - (g_y - b_y)) / clearance
transfer, Algorithm 2 with SPEC §2.3:
    D(t) <= d_th                               -> R_goal, terminated, event "goal"
    a finger off the box 2 control steps       -> R_col,  terminated, event "drop"
    box slipped in the grip (SPEC §2.2)        -> R_col,  terminated, event "collision"
    otherwise  am (D(t-1) - D(t))
end_to_end, Eq. 6 in the order written (s_c: both fingers touch the box):
    B_dis(t) <= d_th and s_c                   -> R_goal, terminated, event "goal"
    R_dis(t) <= d_th                           -> am (B_dis(t-1) - B_dis(t))
    box knocked while not held (see below)     -> R_col,  terminated, event "collision"
    otherwise  am (R_dis(t-1) - R_dis(t))
    (so, as written, a knock is not checked while the grasp point is within d_th of the
    box; the fingers hold the set-point g throughout, and Eq. 5 does not observe contact)
All tasks: after max_episode_steps steps, truncated with event "timeout". In transfer
the fingers keep squeezing (set-point 0, grip force) for the whole episode.

Knocks (SPEC §2.2, T_h <= T_th): in reach the box moved more than 5 mm or turned more
than 0.1 rad from its start pose. In transfer the box is already held, so a knock is
the box slipping by as much relative to the grasp point since the grasp. In
end_to_end the box moving or turning that far while not held by both fingers, from
its start pose or from where it was last held (so a box carried and released at a
new place is not a knock until something moves it again).

Configurations (SPEC §7) live in `snnrl.configs`: TRAIN_CONFIGS, EVAL_CONFIGS and
the per-trial `jitter`. Without options, `reset` samples a configuration with the
env's generator. Chained evaluation: after a reach success, `env.world.grasp()`, then
`transfer_env.reset(options={"world": env.world, "goal": goal})` continues in the
same world (ValueError unless both fingers hold the box).
"""

import math
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from snnrl import world as W
from snnrl.configs import TASKS, check_task, sample_config


@dataclass(frozen=True)
class RewardConfig:
    """Reward constants and episode-ending thresholds, all in one place (SPEC §4).

    The paper names these constants but gives no values: the defaults are SPEC §4's
    and SPEC §2's. Where the rewards depart from the paper's listings: the corridor
    bonus R_goal / 2 is paid as potential-based shaping (gamma, SPEC §2.4), passing the
    box's far edge is a collision (far_edge, SPEC §2.4), "c = 0" is a band
    (collinear_band, SPEC §2.5), and a drop is contact lost for drop_steps (SPEC §2.3).

    An option of ours beyond SPEC §2.4, off by default (clearance_penalty = 0): the same
    potential can also fall where the gripper is low beside the box (clearance,
    clearance_penalty, clearance_ramp). The paper wants the arm "to adjust its position on
    the horizontal axis quite a while before it reaches the object, so as to avoid a
    possible collision" (§3.1) and asks it of am_x > am_y alone. Both training starts are
    high (§4.2), so a policy that descends while it closes in x reaches both boxes; started
    low beside a box, it reaches the box's height first and strikes it from the side. The
    fall makes "low and not yet lined up" cost reward wherever it happens. Being potential-
    based (Ng et al. 1999), it leaves the optimal policies unchanged. The ramp spares the
    corridor's edge: without it a slip out of the corridor while descending costs the whole
    fall. Measured, hybrid, best check, 5 trials each on 30 validation configurations (seed
    777) / on 20 where the start is low beside the box (D_y < D_x / 2, seed 778), all apart
    from the evaluation ones (validation / low start):
                                      seeds 3 to 8                    seeds 9 to 14
        off (the default)             0.97 0.97 0.96 0.99 0.99 0.99   0.93 1.00 0.93 0.99 1.00 0.93
                                    / 0.79 0.96 0.69 0.95 0.85 0.73 / 0.76 0.99 0.89 0.96 1.00 0.65
        0.05 m, 15, no ramp           0.00 1.00 1.00 0.86 0.79 1.00
                                    / 0.00 0.99 1.00 0.16 0.09 1.00
        0.10 m, 15, no ramp (6, 7)    1.00 0.00 / 1.00 0.00
        0.15 m, 15, no ramp           0.59 1.00 1.00 1.00 1.00 0.93
                                    / 0.00 1.00 1.00 1.00 1.00 0.86
        0.15 m, 5, no ramp (3,5,7,8)  0.85 0.97 1.00 1.00 / 0.64 0.77 0.95 1.00
        0.15 m, 15, 30 mm             1.00 0.99 0.98 0.90 0.98 1.00   1.00 0.79 0.00 0.77 0.81 1.00
                                    / 0.99 0.98 0.96 0.35 1.00 1.00 / 1.00 0.03 0.00 0.26 0.65 1.00
    Where a training learns it, it generalises: x first at any height, low starts reached.
    On seeds 10-13 the trainings did not learn it (low start 0.00 to 0.65), and hovering
    trainings that time out came back (4 of the 30 with the option; seed 11 found no goal
    in 200 episodes). Over the 12 seeds, with the ramp against off: validation 0.85 against
    0.97, low start 0.69 against 0.85. Switched on only from training episode 60, once goals
    are found (a schedule tried outside the code), seeds 3-14:
        0.90 1.00 0.95 1.00 0.99 0.93 0.94 1.00 1.00 1.00 0.99 1.00 (mean 0.98)
      / 0.65 1.00 0.66 0.99 0.95 0.47 0.65 1.00 1.00 1.00 1.00 1.00 (mean 0.86):
    no better than off, and one training's final weights collapsed (seed 6). So it stays
    off. (For one run of the reported seeds 0-2 it was the default: reach 0.929 against
    0.879 without; that did not decide it.)
    """

    R_goal: float = 30.0
    """reward on reaching the goal (Algorithms 1, 2, Eq. 6)"""
    R_col: float = -20.0
    """reward on a collision, knock or drop (Algorithms 1, 2, Eq. 6)"""
    am_x: float = 30.0
    """reach: shaping gain on D_x, per m (Algorithm 1; am_x > am_y: x first)"""
    am_y: float = 10.0
    """reach: shaping gain on D_y, per m (Algorithm 1). Measured at 3 (less pay for coming
    down early), hybrid, seeds 3-8, validation / low start as in the table above: 0.63 /
    0.49 against 0.98 / 0.83 (seeds 3 and 7 collapsed into timeouts)"""
    am: float = 15.0
    """transfer and end_to_end: shaping gain, per m (Algorithm 2, Eq. 6)"""
    d_th: float = 0.01
    """distance threshold of the goal and of the reach corridor, m"""
    gamma: float = 0.99
    """discount of the potential-based corridor shaping gamma Phi(s') - Phi(s) (SPEC §2.4)"""
    knock_shift: float = 0.005
    """box displacement that counts as a knock, m (SPEC §2.2)"""
    knock_turn: float = 0.1
    """box rotation that counts as a knock, rad (SPEC §2.2)"""
    collinear_band: float = 0.005
    """"c = 0": box centre at most this far from the fingertip line, m (SPEC §2.5)"""
    far_edge: float = 0.025
    """reach: the grasp point this far below the box centre ends the episode, m (SPEC §2.4)"""
    drop_steps: int = 2
    """transfer: consecutive control steps without both contacts that make a drop (SPEC §2.3)"""
    clearance: float = 0.15
    """reach: beside the box, the potential falls below this height above it, m (option)"""
    clearance_penalty: float = 0.0
    """reach: how far it falls from there down to the box centre's height (0: never, the default)"""
    clearance_ramp: float = 0.03
    """reach: the fall grows from nothing at the corridor's edge to all of it this far out, m"""


MAX_EPISODE_STEPS = {"reach": 200, "transfer": 200, "end_to_end": 400}
REACH_ONLY = ("am_x", "am_y", "gamma", "far_edge",       # RewardConfig fields only reach reads
              "clearance", "clearance_penalty", "clearance_ramp")


class Box:
    """A minimal stand-in for gymnasium.spaces.Box: shape, low, high, dtype."""

    def __init__(self, low, high, shape, dtype=np.float32):
        self.shape = tuple(shape)
        self.dtype = np.dtype(dtype)
        self.low = np.full(self.shape, low, dtype=self.dtype)
        self.high = np.full(self.shape, high, dtype=self.dtype)

    def contains(self, x):
        x = np.asarray(x)
        return x.shape == self.shape and bool(np.all((x >= self.low) & (x <= self.high)))

    def sample(self, rng):
        return rng.uniform(self.low, self.high).astype(self.dtype)

    def __repr__(self):
        return f"Box({self.low.min()}, {self.high.max()}, {self.shape}, {self.dtype})"


# ---- validation helpers ----------------------------------------------------------------

def _clip(v, lo, hi):
    return lo if v < lo else hi if v > hi else v


def _point(name, value, size, x_range=W.X_RANGE, y_range=W.Y_RANGE):
    """Validate a reset option: a tuple of size finite floats with x, y on the table."""
    try:
        value = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {size} numbers, got {value!r}") from None
    if len(value) != size or not all(math.isfinite(v) for v in value):
        raise ValueError(f"{name} must be {size} finite numbers, got {value!r}")
    x, y = value[:2]
    if not (x_range[0] <= x <= x_range[1] and y_range[0] <= y <= y_range[1]):
        raise ValueError(f"{name} {value!r} is off the table: x must be in {x_range}, "
                         f"y in {y_range}")
    return value


# ---- observation helpers ---------------------------------------------------------------

# Measured for reach, hybrid, tuning seeds 3-14 (validation / low start, as in
# RewardConfig's table): a 10 mm knee for D_x and D_y, 0.96 / 0.83 against 0.97 / 0.85.
DIST_KNEE = 0.003                                # m, where the log compression bends
DIST_FULL = 1.0                                  # m, distance mapped to 1
_LOG_FULL = math.log1p(DIST_FULL / DIST_KNEE)
POS_X_SCALE = 0.45                               # m
POS_Y_CENTRE, POS_Y_SCALE = 0.35, 0.35           # m
# Reach observes the box's absolute position (Eq. 3, obs 7, 8) at a fifth of the range
# of the relative terms (an observation scaling; Eq. 3's state is unchanged). Trained on
# two configurations only (§4.2), the policy otherwise uses it as a switch between two
# memorised paths, and where the gripper starts low beside the box it descends first and
# strikes the box from the side. Measured, hybrid, best check, tuning seeds 3-8 on 30
# validation configurations apart from the evaluation ones, 5 trials each: gain 1 ->
# 0.93, 0.88, 0.94, 1.00, 0.83, 0.37 (mean 0.83); gain 0.2 -> 0.66, 1.00, 1.00, 1.00,
# 1.00, 0.87 (mean 0.92; the low seeds are trainings that collapse into timeouts).
# The default run (seeds 0-2, evaluation environments) moved from 0.724 to 0.856. Both
# with the white exploration noise of that time (std 0.5; see ddpg.DDPGConfig). With the
# correlated noise, gain 0.05 on seeds 3-7 (validation / low start, as in RewardConfig's
# table): 0.96 / 0.79 against 0.98 / 0.85 at 0.2.
REACH_BOX_GAIN = 0.2


def _dist(d):
    return min(math.log1p(d / DIST_KNEE) / _LOG_FULL, 1.0)


def _vel(v):
    return _clip(v / W.MAX_SPEED, -1.0, 1.0)


def _pos_x(x):
    return _clip(x / POS_X_SCALE, -1.0, 1.0)


def _pos_y(y):
    return _clip((y - POS_Y_CENTRE) / POS_Y_SCALE, -1.0, 1.0)


def _sign(v):
    return float((v > 0.0) - (v < 0.0))


# ---- the environments -------------------------------------------------------------------

class GantryEnv:
    """Shared machinery of the three tasks: reset, action checks, step bookkeeping,
    info, rendering. Subclasses define `_setup`, `_measure`, `_reward`, `_observe`."""

    task = None
    obs_dim = act_dim = 0
    option_keys = ("start", "box", "goal")
    option_hint = ""
    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1 / W.CONTROL_DT))}
    render_mode = "rgb_array"

    def __init__(self, seed=None, rewards=None, max_episode_steps=None):
        self.rewards = rewards or RewardConfig()
        self.max_episode_steps = max_episode_steps or MAX_EPISODE_STEPS[self.task]
        self.observation_space = Box(-1.0, 1.0, (self.obs_dim,))
        self.action_space = Box(-1.0, 1.0, (self.act_dim,))
        self._rng = np.random.default_rng(seed)
        self.world = None
        self._done = True

    def reset(self, seed=None, options=None):
        """Start an episode; options may place a configuration exactly (SPEC §4)."""
        self._done = True             # until the new episode is set up
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        options = dict(options or {})
        unknown = set(options) - set(self.option_keys)
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)} for {self.task}; "
                             f"valid: {', '.join(self.option_keys)}{self.option_hint}")
        self._setup(options)          # builds a new world (SPEC §3: rebuild on reset)
        self._steps = 0
        self._done = False
        self._col = self._collinear()
        self._m = self._measure()
        return self._observe(), self._info(None, False)

    def _config(self, options):
        """Validated configuration: options where given, sampled otherwise."""
        given = {}
        if "start" in options:
            given["start"] = _point("start", options["start"], 2)
        if "box" in options:
            given["box"] = _point("box", options["box"], 3)
        if "goal" in options:
            given["goal"] = _point("goal", options["goal"], 2)
        return sample_config(self.task, self._rng, **given)

    def _check_action(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got {a}")
        return [_clip(v, -1.0, 1.0) for v in a.tolist()]   # finite actions are clipped

    def step(self, action):
        if self._done:
            raise RuntimeError("the episode has ended (or never started): call reset()")
        a = self._check_action(action)
        self._act(a)
        self._steps += 1
        self._col = self._collinear()
        prev, self._m = self._m, self._measure()
        reward, terminated, event = self._reward(prev, self._m)
        success = event == "goal"
        truncated = not terminated and self._steps >= self.max_episode_steps
        if truncated:
            event = "timeout"         # a time limit: learners must not treat it as terminal
        self._done = terminated or truncated
        return self._observe(), float(reward), terminated, truncated, self._info(event, success)

    def _act(self, a):
        self.world.step(a[0], a[1])

    def _info(self, event, success):
        w = self.world
        bx, by, angle = w.box_pose
        return {"gripper_xy": w.grasp_xy, "box_xy": (bx, by), "box_angle": angle,
                "goal_xy": self.goal, "opening": w.opening, "contact": w.contact,
                "collinear": self._col, "success": success, "event": event,
                "time": self._steps * W.CONTROL_DT}

    def _collinear(self):
        """SPEC §2.5: 'c = 0' is the box centre within the band of the fingertip line,
        c <= 1/2 |l - r| band (Eq. 2)."""
        w = self.world
        c = W.collinearity(w.left_xy, w.right_xy, w.box_pose)
        return c <= 0.5 * math.dist(w.left_xy, w.right_xy) * self.rewards.collinear_band

    def draw(self, ax):
        """Draw the scene and the goal on a matplotlib Axes."""
        self.world.draw(ax, goal=self.goal)

    def render(self):
        """RGB uint8 array (H, W, 3) of the scene with the goal."""
        return self.world.render(goal=self.goal)

    def close(self):
        pass


class ReachEnv(GantryEnv):
    """Reach the grasp pose over the box (paper §3.1, Eq. 3, Algorithm 1, SPEC §2.4)."""

    task, obs_dim, act_dim = "reach", 9, 2

    def _setup(self, options):
        config = self._config(options)
        self.goal = config["goal"]    # not used by reach: where a chained run carries the box
        self.world = W.World(config["start"], config["box"], opening=W.OPENING_MAX)
        if self.world.overlaps_box():
            raise ValueError(f"the gripper at {config['start']} overlaps the box at {config['box']}")
        self._box_start = self.world.box_pose

    def _measure(self):
        w, r = self.world, self.rewards
        (gx, gy), (bx, by, _) = w.grasp_xy, w.box_pose
        dx, dy = abs(bx - gx), abs(by - gy)
        corridor = dx <= r.d_th                                # SPEC §2.4: the box fits between the fingers
        phi = 0.5 * r.R_goal if corridor and gy > by else 0.0  # SPEC §2.4: potential, corridor above the box
        if not corridor and r.clearance_penalty:               # RewardConfig: low beside the box
            beside = min((dx - r.d_th) / r.clearance_ramp, 1.0) if r.clearance_ramp else 1.0
            phi -= r.clearance_penalty * beside * max(r.clearance - (gy - by), 0.0) / r.clearance
        return dx, dy, corridor, phi

    def _reward(self, prev, cur):
        r, w = self.rewards, self.world
        dx0, dy0, _, phi0 = prev
        dx1, dy1, corridor, phi1 = cur
        if corridor and self._col:                    # Algorithm 1: D_x <= d_th and c = 0
            return r.R_goal, True, "goal"
        if W.moved_beyond(self._box_start, w.box_pose, r.knock_shift, r.knock_turn):
            return r.R_col, True, "collision"                 # Algorithm 1: T_h <= T_th (SPEC §2.2)
        if w.grasp_xy[1] < w.box_pose[1] - r.far_edge:
            return r.R_col, True, "collision"                 # SPEC §2.4: past the box's far edge
        shaping = r.am_x * (dx0 - dx1) + r.am_y * (dy0 - dy1)  # Algorithm 1, else branch
        potential = r.gamma * phi1 - phi0                     # SPEC §2.4: gamma Phi(s') - Phi(s)
        return shaping + potential, False, None

    def _observe(self):
        w = self.world
        (gx, gy), (bx, by, _) = w.grasp_xy, w.box_pose
        dx, dy = self._m[0], self._m[1]
        # Eq. 2 as a distance: 2c / |l - r| is the box centre's distance from the fingertip line
        span = math.dist(w.left_xy, w.right_xy)
        c = W.collinearity(w.left_xy, w.right_xy, w.box_pose)
        line_dist = 2.0 * c / span if span > 1e-9 else dy
        vx, vy = w.velocity
        return np.array([_dist(dx), _sign(bx - gx), _dist(dy), _sign(by - gy),   # Eq. 3
                         math.tanh(line_dist / self.rewards.collinear_band),
                         _vel(vx), _vel(vy),
                         REACH_BOX_GAIN * _pos_x(bx), REACH_BOX_GAIN * _pos_y(by)], dtype=np.float32)


class TransferEnv(GantryEnv):
    """Carry the grasped box to the goal (paper §3.2, Eq. 4, Algorithm 2, SPEC §2.3)."""

    task, obs_dim, act_dim = "transfer", 6, 2
    option_keys = ("box", "goal", "world")
    option_hint = " (transfer starts at the collinear pose over the box: no 'start')"

    def _setup(self, options):
        if "world" in options:        # chained evaluation: adopt a world holding the box
            world = options["world"]
            if set(options) - {"world", "goal"} or "goal" not in options:
                raise ValueError("with 'world', give exactly 'world' and 'goal'")
            if not isinstance(world, W.World) or not world.holding:
                raise ValueError("the adopted world must hold the box with both fingers")
            self.goal = _point("goal", options["goal"], 2)
            self.world = world
            world.finger_target = 0.0     # keep squeezing with the grip force
        else:
            config = self._config(options)
            self.goal = config["goal"]
            # the collinear pose over the box, then the scripted grasp (paper §3.2, SPEC §4)
            box = config["box"]
            self.world = W.World(box[:2], box, opening=W.OPENING_MAX)
            if self.world.overlaps_box():
                raise ValueError(f"the open gripper overlaps the box at {box}")
            if not self.world.grasp():
                raise RuntimeError(f"the scripted grasp failed for the box at {box}")
        self.world.lost_grip_steps = 0
        self._grip_ref = self._in_grip()

    def _in_grip(self):
        """Box pose relative to the grasp point (the gantry does not rotate)."""
        (gx, gy), (bx, by, angle) = self.world.grasp_xy, self.world.box_pose
        return bx - gx, by - gy, angle

    def _measure(self):
        gx, gy = self.world.grasp_xy
        return math.hypot(self.goal[0] - gx, self.goal[1] - gy)

    def _reward(self, d0, d1):
        r = self.rewards
        if d1 <= r.d_th:                                       # Algorithm 2: D(t) <= d_th
            return r.R_goal, True, "goal"
        if self.world.lost_grip_steps >= r.drop_steps:         # Algorithm 2: s_c, SPEC §2.3
            return r.R_col, True, "drop"
        if W.moved_beyond(self._grip_ref, self._in_grip(), r.knock_shift, r.knock_turn):
            return r.R_col, True, "collision"                  # Algorithm 2: T_h <= T_th (slip)
        return r.am * (d0 - d1), False, None                   # Algorithm 2, else branch

    def _observe(self):
        w = self.world
        (gx, gy), (bx, by, _) = w.grasp_xy, w.box_pose
        vx, vy = w.velocity
        return np.array([_dist(self._m), math.atan2(self.goal[1] - gy, self.goal[0] - gx) / math.pi,
                         _vel(vx), _vel(vy), _pos_x(bx), _pos_y(by)], dtype=np.float32)  # Eq. 4


class EndToEndEnv(GantryEnv):
    """Reach, grasp and carry in one policy (paper §5.3, Eq. 5, Eq. 6)."""

    task, obs_dim, act_dim = "end_to_end", 7, 3

    def _setup(self, options):
        config = self._config(options)
        self.goal = config["goal"]
        self.world = W.World(config["start"], config["box"], opening=W.OPENING_MAX)
        if self.world.overlaps_box():
            raise ValueError(f"the gripper at {config['start']} overlaps the box at {config['box']}")
        self._box_ref = self.world.box_pose    # knock reference: start pose, then last held pose

    def _act(self, a):
        self.world.finger_target = 0.5 * (a[2] + 1.0) * W.OPENING_MAX   # g = (a_g + 1) / 2 * 42.5 mm
        self.world.step(a[0], a[1])

    def _measure(self):
        w = self.world
        (gx, gy), (bx, by, _) = w.grasp_xy, w.box_pose
        if w.holding:
            self._box_ref = w.box_pose
        return math.hypot(bx - gx, by - gy), math.hypot(self.goal[0] - bx, self.goal[1] - by)

    def _reward(self, prev, cur):
        r, w = self.rewards, self.world
        (r_dis0, b_dis0), (r_dis1, b_dis1) = prev, cur
        if b_dis1 <= r.d_th and w.holding:                     # Eq. 6, case 1: B_dis <= d_th & s_c
            return r.R_goal, True, "goal"
        if r_dis1 <= r.d_th:                                   # Eq. 6, case 2: R_dis <= d_th
            return r.am * (b_dis0 - b_dis1), False, None
        if not w.holding and W.moved_beyond(self._box_ref, w.box_pose, r.knock_shift, r.knock_turn):
            return r.R_col, True, "collision"                  # Eq. 6, case 3: T_h <= T_th
        return r.am * (r_dis0 - r_dis1), False, None           # Eq. 6, otherwise

    def _observe(self):
        w = self.world
        (gx, gy), (bx, by, _) = w.grasp_xy, w.box_pose
        r_dis, b_dis = self._m
        return np.array([_dist(r_dis), math.atan2(by - gy, bx - gx) / math.pi,    # Eq. 5
                         _dist(b_dis), math.atan2(self.goal[1] - by, self.goal[0] - bx) / math.pi,
                         _pos_x(gx), _pos_y(gy), _vel(w.velocity[1])], dtype=np.float32)


def env_settings(task):
    """What shapes an env of task besides the code: the reward constants it reads (those of
    REACH_ONLY for reach alone), time limit and (reach) the box gain. Training checkpoints
    record it, so one made under others is not resumed, and a change to a reach constant
    leaves the other tasks' checkpoints."""
    check_task(task)
    rewards = asdict(RewardConfig())
    if task != "reach":
        for name in REACH_ONLY:
            del rewards[name]
    settings = {"rewards": rewards, "max_episode_steps": MAX_EPISODE_STEPS[task]}
    if task == "reach":
        settings["reach_box_gain"] = REACH_BOX_GAIN
    return settings


ENVS = {"reach": ReachEnv, "transfer": TransferEnv, "end_to_end": EndToEndEnv}


def make_env(task, seed=None, **config):
    """The environment for task ("reach", "transfer", "end_to_end"). config may set any
    RewardConfig field (e.g. R_goal=50) and max_episode_steps."""
    check_task(task)
    reward_keys = {f.name for f in fields(RewardConfig)}
    unknown = set(config) - reward_keys - {"max_episode_steps"}
    if unknown:
        raise ValueError(f"unknown config {sorted(unknown)}; valid: max_episode_steps, "
                         f"{', '.join(sorted(reward_keys))}")
    steps = config.get("max_episode_steps")
    if steps is not None and (not isinstance(steps, int) or steps < 1):
        raise ValueError(f"max_episode_steps must be a positive int, got {steps!r}")
    rewards = replace(RewardConfig(), **{k: v for k, v in config.items() if k in reward_keys})
    return ENVS[task](seed=seed, rewards=rewards,
                      max_episode_steps=config.get("max_episode_steps"))

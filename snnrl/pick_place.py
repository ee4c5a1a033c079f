"""Pick and place learned end to end (beyond the paper, design §16): one policy, Eq. 6's
task and 3-D action, an observation that shows the gripper, potential-based shaping, and
a scripted demonstrator whose states training episodes may restart from.

The paper's end-to-end scheme (§5.3, Eq. 5, Eq. 6) failed (Fig. 11), and so does
snnrl's `end_to_end` task, kept as it is. `end_to_end_learned` departs from it in the
observation and the reward here, and in its training (snnrl.demo_ddpg); the world, the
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

Geometry as in snnrl.tasks: g the grasp point, b the box centre, G the goal for the box,
s(d) = sign(d) dist(|d|) the signed log compression of snnrl.env.

| obs | value                                   | normalisation                       |
|-----|-----------------------------------------|-------------------------------------|
| 0,1 | b_x - g_x, b_y - g_y (Eq. 3 with signs) | s                                   |
| 2   | half-opening of the fingers             | 2 g / 42.5 mm - 1                   |
| 3,4 | contact left, right (§3.2's sensors)    | +1 touching, -1 not                 |
| 5   | c (Eq. 2)                               | tanh(2c / abs(l - r) / 5 mm), as reach |
| 6,7 | G_x - b_x, G_y - b_y (Eq. 5's B_dis, B_dir as offsets) | s                    |
| 8,9 | u_x, u_y (gripper)                      | vel                                 |

Reward, Eq. 6 in the order written (snnrl.tasks.EndToEndEnv), plus the shaping term:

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

from snnrl.env import GantryEnv, angle, dist, pos_x, pos_y, vel
from snnrl.world import BOX_SIZE, CONTROL_DT, MAX_SPEED, OPENING_MAX, clip, moved_beyond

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

class PickPlaceEnv(GantryEnv):
    """Reach, grasp and carry in one policy with the gripper observed (module docstring).
    `shaping` and `observation` are class settings: an ablation subclasses (design §16)."""

    task, obs_dim, act_dim = "end_to_end_learned", 10, 3
    obs_names = ("dx", "dy", "opening", "contact_l", "contact_r", "c", "Gx-bx", "Gy-by", "u_x", "u_y")
    max_episode_steps_default = 400              # end_to_end's
    ignored_rewards = ("am_x", "am_y", "gamma", "far_edge")   # reach's (tasks.REACH_ONLY)
    option_keys = ("start", "box", "goal", "handover")
    option_hint = " (handover: steps the scripted demonstrator acts first)"
    shaping = DEFAULT_SHAPING
    observation = "gripper"                      # the table above, or "eq5": Eq. 5's 7 values

    def __init__(self, rewards, seed=None, max_episode_steps=None):
        if self.observation == "eq5":
            self.obs_dim, self.obs_names = 7, ("R_dis", "R_dir", "B_dis", "B_dir", "p_x", "p_y", "u")
        elif self.observation != "gripper":
            raise ValueError(f"unknown observation {self.observation!r}; valid: gripper, eq5")
        self.extra_settings = {"shaping": asdict(self.shaping), "observation": self.observation}
        super().__init__(rewards, seed, max_episode_steps)

    def _setup(self, options):
        handover = int(options.pop("handover", 0))
        if handover < 0:
            raise ValueError(f"handover must be >= 0 steps, got {handover}")
        self._open_world(options)
        self._box_ref = self.world.box_pose   # knock reference: start pose, then last held pose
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
            self._open_world({"start": self._start, "box": self._box0, "goal": self.goal})
            self._box_ref = self.world.box_pose
        self._steps = 0                       # the time limit counts from the handover

    def _open_world(self, options):
        super()._open_world(options)
        self._start, self._box0 = tuple(self.world.grasp_xy), tuple(self.world.box_pose)

    def _act(self, a):
        self.world.finger_target = 0.5 * (a[2] + 1.0) * OPENING_MAX   # g = (a_g + 1) / 2 * 42.5 mm
        self.world.step(a[0], a[1])

    def _measure(self):
        """(R_dis, B_dis, Phi) (Eq. 5, 6); a held box moves the knock reference."""
        w, s = self.world, self.shaping
        (gx, gy), (bx, by, _) = w.grasp_xy, w.box_pose
        if w.holding:
            self._box_ref = w.box_pose
        r_dis, b_dis = math.hypot(bx - gx, by - gy), math.hypot(self.goal[0] - bx, self.goal[1] - by)
        over = abs(bx - gx) < 0.5 * BOX_SIZE and 0.0 < gy - by < HOVER + 0.02
        phi = (s.w_reach * (1.0 - dist(r_dis))
               + s.w_open * (w.opening >= OPEN_ENOUGH and over)
               + (s.w_hold + s.w_carry * (1.0 - dist(b_dis))) * w.holding)
        return r_dis, b_dis, phi

    def _reward(self, before, after):
        r, w, gamma = self.rewards, self.world, self.shaping.gamma
        (r_dis0, b_dis0, phi0), (r_dis1, b_dis1, phi1) = before, after
        if b_dis1 <= r.d_th and w.holding:                     # Eq. 6, case 1: B_dis <= d_th & s_c
            return r.R_goal - phi0, True, "goal"               # Phi(terminal) = 0
        if r_dis1 <= r.d_th:                                   # Eq. 6, case 2: R_dis <= d_th
            return r.am * (b_dis0 - b_dis1) + gamma * phi1 - phi0, False, None
        if not w.holding and moved_beyond(self._box_ref, w.box_pose, r.knock_shift, r.knock_turn):
            return r.R_col - phi0, True, "collision"           # Eq. 6, case 3: T_h <= T_th
        return r.am * (r_dis0 - r_dis1) + gamma * phi1 - phi0, False, None   # Eq. 6, otherwise

    def _observe(self):
        w = self.world
        (gx, gy), (bx, by, _) = w.grasp_xy, w.box_pose
        if self.observation == "eq5":                            # Eq. 5, as EndToEndEnv
            r_dis, b_dis = self.measured[:2]
            return np.array([dist(r_dis), angle(by - gy, bx - gx), dist(b_dis),
                             angle(self.goal[1] - by, self.goal[0] - bx),
                             pos_x(gx), pos_y(gy), vel(w.velocity[1])], dtype=np.float32)
        line_dist = 2.0 * self.collinearity / self.finger_span if self.finger_span > 1e-9 else abs(by - gy)
        vx, vy = w.velocity
        return np.array([signed(bx - gx), signed(by - gy),
                         clip(2.0 * w.opening / OPENING_MAX - 1.0, -1.0, 1.0),
                         1.0 if w.contact[0] else -1.0, 1.0 if w.contact[1] else -1.0,
                         math.tanh(line_dist / self.rewards.collinear_band),
                         signed(self.goal[0] - bx), signed(self.goal[1] - by),
                         vel(vx), vel(vy)], dtype=np.float32)

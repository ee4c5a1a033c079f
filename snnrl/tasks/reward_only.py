"""Pick and place learned end to end from the reward alone (beyond the paper, design §17):
end_to_end_learned's environment without its demonstrator, and a training scheme
(`RewardScheme`) in which no scripted controller acts, is cloned or is restarted from.

`RewardOnlyEnv` is PickPlaceEnv (its observation, Eq. 6 and its potential-based shaping;
the world, the action, the knock, the goal and the 400-step limit of end_to_end) with:

- no restart along a demonstration: the "handover" option is not one of its options;
- `reset(options={"grasped": True})`: the gripper at the box, closed on it by the world's
  own grasp (World.grasp, §3.2's) before the episode starts: a state of the environment
  (HER's grasped start, Andrychowicz et al. 2017). A start at the box's (x, y) without it
  is the open fingers around the box;
- each step's info["sensed"] = (before, after): what the reward read of the two states
  that does not depend on the goal (`Sensed`), so that `reward_at` gives the reward at any
  other goal, Eq. 6's goal case and the knock included, and `relabel` the transition as
  it would have been under that goal (hindsight relabelling, snnrl.her_ddpg).

Reward at a goal G, from Sensed before and after (PickPlaceEnv's, case for case):

    B_dis = |G - b|,  Phi = phi_free + w_carry [s_c] (1 - dist(B_dis))
    B_dis(t) <= d_th and s_c          -> R_goal - Phi(s), terminated, event "goal"
    R_dis(t) <= d_th                  -> am (B_dis(t-1) - B_dis(t))     + F
    knocked (box moved, not held)     -> R_col - Phi(s),  terminated, event "collision"
    otherwise                            am (R_dis(t-1) - R_dis(t))     + F
    F = gamma Phi(s') - Phi(s)

Evaluation never uses a grasped start: the arm starts up and away, the box on the table.
"""

import math
from collections import namedtuple
from dataclasses import asdict, dataclass, replace

import numpy as np

from snnrl.env import angle, dist
from snnrl.exploration import EntropyNoise, FingerNoise, ParameterNoise
from snnrl.tasks.pick_place import PickPlaceEnv, signed, workspace_placement
from snnrl.validate import check_fields, fraction, whole
from snnrl.world import BOX_SIZE, OPENING_MAX, PAD_BELOW, X_RANGE, Y_RANGE, World, moved_beyond

EXPLORATIONS = ("action", "fingers", "parameters", "entropy")
STARTS = ("approach", "nearby")
FINGERS = 2                                  # the action's entry of the fingers' set-point (end_to_end's)
CLEAR = 0.5 * BOX_SIZE + PAD_BELOW + 0.03    # m above the box centre: the fingers' lower ends 3 cm above it

Sensed = namedtuple("Sensed", "r_dis box_x box_y holding phi_free knocked")
Sensed.__doc__ = """What a state gives the reward besides the goal: R_dis, the box's (x, y),
s_c, Phi without its goal term (w_carry's) and whether the box is knocked (moved beyond
the knock reference while not held, design §2.2)."""


class RewardOnlyEnv(PickPlaceEnv):
    """end_to_end_learned's env without the demonstrator, with grasped starts and the
    goal-free record of every step (module docstring)."""

    task = "end_to_end_reward"
    option_keys = ("start", "box", "goal", "grasped")
    option_hint = " (grasped: True starts with the box held; give no 'start' with it)"

    def _setup(self, options):
        grasped = options.pop("grasped", False)
        if not isinstance(grasped, (bool, np.bool_)):
            raise ValueError(f"grasped must be True or False, got {grasped!r}")
        if grasped and "start" in options:
            raise ValueError("a grasped start is at the box: give 'box' and 'goal', not 'start'")
        self._grasped, self._sensed = bool(grasped), None
        super()._setup(options)

    def _handover(self, k):
        raise RuntimeError(f"{self.task} has no demonstrator to hand over from")

    def _open_world(self, options):
        """PickPlaceEnv's world, or (grasped) the gripper at the box, closed on it."""
        if not self._grasped:
            return super()._open_world(options)
        config = self._config(options)
        box, self.goal = config["box"], config["goal"]
        self.world = World(box[:2], box, opening=OPENING_MAX)   # the open fingers around the box
        if self.world.overlaps_box():
            raise ValueError(f"the open gripper overlaps the box at {box}")
        if not self.world.grasp():
            raise RuntimeError(f"the grasp failed for the box at {box}")
        self._start, self._box0 = tuple(self.world.grasp_xy), tuple(self.world.box_pose)

    def _measure(self):
        """Sensed (PickPlaceEnv's measurement without its goal)."""
        r_dis, b_dis, phi = super()._measure()      # moves the knock reference while held
        w, r = self.world, self.rewards
        carry = self.shaping.w_carry * (1.0 - dist(b_dis)) * w.holding
        knocked = not w.holding and moved_beyond(self._box_ref, w.box_pose, r.knock_shift, r.knock_turn)
        return Sensed(r_dis, w.box_pose[0], w.box_pose[1], w.holding, phi - carry, knocked)

    def reward_at(self, before, after, goal):
        """(reward, terminated, event) of the step from Sensed before to after at `goal`."""
        r, s = self.rewards, self.shaping
        b_dis0 = math.hypot(goal[0] - before.box_x, goal[1] - before.box_y)
        b_dis1 = math.hypot(goal[0] - after.box_x, goal[1] - after.box_y)
        phi0 = before.phi_free + s.w_carry * (1.0 - dist(b_dis0)) * before.holding
        phi1 = after.phi_free + s.w_carry * (1.0 - dist(b_dis1)) * after.holding
        if b_dis1 <= r.d_th and after.holding:                 # Eq. 6, case 1
            return r.R_goal - phi0, True, "goal"
        if after.r_dis <= r.d_th:                              # Eq. 6, case 2
            base = r.am * (b_dis0 - b_dis1)
        elif after.knocked:                                    # Eq. 6, case 3
            return r.R_col - phi0, True, "collision"
        else:                                                  # Eq. 6, otherwise
            base = r.am * (before.r_dis - after.r_dis)
        return base + s.gamma * phi1 - phi0, False, None

    def _reward(self, before, after):
        self._sensed = (before, after)
        return self.reward_at(before, after, self.goal)

    def _info(self, event, success):
        return {**super()._info(event, success), "sensed": self._sensed}

    @staticmethod
    def achieved(sensed):
        """The goal a step reached: the box's (x, y) after it."""
        after = sensed[1]
        return after.box_x, after.box_y

    def relabel(self, obs, next_obs, sensed, goal):
        """The transition (obs, next_obs, its Sensed pair) as it would have been at `goal`:
        (obs, next_obs, reward, terminated)."""
        before, after = sensed
        reward, terminated, _ = self.reward_at(before, after, goal)
        return self._with_goal(obs, before, goal), self._with_goal(next_obs, after, goal), reward, terminated

    def _with_goal(self, obs, sensed, goal):
        """obs with its goal entries (the table's 6, 7; Eq. 5's 2, 3) at `goal`."""
        obs = np.array(obs, np.float32)
        gx, gy = goal[0] - sensed.box_x, goal[1] - sensed.box_y
        if self.observation == "eq5":
            obs[2], obs[3] = dist(math.hypot(gx, gy)), angle(gy, gx)
        else:
            obs[6], obs[7] = signed(gx), signed(gy)
        return obs


# ---- the training scheme: from the reward alone (design §17) -------------------------------

@dataclass(frozen=True)
class RewardScheme:
    """The levers of end_to_end_reward's training (design §17); a Task's `scheme`
    (snnrl.registry.Scheme). No scripted controller anywhere: every start is a state of
    the environment, every action the agent's. Levers off: the agent's own learner on the
    placements."""

    her_k: int = 4
    """relabelled copies of every transition, HER's "future" goals (0: no relabelling)"""
    held: float = 0.25
    """share of episodes that start with the box held (a grasped start)"""
    between: float = 0.15
    """share of episodes that start with the open fingers around the box"""
    curriculum: bool = True
    """the other episodes start on the approach from the box to the placement's start (up
    clear of the box, then across: `along_approach`), at a fraction `level` of the way that
    grows as they succeed (Florensa et al. 2017); False: at the placement's start"""
    level_up: float = 0.05
    """how far the level moves away from the box after a curriculum episode that succeeded"""
    level_down: float = 0.02
    """... and back towards it after one that failed: a staircase whose level settles where
    about level_down / (level_up + level_down) of the episodes succeed (2/7: inside Florensa et
    al.'s band of 0.1 to 0.9)"""
    warmup_steps: int = 200
    """uniformly random actions before the first update, in place of DDPGConfig.warmup_steps
    (random actions around the box knock it within a few steps; None: DDPG's)"""
    workspace: float = 0.5
    """share of episodes placed over the whole workspace (DemoScheme's)"""
    starts: str = "approach"
    """where the curriculum's episodes start: "approach", on the approach at `level`;
    "nearby", at a start grown by a random walk from one that succeeded (`NearbyStarts`)"""
    exploration: str = "action"
    """how the learner explores past its warm-up: "action", its noise on every action entry;
    "fingers", that noise on the fingers' set-point only; "parameters", adaptive
    parameter-space noise; "entropy", that noise scaled per state by a network trained with
    an entropy bonus (snnrl.exploration)"""

    def __post_init__(self):
        share = (lambda v: isinstance(v, (int, float)) and 0.0 <= v <= 1.0, "a number in [0, 1]")
        check_fields(self, {
            "her_k": (whole, "an integer >= 0"), "held": share, "between": share, "workspace": share,
            "curriculum": (lambda v: isinstance(v, bool), "True or False"),
            "level_up": (fraction, "in (0, 1]"), "level_down": (share[0], share[1]),
            "warmup_steps": (lambda v: v is None or whole(v), "an integer >= 0 or None"),
            "exploration": (lambda v: v in EXPLORATIONS, f"one of {', '.join(EXPLORATIONS)}"),
            "starts": (lambda v: v in STARTS, f"one of {', '.join(STARTS)}")})
        check_fields(self, {"between": (lambda v: self.held + v <= 1.0,
                                        f"at most 1 - held ({1.0 - self.held:g})")})

    def settings(self):
        """The fields, but an exploration or starts at its default (later fields, recorded
        only when they are not, so the checkpoints made before them stay valid)."""
        fields = asdict(self)
        for name, default in (("exploration", "action"), ("starts", "approach")):
            if fields[name] == default:
                del fields[name]
        return fields

    def begin(self, task, seed):
        """The per-training state: its own random stream, so the agent's stay as they are."""
        return RewardTraining(self, task, np.random.default_rng([seed, 0x5eed]))


class RewardTraining:
    """One training's starts and curriculum (snnrl.registry.SchemeRun)."""

    def __init__(self, scheme, task, rng):
        self.scheme, self.task, self.rng = scheme, task, rng
        self.level = 0.0 if scheme.curriculum else 1.0
        self.levels, self.kind = [], None      # the level after each curriculum episode
        self.nearby = NearbyStarts(rng.spawn(1)[0]) if scheme.starts == "nearby" else None

    def learner(self, algorithm, actor, obs_dim, act_dim, protocol, rng, update_every):
        """The algorithm's relabelling learner (its own learner without relabelling)."""
        if self.scheme.warmup_steps is not None:
            protocol = replace(protocol, ddpg=replace(protocol.ddpg, warmup_steps=self.scheme.warmup_steps))
        if not self.scheme.her_k:
            return self.exploring(algorithm.build(actor, obs_dim, act_dim, protocol, rng, update_every))
        if algorithm.relabelling is None:
            raise ValueError(f"task {self.task.name!r} relabels goals; the algorithm {algorithm.name!r} "
                             f"has no relabelling learner (Algorithm.relabelling)")
        env = self.task.env()
        return self.exploring(algorithm.relabelling(actor, obs_dim, act_dim, protocol, rng, update_every,
                                                    relabel=env.relabel, achieved=env.achieved,
                                                    k=self.scheme.her_k))

    def exploring(self, learner):
        """The learner, acting as the scheme's `exploration` says (snnrl.exploration)."""
        if self.scheme.exploration == "fingers":
            return FingerNoise(learner, dims=(FINGERS,))
        if self.scheme.exploration == "parameters":    # a stream of its own: the starts' stay as they are
            return ParameterNoise(learner, self.rng.spawn(1)[0])
        if self.scheme.exploration == "entropy":
            return EntropyNoise(learner, self.rng.spawn(1)[0])
        return learner

    def start(self, options):
        """The episode's reset options: over the workspace, `workspace` of them; held,
        `held`; the fingers around the box, `between`; the others on the curriculum."""
        s, rng = self.scheme, self.rng
        if s.workspace and rng.random() < s.workspace:
            options = workspace_placement(self.task, rng)
        u, box = rng.random(), options["box"]
        self.kind = "held" if u < s.held else "between" if u < s.held + s.between else "curriculum"
        if self.kind == "held":
            return {"box": box, "goal": options["goal"], "grasped": True}
        if self.kind == "between":
            return {**options, "start": box[:2]}
        if self.nearby is not None and s.curriculum:
            return {**options, "start": self.nearby.draw(box)}
        if self.level >= 1.0:
            return options
        return {**options, "start": along_approach(box, options["start"], self.level)}

    def end(self, info):
        """After each curriculum episode: the level moves away on success, back on failure."""
        s = self.scheme
        if self.kind != "curriculum" or not s.curriculum:
            return
        if self.nearby is not None:
            self.nearby.record(bool(info["success"]))
            self.level = self.nearby.level()
            self.levels.append(self.level)
            return
        step = s.level_up if info["success"] else -s.level_down
        self.level = min(1.0, max(0.0, round(self.level + step, 9)))
        self.levels.append(self.level)


def along_approach(box, start, level):
    """The point a fraction `level` of the way along the approach from the box's centre to
    `start`: straight up to CLEAR above the box, then straight to the start; from a start
    lower than that, the straight line, lifted to CLEAR where a finger would be inside the
    box. Geometry of the state space, no controller's path."""
    (bx, by), (sx, sy) = box[:2], start
    top = by + CLEAR
    if sy < top:                                          # a start low beside the box
        x, y = bx + level * (sx - bx), by + level * (sy - by)
        return (x, top) if World((x, y), box, opening=OPENING_MAX).overlaps_box() else (x, y)
    across = math.hypot(sx - bx, sy - top)
    d = level * (CLEAR + across)
    if d <= CLEAR:
        return bx, by + d
    f = (d - CLEAR) / across
    return bx + f * (sx - bx), top + f * (sy - top)


class NearbyStarts:
    """The reverse curriculum of Florensa et al. 2017 (Algorithm 1) over the grasp point's
    start relative to the box: new starts are random walks (`walk_steps` steps of N(0,
    walk_std^2) per axis, "Brownian motion" in the state space) from a start whose episode
    succeeded, a share `replay` of the starts is one of those old successes, and only starts
    where the open gripper does not overlap the box and lies on the rails are drawn. Their
    "good starts" are those with success in [0.1, 0.9] over several rollouts; one rollout per
    start here, so a success makes a start good. The first good start is the box's centre:
    the open fingers around the box."""

    def __init__(self, rng, walk_steps=10, walk_std=0.02, replay=0.3, pool=100):
        self.rng, self.walk_steps, self.walk_std, self.replay, self.pool = rng, walk_steps, walk_std, replay, pool
        self.good, self.old, self.last = [(0.0, 0.0)], [(0.0, 0.0)], None

    def draw(self, box):
        """A start (x, y) for the box at `box` (a new one's offset kept for `record`)."""
        rng, (bx, by) = self.rng, box[:2]
        for _ in range(100):
            replayed = rng.random() < self.replay
            if replayed:
                dx, dy = self.old[rng.integers(len(self.old))]
            else:
                dx, dy = self.good[rng.integers(len(self.good))]
                dx, dy = np.array([dx, dy]) + rng.normal(0.0, self.walk_std, (self.walk_steps, 2)).sum(axis=0)
            x, y = bx + float(dx), by + float(dy)
            if (X_RANGE[0] <= x <= X_RANGE[1] and Y_RANGE[0] <= y <= Y_RANGE[1]
                    and not World((x, y), box, opening=OPENING_MAX).overlaps_box()):
                self.last = None if replayed else (float(dx), float(dy))
                return x, y
        self.last = None
        return bx, by

    def record(self, success):
        """The last drawn start, a new one, joins the good (the newest `pool` of them) and the
        old on success; a replayed old start is in both already."""
        if success and self.last is not None:
            self.good = (self.good + [self.last])[-self.pool:]
            self.old.append(self.last)

    def level(self):
        """The median distance of the good starts from the box, m."""
        return float(np.median([math.hypot(dx, dy) for dx, dy in self.good]))

"""Where a task is set up (design §7, §2.9): the making of placements.

A placement is the reset options of one configuration of a task: "start" (the grasp
point), "box" (x, y, yaw) and "goal"; a task whose gripper starts at the box (transfer:
the box already grasped at the collinear pose) has no "start". Each task declares its
own training placements in snnrl.tasks; this module samples placements over the
workspace, draws a task's 10 evaluation environments and its generalisation set once
from fixed seeds and the task's own random stream, makes the low starts that break ties
between training checks, and jitters every trial.
"""

import math

import numpy as np

from snnrl.world import X_RANGE, Y_RANGE, clip

BOX_REGION = ((-0.40, 0.40), (0.05, 0.55))   # where placements put the box
GOAL_REGION = ((-0.40, 0.40), (0.05, 0.65))
START_X = (-0.43, 0.43)                      # room for the ±10 mm start jitter
START_Y_MAX = 0.68
START_ABOVE = 0.10          # the grasp point starts at least this far above the box
GOAL_MIN_DIST = 0.15        # goals at least this far from the box, m
EVAL_SEED = 20230207        # evaluation environments are sampled once from this seed
EVAL_SIZE = 10              # evaluation environments per task (§4.1, §4.2)
EVAL_SEPARATION = 0.05      # evaluation boxes at least this far from training boxes, m
# Generalisation (design §13): the 10 evaluation environments are a small sample of the
# task, so the best-check actors also meet placements drawn over the whole workspace
# from a seed of their own (not the evaluation, tuning or validation seeds).
GENERALISATION_SEED = 20231303
GENERALISATION_SIZE = 100
# Placements over the workspace that a training checks on (end_to_end_learned's
# tie-breaking checks, design §16) are drawn from a seed of their own, every box
# EVAL_SEPARATION from each evaluation box.
WORKSPACE_SEED = 20231118
# Low starts over the training boxes: the gripper started lower, at the same x, this far
# above the box. Nothing trains on them; they only break ties among the checks that share
# the best training-environment success (design §6, experiments.check_order): many checks
# score 1.00 there, and the weights behind them differ where the start is low
# (docs/tuning.md#checkpoint-selection).
LOW_START_HEIGHTS = (0.12, 0.18, 0.25)


def sample(rng, with_start=True, **fixed):
    """A random placement over the reachable workspace, with a gripper start unless
    `with_start` is False; keys in fixed ("start", "box", "goal") are kept. Box yaw is 0: yaw
    varies through `jitter`."""
    (bx0, bx1), (by0, by1) = BOX_REGION
    box = fixed.get("box") or (_mm(rng.uniform(bx0, bx1)), _mm(rng.uniform(by0, by1)), 0.0)
    placement = {"box": tuple(float(v) for v in box)}
    if with_start:
        # the gripper starts above the box with room for the fingers (design §7)
        y_lo = min(placement["box"][1] + START_ABOVE, START_Y_MAX)
        xy = fixed.get("start") or (_mm(rng.uniform(*START_X)), _mm(rng.uniform(y_lo, START_Y_MAX)))
        placement["start"] = tuple(float(v) for v in xy)
    goal = fixed.get("goal")
    while goal is None:
        goal = (_mm(rng.uniform(*GOAL_REGION[0])), _mm(rng.uniform(*GOAL_REGION[1])))
        if math.dist(goal, placement["box"][:2]) < GOAL_MIN_DIST:
            goal = None
    placement["goal"] = tuple(float(v) for v in goal)
    return {key: placement[key] for key in ("start", "box", "goal") if key in placement}


def _mm(v):
    """Sampled coordinates are whole millimetres, so placements print readably."""
    return round(float(v), 3)


def sample_away(rng, n, others, with_start=True):
    """n placements drawn by `sample`, each box at least EVAL_SEPARATION from every box of
    the placements `others`."""
    boxes = [p["box"][:2] for p in others]
    placements = []
    while len(placements) < n:
        placement = sample(rng, with_start)
        if min(math.dist(placement["box"][:2], b) for b in boxes) >= EVAL_SEPARATION:
            placements.append(placement)
    return tuple(placements)


def evaluation_set(stream, train, with_start=True, n=EVAL_SIZE):
    """n evaluation placements drawn from EVAL_SEED and a task's random `stream`, each box
    at least EVAL_SEPARATION from every training box."""
    return sample_away(np.random.default_rng([EVAL_SEED, stream]), n, train, with_start)


def workspace_set(stream, n, evaluation, with_start=True):
    """n placements over the workspace for a training's checks, from WORKSPACE_SEED and a
    task's random `stream`, each box at least EVAL_SEPARATION from every box of `evaluation`."""
    return sample_away(np.random.default_rng([WORKSPACE_SEED, stream]), n, evaluation, with_start)


def generalisation_set(stream, taken, with_start=True, n=GENERALISATION_SIZE):
    """n placements over the whole workspace from GENERALISATION_SEED and a task's random
    `stream`, none of them one of `taken` (its training and evaluation placements)."""
    rng = np.random.default_rng([GENERALISATION_SEED, stream])
    placements = []
    while len(placements) < n:
        placement = sample(rng, with_start)
        if placement not in taken and placement not in placements:
            placements.append(placement)
    return tuple(placements)


def low_starts(train, heights=LOW_START_HEIGHTS):
    """The training placements with the gripper started `heights` above the box, same x."""
    return tuple({**p, "start": (p["start"][0], p["box"][1] + h)} for p in train for h in heights)


def is_low_start(placement):
    """A start low for how far it is to the side of the box (D_y < D_x / 2), the approach
    the two training starts do not show (docs/tuning.md#checkpoint-selection)."""
    (sx, sy), (bx, by) = placement["start"], placement["box"][:2]
    return abs(by - sy) < abs(bx - sx) / 2


def jitter(placement, rng):
    """Per-trial variation (design §2.9): the gripper start by U(±10 mm) per axis, the box
    by U(±5 mm) per axis and U(±0.05 rad) in yaw; the goal is kept. Returns a new dict."""
    out = dict(placement)
    if "start" in placement:
        x, y = placement["start"]
        out["start"] = (clip(x + rng.uniform(-0.01, 0.01), *X_RANGE),
                        clip(y + rng.uniform(-0.01, 0.01), *Y_RANGE))
    x, y, yaw = placement["box"]
    out["box"] = (x + rng.uniform(-0.005, 0.005), y + rng.uniform(-0.005, 0.005),
                  yaw + rng.uniform(-0.05, 0.05))
    return out

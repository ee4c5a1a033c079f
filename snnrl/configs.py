"""Where the tasks are set up (SPEC §7, §2.9): the training configurations, the low
starts that break ties between training checks (SPEC §6), the 10 evaluation
configurations per task sampled once from a fixed seed, and the per-trial jitter.

A configuration is a dict usable as `reset` options: reach and end_to_end ones have
"start" (grasp point), "box" (x, y, yaw) and "goal"; reach ignores the goal (it is
where the chained evaluation carries the box); transfer starts with the box grasped at
the collinear pose, so it has "box" and "goal" only.
"""

import math

import numpy as np

from snnrl.world import X_RANGE, Y_RANGE, clip

TASKS = ("reach", "transfer", "end_to_end")


def check_task(task):
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; valid tasks: {', '.join(TASKS)}")


BOX_REGION = ((-0.40, 0.40), (0.05, 0.55))   # where configurations put the box
GOAL_REGION = ((-0.40, 0.40), (0.05, 0.65))
START_X = (-0.43, 0.43)                      # room for the ±10 mm start jitter
START_Y_MAX = 0.68
START_ABOVE = 0.10          # the grasp point starts at least this far above the box
GOAL_MIN_DIST = 0.15        # goals at least this far from the box, m
EVAL_SEED = 20230207        # evaluation environments are sampled once from this seed
EVAL_SEPARATION = 0.05      # evaluation boxes at least this far from training boxes, m

TRAIN_CONFIGS = {
    # Two starts at opposite table edges, boxes A and B in the lower half (SPEC §7); the
    # paper does not place the boxes. Both approaches are steep: a training does not learn
    # the low approach reliably from a shallower box B (docs/tuning.md#training-box-b).
    "reach": [
        {"start": (-0.40, 0.65), "box": (0.15, 0.20, 0.0), "goal": (-0.25, 0.45)},
        {"start": (0.40, 0.65), "box": (-0.15, 0.25, 0.0), "goal": (0.25, 0.45)},
    ],
    # four box / goal pairs, crossing the table
    "transfer": [
        {"box": (-0.30, 0.15, 0.0), "goal": (0.25, 0.50)},
        {"box": (0.30, 0.15, 0.0), "goal": (-0.25, 0.50)},
        {"box": (-0.25, 0.50, 0.0), "goal": (0.30, 0.20)},
        {"box": (0.25, 0.50, 0.0), "goal": (-0.30, 0.20)},
    ],
    "end_to_end": [
        {"start": (-0.40, 0.65), "box": (-0.15, 0.20, 0.0), "goal": (0.25, 0.45)},
        {"start": (0.40, 0.65), "box": (0.15, 0.20, 0.0), "goal": (-0.25, 0.45)},
        {"start": (-0.40, 0.65), "box": (0.20, 0.35, 0.0), "goal": (-0.20, 0.10)},
        {"start": (0.40, 0.65), "box": (-0.20, 0.35, 0.0), "goal": (0.20, 0.10)},
    ],
}


# Low starts over the training boxes: the training configurations with the gripper started
# lower, at the same x, 0.12, 0.18 and 0.25 m above the box. Nothing trains on them; they
# only break ties among the checks that share the best training-environment success (SPEC
# §6, experiments.check_order): many checks score 1.00 there, and the weights behind them
# differ where the start is low (docs/tuning.md#checkpoint-selection). Reach only: transfer
# has no gripper start, and end_to_end fails anyway.
LOW_START_HEIGHTS = (0.12, 0.18, 0.25)
LOW_STARTS = {
    "reach": [{**c, "start": (c["start"][0], c["box"][1] + h)}
              for c in TRAIN_CONFIGS["reach"] for h in LOW_START_HEIGHTS],
    "transfer": [],
    "end_to_end": [],
}


def sample_config(task, rng, **fixed):
    """A random configuration for task over the reachable workspace; keys in fixed
    ("start", "box", "goal") are kept. Box yaw is 0: yaw varies through `jitter`."""
    check_task(task)
    (bx0, bx1), (by0, by1) = BOX_REGION
    box = fixed.get("box") or (_mm(rng.uniform(bx0, bx1)), _mm(rng.uniform(by0, by1)), 0.0)
    config = {"box": tuple(float(v) for v in box)}
    if task != "transfer":
        # the gripper starts above the box with room for the fingers (SPEC §7)
        y_lo = min(config["box"][1] + START_ABOVE, START_Y_MAX)
        start = fixed.get("start") or (_mm(rng.uniform(*START_X)), _mm(rng.uniform(y_lo, START_Y_MAX)))
        config["start"] = tuple(float(v) for v in start)
    goal = fixed.get("goal")
    while goal is None:
        goal = (_mm(rng.uniform(*GOAL_REGION[0])), _mm(rng.uniform(*GOAL_REGION[1])))
        if math.dist(goal, config["box"][:2]) < GOAL_MIN_DIST:
            goal = None
    config["goal"] = tuple(float(v) for v in goal)
    return {key: config[key] for key in ("start", "box", "goal") if key in config}


def _mm(v):
    """Sampled coordinates are whole millimetres, so configurations print readably."""
    return round(float(v), 3)


def _sample_eval(task, n=10):
    """n evaluation configurations from EVAL_SEED, disjoint from the training ones."""
    rng = np.random.default_rng([EVAL_SEED, TASKS.index(task)])
    train_boxes = [c["box"][:2] for c in TRAIN_CONFIGS[task]]
    configs = []
    while len(configs) < n:
        config = sample_config(task, rng)
        if min(math.dist(config["box"][:2], b) for b in train_boxes) >= EVAL_SEPARATION:
            configs.append(config)
    return configs


EVAL_CONFIGS = {task: _sample_eval(task) for task in TASKS}

# Generalisation (SPEC §13): the 10 evaluation environments are a small sample of the
# task, so the best-check actors also meet 100 configurations drawn over the whole
# workspace from a seed of their own (not the evaluation, tuning or validation seeds).
GENERALISATION_SEED = 20231303
GENERALISATION_SIZE = 100


def is_low_start(config):
    """A start low for how far it is to the side of the box (D_y < D_x / 2), the approach
    the two training starts do not show (docs/tuning.md#checkpoint-selection)."""
    (sx, sy), (bx, by) = config["start"], config["box"][:2]
    return abs(by - sy) < abs(bx - sx) / 2


def _sample_generalisation(task, n=GENERALISATION_SIZE):
    rng = np.random.default_rng([GENERALISATION_SEED, TASKS.index(task)])
    taken = TRAIN_CONFIGS[task] + EVAL_CONFIGS[task]
    configs = []
    while len(configs) < n:
        config = sample_config(task, rng)
        if config not in taken and config not in configs:
            configs.append(config)
    return configs


GENERALISATION_CONFIGS = {task: _sample_generalisation(task) for task in ("reach", "transfer")}


def jitter(config, rng):
    """Per-trial variation (SPEC §2.9): the gripper start by U(±10 mm) per axis, the box
    by U(±5 mm) per axis and U(±0.05 rad) in yaw; the goal is kept. Returns a new dict."""
    out = dict(config)
    if "start" in config:
        x, y = config["start"]
        out["start"] = (clip(x + rng.uniform(-0.01, 0.01), *X_RANGE),
                        clip(y + rng.uniform(-0.01, 0.01), *Y_RANGE))
    x, y, yaw = config["box"]
    out["box"] = (x + rng.uniform(-0.005, 0.005), y + rng.uniform(-0.005, 0.005),
                  yaw + rng.uniform(-0.05, 0.05))
    return out

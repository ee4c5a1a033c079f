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

from snnrl import world as W

TASKS = ("reach", "transfer", "end_to_end")


def check_task(task):
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; valid tasks: {', '.join(TASKS)}")


def _clip(v, lo, hi):
    return lo if v < lo else hi if v > hi else v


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
    # paper does not place the boxes. Both approaches are steep (D_y / D_x 0.45 / 0.55 and
    # 0.40 / 0.55), and hybrid reach fails starts that are low for how far they are to the
    # side. Moving box B so that training meets such a start was measured on tuning seeds
    # 3-14 (hybrid, best check, 5 trials each on 30 validation configurations, seed 777 /
    # on 20 with D_y < D_x / 2, seed 778; none of them an evaluation configuration):
    #   B here                     0.97 / 0.85  (low start per seed 0.65 to 1.00)
    #   B (-0.22, 0.34), 0.31/0.62 0.88 / 0.76  (8 seeds 0.96 to 1.00; seeds 7, 9, 10, 14
    #                                            0.18, 0.62, 0.08, 0.36)
    #   the same with RewardConfig's clearance fall from episode 60
    #                              0.94 / 0.83  (seeds 7 and 10 0.29, 0.24)
    #   B (-0.40, 0.29), seeds 3-6 0.82 / 0.53
    #   A (0.24, 0.31) too (both shallow), seeds 3-6, 8: 0.92 / 0.76 (here 0.98 / 0.82)
    # A shallow box B teaches the low approach where a training learns it, but trainings do
    # not learn it reliably, so B stays here. Exploring starts instead (Sutton and Barto
    # §5.3, tried outside the code): half the training episodes began with 1 to 12 steps of
    # one held uniform random action, so that training meets low starts. Seeds 3-7 and 9
    # (the six that finished), validation / low start 0.98 / 0.95 (low start per seed 0.76
    # 0.93 0.99 1.00 1.00 1.00) against 0.99 / 0.97 (1.00 0.96 0.97 1.00 1.00 0.86) without,
    # both with the tie-break below: not adopted.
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
# lower, at the same x, 0.12, 0.18 and 0.25 m above the box (D_y / D_x 0.22 to 0.45; the
# training starts have 0.82 and 0.73). Nothing trains on them. They only break ties among
# the checks that share the best training-environment success (SPEC §6, experiments.train):
# most trainings score 1.00 there at many checks, and the weights behind those checks differ
# where the start is low. Measured on tuning seeds 3-14, hybrid, with DDPGConfig.tau 0.005
# (the default then; 0.01 came after, measured with this rule): every check's weights scored
# afterwards on the 20 low-start tuning configurations and the 30 validation ones of
# tasks.RewardConfig's table (none of them here or an evaluation one), 2 trials / 1 trial:
#   ties to the later check (the rule before)   low start 0.85, validation 0.975
#   ties to the better check on these 6 starts  low start 0.94, validation 0.983
# (per seed, low start: 0.80 0.95 0.75 0.95 0.88 0.68 0.78 1.00 0.80 1.00 1.00 0.65 against
#  0.80 0.95 0.97 0.95 1.00 0.95 1.00 1.00 0.95 1.00 1.00 0.65). Ties broken on success or
# time over 10 trials of the training environments themselves: 0.85 and 0.59. Seeds 3 and 14
# learn no low approach at any check. Then with this rule in train(), 5 trials each as in
# RewardConfig's table: validation 0.99, low start 0.94 (0.79 0.96 0.97 0.95 0.99 0.99 1.00
# 0.99 0.99 0.96 1.00 0.65), against 0.97 / 0.85 there. The measurements in TRAIN_CONFIGS
# above, tasks.RewardConfig, ddpg.DDPGConfig and experiments.Protocol came before this rule:
# their "best check" broke ties to the later check. Reach only: transfer has no gripper
# start, and end_to_end fails anyway.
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


def jitter(config, rng):
    """Per-trial variation (SPEC §2.9): the gripper start by U(±10 mm) per axis, the box
    by U(±5 mm) per axis and U(±0.05 rad) in yaw; the goal is kept. Returns a new dict."""
    out = dict(config)
    if "start" in config:
        x, y = config["start"]
        out["start"] = (_clip(x + rng.uniform(-0.01, 0.01), *W.X_RANGE),
                        _clip(y + rng.uniform(-0.01, 0.01), *W.Y_RANGE))
    x, y, yaw = config["box"]
    out["box"] = (x + rng.uniform(-0.005, 0.005), y + rng.uniform(-0.005, 0.005),
                  yaw + rng.uniform(-0.05, 0.05))
    return out

"""The task catalogue (design §4, §11): every task a run knows, declared once each
(snnrl.registry.Task), and `make_env`, which builds a task's environment.

    env = make_env("reach", seed=0)
    obs, info = env.reset(seed=0, options={"start": (x, y), "box": (x, y, yaw)})
    obs, reward, terminated, truncated, info = env.step(action)

The paper's three envs (reach §3.1, transfer §3.2, end_to_end §5.3) are in
snnrl.tasks.paper; end-to-end learned from demonstrations (design §16), its env and its
training scheme, in snnrl.tasks.pick_place; end-to-end learned from the reward alone
(design §17) in snnrl.tasks.reward_only. A declaration holds a task's environment,
training placements, evaluation environments, trials, update cadence, table, figures
and random stream; `make_env` and everything else read the declarations. Each env owns
the reward constants it reads (its `Rewards`), so a change to one voids only the
checkpoints of the tasks that read it.
"""

from dataclasses import asdict, fields

from snnrl import placements
from snnrl.registry import TASKS, Figure, Task, register, task_of, trained_tasks  # noqa: F401 (TASKS: read here)
from snnrl.tasks.paper import EndToEndEnv, ReachEnv, TransferEnv  # noqa: F401 (the envs: public names)
from snnrl.tasks.pick_place import DemoScheme, PickPlaceEnv
from snnrl.tasks.reward_only import RewardOnlyEnv, RewardScheme


def env_settings(task):
    """What shapes an env of task besides the code: the reward constants it reads, its time
    limit and its extra settings (reach: the box gain). Training checkpoints record it, so
    one made under others is not resumed, and a change to one task's constant leaves the
    other tasks' checkpoints."""
    env = _env_class(task)
    return {"rewards": asdict(env.Rewards()), "max_episode_steps": env.max_episode_steps_default,
            **env.extra_settings}


def _env_class(task):
    declared = task_of(task)
    if not declared.trained:
        raise ValueError(f"task {task!r} is an evaluation of {', '.join(declared.chain)}, not an "
                         f"environment; environments: {', '.join(trained_tasks())}")
    return declared.env


def sample_placement(task, rng, **fixed):
    """A random placement of task over the workspace (placements.sample); keys in fixed
    ("start", "box", "goal") are kept."""
    return placements.sample(rng, task_of(task).has_start, **fixed)


def make_env(task, seed=None, **config):
    """The environment for task (e.g. "reach", "transfer", "end_to_end"). config may set any
    of the task's reward constants (its env's Rewards fields, e.g. R_goal=50) and
    max_episode_steps."""
    env = _env_class(task)
    reward_keys = {f.name for f in fields(env.Rewards)}
    unknown = set(config) - reward_keys - {"max_episode_steps"}
    if unknown:
        raise ValueError(f"unknown config {sorted(unknown)} for {task}; valid: max_episode_steps, "
                         f"{', '.join(sorted(reward_keys))}")
    steps = config.get("max_episode_steps")
    if steps is not None and (not isinstance(steps, int) or isinstance(steps, bool) or steps < 1):
        raise ValueError(f"max_episode_steps must be a positive int, got {steps!r}")
    rewards = env.Rewards(**{k: v for k, v in config.items() if k in reward_keys})
    return env(rewards, seed=seed, max_episode_steps=steps)


# ---- the tasks of the paper (and the chained evaluation beyond it) ------------------------

REACH_TRAIN = (
    # Two starts at opposite table edges, boxes A and B in the lower half (design §7); the
    # paper does not place the boxes. Both approaches are steep: a training does not learn
    # the low approach reliably from a shallower box B (docs/tuning.md#training-box-b). The
    # goal is where the chained evaluation carries the box.
    {"start": (-0.40, 0.65), "box": (0.15, 0.20, 0.0), "goal": (-0.25, 0.45)},
    {"start": (0.40, 0.65), "box": (-0.15, 0.25, 0.0), "goal": (0.25, 0.45)},
)
REACH = register(Task(
    "reach", ReachEnv, stream=0, train=REACH_TRAIN, low_starts=placements.low_starts(REACH_TRAIN),
    trials=50, generalise=True, plain=True, fixed_point=True, energy=True, lean=True, caption="Table 1, box reach",
    paper={"hybrid": {"success": (0.974, 0.040), "time": (1.710, 0.380)},
           "ddpg": {"success": (0.582, 0.039), "time": (0.650, 0.020)}},
    figures=(Figure("elliptical", "fig3_elliptical.png", "Fig. 3: the elliptical (x-first) approach, "
                    "hybrid DDPG", "hybrid"),
             Figure("success_bars", "fig5_reach_success.png", "Fig. 5: box reach, success per environment"),
             Figure("time_bars", "fig6_reach_time.png", "Fig. 6: box reach, execution time per environment"),
             Figure("heatmaps", "fig7_reach_heatmaps.png", "Fig. 7: box reach, hybrid DDPG, visited "
                    "positions", "hybrid", {"desired": "x_first"})),
    views=True, gym_id="snnrl/Reach-v0", training_cost=2.0))
TRANSFER = register(Task(
    "transfer", TransferEnv, stream=1, trials=17, generalise=True, plain=True, fixed_point=True, lean=True,
    train=(  # four box / goal pairs, crossing the table
        {"box": (-0.30, 0.15, 0.0), "goal": (0.25, 0.50)},
        {"box": (0.30, 0.15, 0.0), "goal": (-0.25, 0.50)},
        {"box": (-0.25, 0.50, 0.0), "goal": (0.30, 0.20)},
        {"box": (0.25, 0.50, 0.0), "goal": (-0.30, 0.20)},
    ), caption="Table 2, box transfer",
    paper={"hybrid": {"success": (0.780, 0.039), "time": (1.140, 0.630)},
           "ddpg": {"success": (0.480, 0.270), "time": (1.170, 0.830)}},
    figures=(Figure("success_bars", "fig8_transfer_success.png", "Fig. 8: box transfer, success per environment"),
             Figure("time_bars", "fig9_transfer_time.png", "Fig. 9: box transfer, execution time per environment"),
             Figure("heatmaps", "fig10_transfer_heatmaps.png", "Fig. 10: box transfer, hybrid DDPG, visited "
                    "positions", "hybrid", {"desired": "straight"})),
    views=True, gym_id="snnrl/Transfer-v0", training_cost=1.0))
END_TO_END = register(Task(
    "end_to_end", EndToEndEnv, stream=2, trials=50,
    # its failing episodes run to the time limit (docs/tuning.md#updates-per-step)
    update_every=16,
    train=(
        {"start": (-0.40, 0.65), "box": (-0.15, 0.20, 0.0), "goal": (0.25, 0.45)},
        {"start": (0.40, 0.65), "box": (0.15, 0.20, 0.0), "goal": (-0.25, 0.45)},
        {"start": (-0.40, 0.65), "box": (0.20, 0.35, 0.0), "goal": (-0.20, 0.10)},
        {"start": (0.40, 0.65), "box": (-0.20, 0.35, 0.0), "goal": (0.20, 0.10)},
    ), caption="End-to-end (§5.3; the paper reports that it fails, Fig. 11)",
    figures=(Figure("end_to_end", "fig11_end_to_end.png", "Fig. 11: end-to-end learning, hybrid DDPG",
                    "hybrid"),),
    gym_id="snnrl/EndToEnd-v0", training_cost=3.0))
CHAINED = register(Task(
    "chained", chain=("reach", "transfer"), stream=3, trials=50, evaluation=REACH.evaluation, fixed_point=True,
    lean=True,
    caption="Chained reach → scripted grasp → transfer (beyond the paper)", views=True))

# ---- beyond the paper: end-to-end learned from demonstrations (design §16) -------------------

END_TO_END_LEARNED = register(Task(
    "end_to_end_learned", PickPlaceEnv, stream=4, trials=END_TO_END.trials, train=END_TO_END.train,
    evaluation=END_TO_END.evaluation, generalise=True, update_every=4, scheme=DemoScheme(),
    # ties between checks broken over the workspace, the placements DemoScheme.workspace trains on
    low_starts=placements.workspace_set(4, 8, END_TO_END.evaluation),
    table="end_to_end", row="learned (design §16)",
    figures=(Figure("end_to_end", "fig11_end_to_end_learned.png", "End-to-end learned (beyond the paper), "
                    "hybrid DDPG", "hybrid"),), views=True, training_cost=3.0))

# ---- beyond the paper: end-to-end learned from the reward alone (design §17) -----------------

END_TO_END_REWARD = register(Task(
    "end_to_end_reward", RewardOnlyEnv, stream=5, trials=END_TO_END.trials, train=END_TO_END.train,
    # no tie-breaking placements: the checks of a policy that fails run to the time limit, and
    # the budget is end_to_end_learned's twice (docs/tuning.md#end-to-end-from-the-reward-alone)
    evaluation=END_TO_END.evaluation, generalise=True, update_every=4, scheme=RewardScheme(),
    table="end_to_end", row="reward only (design §17)",
    figures=(Figure("end_to_end", "fig11_end_to_end_reward.png", "End-to-end from the reward alone "
                    "(beyond the paper), hybrid DDPG", "hybrid"),), views=True, training_cost=3.0))

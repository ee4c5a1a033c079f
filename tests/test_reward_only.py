"""end_to_end_reward: the relabelled reward is the env's own at the relabelled goal (the goal
case and the knock included), HER's future goals, the grasped and between-fingers starts
are physical states, the curriculum, no demonstrator anywhere in the training, bad
settings refused, and the task in reproduce.py's outputs."""

import json
from dataclasses import replace

import numpy as np
import pytest

import snnrl.demo_ddpg
import snnrl.tasks.pick_place as pp
from snnrl.agents import DDPG_ALGORITHM
from snnrl.ddpg import DDPGConfig
from snnrl.experiments import Protocol, make_actor, train
from snnrl.her_ddpg import HerDDPG
from snnrl.placements import jitter
from snnrl.registry import Algorithm
from snnrl.tasks import TASKS, make_env
from snnrl.tasks.reward_only import RewardOnlyEnv, RewardScheme
from snnrl.world import BOX_SIZE

TASK = TASKS["end_to_end_reward"]
BOX, GOAL = (0.05, 0.25, 0.02), (-0.2, 0.5)
# close on the box between the open fingers, carry it, let go, push it sideways: a knock
ACTIONS = [(0, 0, -1)] * 8 + [(0.6, 0.4, -1)] * 10 + [(0, 0, 1)] * 6 + [(1, 0, 1)] * 20


def episode(env, options, actions):
    """[(obs, action, reward, next_obs, terminated, info)] until the episode ends."""
    obs, _ = env.reset(options=options)
    out = []
    for a in actions:
        next_obs, reward, terminated, truncated, info = env.step(np.array(a, float))
        out.append((obs, a, reward, next_obs, terminated, info))
        obs = next_obs
        if terminated or truncated:
            return out
    return out


def small_protocol(episodes=1):
    return Protocol(episodes_per_env=episodes, actor_hidden=(16,), timesteps=2,
                    ddpg=DDPGConfig(critic_hidden=(16,), batch_size=8, warmup_steps=8))


def test_relabelled_reward_is_end_to_end_learneds_reward_at_that_goal():
    """Each transition relabelled to a goal equals the step of end_to_end_learned's env
    (PickPlaceEnv, Eq. 6 and its shaping) run with that goal and the same actions: the goal
    does not move the physics, so the worlds are the same step for step."""
    options = {"start": BOX[:2], "box": BOX, "goal": GOAL}
    steps = episode(make_env("end_to_end_reward"), options, ACTIONS)
    assert steps[-1][5]["event"] == "collision"
    relabeller = TASK.env()
    goals = [RewardOnlyEnv.achieved(s[5]["sensed"]) for s in steps[3::4]] + [GOAL, (0.3, 0.1)]
    events = []
    for goal in goals:
        reference = episode(make_env("end_to_end_learned"), {**options, "goal": goal}, ACTIONS)
        for (obs, _, _, next_obs, _, info), ref in zip(steps, reference):
            o, o2, reward, terminated = relabeller.relabel(obs, next_obs, info["sensed"], goal)
            np.testing.assert_allclose(o, ref[0], atol=1e-6)
            np.testing.assert_allclose(o2, ref[3], atol=1e-6)
            assert reward == pytest.approx(ref[2], abs=1e-9) and terminated == ref[4]
        events.append(reference[-1][5]["event"])
    assert "goal" in events and "collision" in events          # both terminal cases compared


def test_the_replay_stores_each_transition_k_times_with_a_future_goal():
    env, k = make_env("end_to_end_reward"), 3
    steps = episode(env, {"box": BOX, "goal": GOAL, "grasped": True}, [(0.6, 0.4, -1)] * 12)
    achieved = [RewardOnlyEnv.achieved(s[5]["sensed"]) for s in steps]
    seen = []

    def relabel(obs, next_obs, sensed, goal):
        seen.append((achieved.index(RewardOnlyEnv.achieved(sensed)), achieved.index(goal)))
        return env.relabel(obs, next_obs, sensed, goal)

    learner = HerDDPG(make_actor("ddpg", 10, 3, small_protocol(), np.random.default_rng(0)), 10, 3,
                      small_protocol().ddpg, np.random.default_rng(0), relabel=relabel,
                      achieved=RewardOnlyEnv.achieved, k=k)
    for i, (obs, a, reward, next_obs, terminated, info) in enumerate(steps):
        learner.observe(obs, np.array(a, np.float32), reward, next_obs, terminated, i == len(steps) - 1, info=info)
    assert len(learner.buffer) == (1 + k) * len(steps) and learner.relabelled == k * len(steps)
    assert len(seen) == k * len(steps) and all(f >= t for t, f in seen)
    assert len({f for t, f in seen if t == 0}) > 1                  # goals drawn, not one fixed


def test_grasped_and_between_starts_are_physical_states():
    env = make_env("end_to_end_reward")
    for box in ((0.05, 0.25, 0.02), (-0.3, 0.1, -0.05), (0.35, 0.5, 0.0)):
        obs, _ = env.reset(options={"box": box, "goal": GOAL, "grasped": True})
        w = env.world
        assert w.holding and w.penetration() < 0.002 and obs[3] == obs[4] == 1.0
        assert np.hypot(w.box_pose[0] - box[0], w.box_pose[1] - box[1]) < 0.005
        for _ in range(3):                   # held still and closed: held, not knocked
            _, _, terminated, _, info = env.step(np.array([0.0, 0.0, -1.0]))
            assert w.holding and not terminated and not info["sensed"][1].knocked
        env.reset(options={"start": box[:2], "box": box, "goal": GOAL})
        w = env.world
        assert not w.overlaps_box() and w.contact == (False, False)
        assert w.left_xy[0] < box[0] - 0.5 * BOX_SIZE < box[0] + 0.5 * BOX_SIZE < w.right_xy[0]
    with pytest.raises(ValueError, match="not 'start'"):
        env.reset(options={"start": (0.0, 0.6), "box": BOX, "goal": GOAL, "grasped": True})
    with pytest.raises(ValueError, match="grasped must be True or False"):
        env.reset(options={"box": BOX, "goal": GOAL, "grasped": "yes"})


def test_every_start_of_the_scheme_is_a_state_the_env_accepts_and_the_curriculum_moves_on():
    run = TASK.scheme.begin(TASK, 3)
    env, rng, kinds = make_env("end_to_end_reward"), np.random.default_rng(1), []
    for k in range(30):
        options = run.start(jitter(TASK.train[k % 4], rng))
        env.reset(options=options)                       # raises on an overlapping start
        assert not env.world.overlaps_box() or env.world.holding
        kinds.append(run.kind)
        run.end({"success": True})
    assert {"held", "between", "curriculum"} <= set(kinds)
    assert 0.0 < run.level <= 1.0 and run.levels == sorted(run.levels)   # success: moving away
    failing = TASK.scheme.begin(TASK, 3)
    for k in range(40):
        failing.start(jitter(TASK.train[k % 4], rng))
        failing.end({"success": False})
    assert failing.level == 0.0 and failing.levels       # no success: the starts stay near


def test_no_demonstrator_is_reachable_from_the_scheme(monkeypatch):
    def scripted(*args, **kwargs):
        raise AssertionError("a scripted controller was called in end_to_end_reward's training")
    for name in ("demo_action", "demo_length", "fill_demos"):
        monkeypatch.setattr(pp, name, scripted)
    monkeypatch.setattr(snnrl.demo_ddpg.DemoDDPG, "__init__", scripted)
    monkeypatch.setitem(TASKS, TASK.name, replace(TASK, scheme=replace(TASK.scheme, warmup_steps=8)))
    result = train("end_to_end_reward", "ddpg", 3, small_protocol(episodes=3))
    assert result["updates"] > 0 and len(result["curve"]["event"]) == 12
    run = TASK.scheme.begin(TASK, 0)
    learner = run.learner(DDPG_ALGORITHM, make_actor("ddpg", 10, 3, small_protocol(), np.random.default_rng(0)),
                          10, 3, small_protocol(), np.random.default_rng(0), 4)
    assert type(learner) is HerDDPG
    with pytest.raises(ValueError, match="unknown reset options"):
        make_env("end_to_end_reward").reset(options={"box": BOX, "goal": GOAL, "handover": 5})


@pytest.mark.parametrize("field, value", [("her_k", -1), ("her_k", 1.5), ("held", 1.5), ("between", -0.1),
                                          ("curriculum", "yes"), ("level_up", 0.0), ("level_down", -0.1),
                                          ("warmup_steps", -5), ("workspace", 1.1)])
def test_bad_settings_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        RewardScheme(**{field: value})


def test_bad_shares_learners_and_algorithms_are_refused():
    with pytest.raises(ValueError, match="between"):
        RewardScheme(held=0.6, between=0.6)
    actor = make_actor("ddpg", 10, 3, small_protocol(), np.random.default_rng(0))
    with pytest.raises(ValueError, match="k "):
        HerDDPG(actor, 10, 3, k=-1, relabel=print, achieved=print)
    with pytest.raises(ValueError, match="relabel"):
        HerDDPG(actor, 10, 3, k=2)
    learner = HerDDPG(actor, 10, 3, k=2, relabel=print, achieved=print)
    with pytest.raises(ValueError, match="sensed"):
        learner.observe(np.zeros(10, np.float32), np.zeros(3, np.float32), 0.0, np.zeros(10, np.float32), False)
    bare = Algorithm("bare", DDPG_ALGORITHM.build)
    with pytest.raises(ValueError, match="no relabelling learner"):
        TASK.scheme.begin(TASK, 0).learner(bare, actor, 10, 3, small_protocol(), np.random.default_rng(0), 4)


def test_levers_off_is_the_agents_own_learner_on_the_placements():
    off = RewardScheme(her_k=0, held=0.0, between=0.0, curriculum=False, workspace=0.0).begin(TASK, 0)
    learner = off.learner(DDPG_ALGORITHM, make_actor("ddpg", 10, 3, small_protocol(), np.random.default_rng(0)),
                          10, 3, small_protocol(), np.random.default_rng(0), 4)
    assert type(learner).__name__ == "DDPG" and off.start(TASK.train[0]) == TASK.train[0]


def test_the_task_is_evaluated_as_end_to_end():
    e2e = TASKS["end_to_end"]
    assert TASK.evaluation == e2e.evaluation and TASK.trials == e2e.trials and TASK.train == e2e.train
    assert TASK.max_episode_steps == e2e.max_episode_steps and TASK.generalise and TASK.table == "end_to_end"


def test_the_diagnosis_runs_with_a_lever_and_scores():
    from test_pick_place import run_script
    done = run_script("e2e_diagnosis.py", "--task", "end_to_end_reward", "--agent", "ddpg", "--seeds", "3",
                      "--episodes", "1", "--block", "4", "--trials", "1", "--lever", '{"her_k": 2, "held": 0.5}')
    assert done.returncode == 0, done.stderr[-2000:]
    row = [line for line in done.stdout.splitlines() if line.startswith("| 1-4 |")][-1].split("|")
    assert abs(float(row[5]) + float(row[6]) + float(row[7]) - 1.0) < 0.011   # goal, knock, timeout shares
    assert '{"her_k": 2, "held": 0.5}' in done.stdout and "validation / low start, 1 trials" in done.stdout
    assert "learning curve: 4: " in done.stdout and "of one core" in done.stdout


def test_the_task_is_in_reproduces_outputs(tiny_run):
    out, stdout = tiny_run
    metrics = json.loads((out / "metrics.json").read_text())
    learned = metrics["end_to_end_learned"]
    for agent in ("hybrid", "ddpg"):
        entry = metrics["end_to_end_reward"][agent]
        assert set(entry) == set(learned[agent])
        assert len(entry["per_env_success"]) == 10 and len(entry["seed_success"]) == 1
        assert set(metrics["generalisation"]["end_to_end_reward"][agent]) == set(
            metrics["generalisation"]["end_to_end_learned"][agent])
        assert (out / f"episode_end_to_end_reward_{agent}.gif").stat().st_size > 0
    assert set(metrics["comparison"]["end_to_end_reward"]) == set(metrics["comparison"]["end_to_end_learned"])
    assert (out / "fig11_end_to_end_reward.png").stat().st_size > 0
    report = (out / "REPORT.md").read_text()
    assert "| snnrl, reward only (design §17) |" in report and "[end_to_end_reward ddpg seed 0]" in stdout


def test_the_diagnosis_places_entropy_noise_by_the_grasp_point_s_distance_from_the_box():
    """e2e_diagnosis.noise_summary decodes the distance from obs 0, 1 (snnrl.env.dist
    inverted): states 2 cm and 20 cm from the box fall in the near and the far band."""
    import importlib.util
    from pathlib import Path
    from snnrl.env import dist
    from snnrl.exploration import EntropyNoise
    from snnrl.experiments import make_agent
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "e2e_diagnosis.py"
    spec = importlib.util.spec_from_file_location("e2e_diagnosis", path)
    diagnosis = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(diagnosis)
    learner = make_agent("end_to_end_reward", "ddpg", Protocol(), np.random.default_rng(0))
    obs = np.zeros((30, learner.obs_dim), np.float32)
    obs[:10, 0], obs[10:, 1] = dist(0.02), -dist(0.2)          # 2 cm beside, 20 cm below
    for o in obs:
        learner.buffer.add(o, np.zeros(learner.act_dim, np.float32), 0.0, o, False)
    noisy = EntropyNoise(learner, np.random.default_rng(1))
    noisy._step()
    line = diagnosis.noise_summary(noisy)
    assert "at 0-3 cm (10 states)" in line and "none at 3-10 cm" in line and "at 10-inf cm (20 states)" in line
    assert "over 1 steps" in line


def test_nearby_starts_grow_by_random_walks_from_the_starts_that_succeeded():
    """NearbyStarts (Florensa et al.'s reverse curriculum): the first start is the box's
    centre; a start that failed seeds nothing, one that succeeded seeds the next walks; every
    start drawn is on the rails and clear of the box."""
    from snnrl.tasks.reward_only import NearbyStarts
    from snnrl.world import OPENING_MAX, X_RANGE, Y_RANGE, World
    box = (0.1, 0.2, 0.0)
    starts = NearbyStarts(np.random.default_rng(0), replay=0.0)
    for _ in range(20):                                     # failures: the pool stays the centre
        starts.draw(box)
        starts.record(False)
    assert starts.good == [(0.0, 0.0)] and starts.level() == 0.0
    for _ in range(40):
        x, y = starts.draw(box)
        assert X_RANGE[0] <= x <= X_RANGE[1] and Y_RANGE[0] <= y <= Y_RANGE[1]
        assert not World((x, y), box, opening=OPENING_MAX).overlaps_box()
        assert starts.last == pytest.approx((x - box[0], y - box[1]))
        starts.record(True)
    assert len(starts.good) == 41 and starts.level() > 0.05   # the successes moved the pool out
    replayed = NearbyStarts(np.random.default_rng(1), replay=1.0)
    assert replayed.draw(box) == (box[0], box[1])           # only old successes: the centre
    replayed.record(True)
    assert replayed.good == [(0.0, 0.0)]                    # not added twice


def test_the_scheme_starts_its_curriculum_episodes_nearby_when_told():
    run = RewardScheme(starts="nearby", held=0.0, between=0.0, workspace=0.0).begin(TASK, seed=0)
    options = {"start": (0.3, 0.6), "box": (0.0, 0.2, 0.0), "goal": (0.2, 0.2)}
    first = run.start(dict(options))
    assert run.kind == "curriculum" and first["start"] != options["start"]
    run.end({"success": True})
    assert run.nearby.good[-1] == pytest.approx((first["start"][0], first["start"][1] - 0.2))
    assert RewardScheme(starts="nearby").settings()["starts"] == "nearby"
    assert "starts" not in RewardScheme().settings()                    # old checkpoints stay valid
    with pytest.raises(ValueError, match="starts must be one of approach, nearby"):
        RewardScheme(starts="far")

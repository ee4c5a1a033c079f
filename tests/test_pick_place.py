"""end_to_end_learned: the environment's API, the demonstrator, restarts along it, the
shaping's telescoping sum, the Q-filtered BC loss (its gradient and its pull on either
actor), the pretraining and the critic warm-up, the placements over the workspace, and a
short training's determinism through experiments.train."""

import math
from dataclasses import replace

import numpy as np
import pytest

from gradcheck import check_grad
from snnrl.ddpg import DDPGConfig
from snnrl.autograd import Tensor
from snnrl.demo_ddpg import DemoDDPG, bc_loss
from snnrl.experiments import Protocol, evaluate, make_actor, summarise, train
from snnrl.placements import jitter
from snnrl.agents import DDPG_ALGORITHM
from snnrl.tasks import TASKS, make_env
import snnrl.tasks.pick_place as pp
from snnrl.tasks.pick_place import DEFAULT_SHAPING, PickPlaceEnv, Shaping, demo_action, workspace_placement

TASK = TASKS["end_to_end_learned"]
INFO_KEYS = {"gripper_xy", "box_xy", "box_angle", "goal_xy", "opening", "contact", "collinear",
             "success", "event", "time"}


def demo_episode(env, options):
    obs, info = env.reset(options=options)
    total, steps = 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(demo_action(env.world, env.goal))
        assert obs.dtype == np.float32 and obs.shape == (env.obs_dim,) and np.all(np.abs(obs) <= 1)
        assert isinstance(reward, float) and isinstance(terminated, bool) and isinstance(truncated, bool)
        total, steps = total + reward, steps + 1
        if terminated or truncated:
            return total, steps, info


class Eq5Env(PickPlaceEnv):
    observation = "eq5"


@pytest.mark.parametrize("env_class", [PickPlaceEnv, Eq5Env])
def test_demonstrator_succeeds_on_training_placements(env_class):
    env = env_class()
    rng = np.random.default_rng(0)
    for config in TASK.train:
        _, steps, info = demo_episode(env, jitter(config, rng))
        assert info["success"] and info["event"] == "goal" and steps < 80
        assert set(info) == INFO_KEYS


def test_declaration_shares_end_to_end_evaluation():
    e2e = TASKS["end_to_end"]
    assert TASK.evaluation == e2e.evaluation and TASK.trials == e2e.trials and TASK.train == e2e.train
    assert TASK.table == "end_to_end" and TASK.row and len(TASK.generalisation) > 0
    assert TASK.stream not in [t.stream for t in TASKS.values() if t.name != TASK.name]


def test_reset_refuses_bad_options():
    with pytest.raises(ValueError, match="handover"):
        make_env(TASK.name).reset(options={"hand": 3})
    with pytest.raises(ValueError, match="handover"):
        make_env(TASK.name).reset(options={**TASK.train[0], "handover": -1})


def test_handover_starts_from_the_demonstrators_state():
    config = TASK.train[0]
    a, b = make_env(TASK.name), make_env(TASK.name)
    a.reset(options=config)
    for _ in range(20):
        a.step(demo_action(a.world, a.goal))
    obs, info = b.reset(options={**config, "handover": 20})
    assert b.demo_steps == 20 and b._steps == 0 and info["time"] == 0.0
    assert info["gripper_xy"] == a.world.grasp_xy and info["box_xy"] == a.world.box_pose[:2]
    # a handover past the demonstrator's goal starts over from the placement's start
    obs, info = b.reset(options={**config, "handover": 400})
    assert b.demo_ended == "goal" and math.dist(info["gripper_xy"], config["start"]) < 1e-6


class Unshaped(PickPlaceEnv):
    shaping = Shaping()


class Shaped(PickPlaceEnv):
    shaping = Shaping(gamma=0.95, w_reach=3.0, w_open=1.0, w_hold=5.0, w_carry=4.0)


@pytest.mark.parametrize("config", [0, 1, 2, 3])
def test_shaping_is_potential_based(config):
    """Shaped minus unshaped rewards telescope: sum_t gamma^t F_t = gamma^T Phi(s_T) - Phi(s_0)
    with Phi(s_T) = 0 at the goal, so the discounted difference is -Phi(s_0) (Ng et al. 1999)."""
    plain, shaped = Unshaped(), Shaped()
    plain.reset(options=TASK.train[config])
    shaped.reset(options=TASK.train[config])
    phi0 = shaped.measured[2]
    diff, t, phis = 0.0, 0, set()
    while True:
        action = demo_action(plain.world, plain.goal)
        _, r0, done, truncated, info = plain.step(action)
        _, r1, _, _, _ = shaped.step(action)
        phis.add(round(shaped.measured[2], 3))
        diff += 0.95 ** t * (r1 - r0)
        t += 1
        if done or truncated:
            break
    assert info["success"] and len(phis) > 10         # the potential moved along the way
    assert diff == pytest.approx(-phi0, abs=1e-6)


def test_bc_loss_gradient():
    rng = np.random.default_rng(3)
    labels = rng.uniform(-1, 1, (6, 3))
    keep = (rng.random(6) > 0.4).astype(np.float64)
    check_grad(lambda a: bc_loss(a, labels, keep), rng.uniform(-1, 1, (6, 3)))
    a = rng.uniform(-1, 1, (6, 3))
    expected = np.mean(((a - labels) ** 2).sum(axis=1) * keep)
    assert float(bc_loss(Tensor(a), labels, keep).data) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("agent", ["hybrid", "ddpg"])
def test_bc_loss_pulls_the_actor_to_the_labels(agent):
    """Q-filter off and a large BC weight: a few actor steps bring either actor's actions
    (the spiking one through STBP) towards the demonstrated ones."""
    rng = np.random.default_rng(1)
    actor = make_actor(agent, 10, 3, Protocol(actor_hidden=(32,)), rng)
    cfg = DDPGConfig(critic_hidden=(16,), batch_size=8, warmup_steps=0, actor_lr=3e-3, policy_delay=1)
    learner = DemoDDPG(actor, 10, 3, cfg, rng, demo_batch=16, bc_weight=100.0, q_filter=False)
    obs = rng.uniform(-1, 1, (16, 10)).astype(np.float32)
    labels = np.tile(np.array([0.5, -0.5, -1.0], np.float32), (16, 1))
    for o, a in zip(obs, labels):
        learner.add_demo(o, a, 0.0, o, False, a)
        learner.buffer.add(o, a, 0.0, o, False)
    before = np.abs(actor(obs).data - labels).mean()
    for _ in range(30):
        learner.update(*learner.buffer.sample(8, rng))
    after = np.abs(actor(obs).data - labels).mean()
    assert after < 0.7 * before and learner.bc_stats["kept"] == 1.0


def test_q_filter_keeps_exactly_the_rows_where_the_demo_is_better():
    rng = np.random.default_rng(2)
    actor = make_actor("ddpg", 10, 3, Protocol(actor_hidden=(8,)), rng)
    cfg = DDPGConfig(critic_hidden=(8,), batch_size=4, warmup_steps=0, policy_delay=1)
    learner = DemoDDPG(actor, 10, 3, cfg, rng, demo_batch=8, bc_weight=1.0, q_filter=True)
    obs = rng.uniform(-1, 1, (64, 10)).astype(np.float32)
    labels = rng.uniform(-1, 1, (64, 3)).astype(np.float32)
    critic = learner.critics[0]
    expected = critic(obs, labels).data[:, 0] > critic(obs, actor(obs).data).data[:, 0]
    assert 0 < expected.sum() < 64                 # both kinds of row occur
    learner._demo_part = (0, labels)               # every row a demonstration
    learner._actor_step(obs)
    assert learner.bc_stats["kept"] == pytest.approx(expected.mean())
    learner.q_filter = False
    learner._actor_step(obs)
    assert learner.bc_stats["kept"] == 1.0


def small_protocol():
    return Protocol(episodes_per_env=2, actor_hidden=(16,), select_every=4,
                    ddpg=DDPGConfig(critic_hidden=(16,), batch_size=16, warmup_steps=30))


def test_training_is_deterministic_and_restarts():
    """Two trainings of one seed give the same weights; the trainer filled the demo
    buffer from successful demonstrations and restarted along them."""
    a, b = (train(TASK.name, "hybrid", 3, small_protocol()) for _ in range(2))
    assert a["updates"] > 0 and len(a["curve"]["return"]) == 8
    assert all(np.array_equal(a["final_actor"][k], b["final_actor"][k]) for k in a["final_actor"])
    assert a["curve"] == b["curve"]
    training = TASK.scheme.begin(TASK, 3)
    learner = training.learner(DDPG_ALGORITHM, make_actor("ddpg", 10, 3, small_protocol(), np.random.default_rng(0)),
                               10, 3, small_protocol(), np.random.default_rng(0), 4)
    assert training.demo_success == 1.0 and len(learner.demo) > 0
    starts = [training.start(TASK.train[0]) for k in range(40)]
    assert 5 < sum("handover" in s for s in starts) < 35


def test_no_levers_is_plain_ddpg():
    training = replace(TASK.scheme, restart_prob=0.0, demo_episodes=0).begin(TASK, 0)
    learner = training.learner(DDPG_ALGORITHM, make_actor("ddpg", 10, 3, small_protocol(), np.random.default_rng(0)),
                               10, 3, small_protocol(), np.random.default_rng(0), 4)
    assert type(learner).__name__ == "DDPG" and training.start(TASK.train[0]) == TASK.train[0]


def test_evaluation_has_no_scripted_phase():
    actor = make_actor("ddpg", 10, 3, small_protocol(), np.random.default_rng(0))
    s = summarise(evaluate(TASK.name, actor, trials=1, configs=TASK.evaluation[:2]))
    assert 0.0 <= s["success_mean"] <= 1.0 and len(s["per_env_success"]) == 2


def run_script(script, *args):
    import os
    import subprocess
    import sys
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, str(root / "benchmarks" / script), *args], capture_output=True,
                          text=True, cwd=root, env=env, timeout=300)


def test_diagnosis_and_study_run(tmp_path):
    done = run_script("e2e_diagnosis.py", "--task", "end_to_end_learned", "--agent", "ddpg", "--seeds", "3",
                      "--episodes", "1", "--block", "4")
    assert done.returncode == 0, done.stderr[-2000:]
    row = [line for line in done.stdout.splitlines() if line.startswith("| 1-4 |")][-1].split("|")
    assert abs(float(row[5]) + float(row[6]) + float(row[7]) - 1.0) < 0.011   # goal, knock, timeout shares
    assert run_script("e2e_diagnosis.py", "--seeds", "0").returncode != 0        # a reported seed
    done = run_script("e2e_study.py", "--lever", "no-bc", "--agent", "ddpg", "--seeds", "3", "--quick",
                      "--episodes", "1", "--trials", "1", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr[-2000:]
    assert "end_to_end_learned:no-bc" in done.stdout and "| 3 |" in done.stdout


def test_workspace_placements_keep_away_from_the_evaluation_boxes():
    """The training over the workspace and the checks' tie-breaking placements never put a
    box within EVAL_SEPARATION of an evaluation box (before the trial's jitter of up to 5 mm
    per axis, as evaluation_set keeps them from the training boxes); both are reproducible."""
    from snnrl.placements import EVAL_SEPARATION, workspace_set
    boxes = [p["box"][:2] for p in TASK.evaluation]
    assert TASK.low_starts == workspace_set(TASK.stream, 8, TASK.evaluation)
    assert workspace_set(TASK.stream, 3, TASK.evaluation) == TASK.low_starts[:3]
    rng = np.random.default_rng(0)
    drawn = [workspace_placement(TASK, rng) for _ in range(200)] + list(TASK.low_starts)
    for p in drawn:
        assert min(math.dist(p["box"][:2], b) for b in boxes) >= EVAL_SEPARATION - 0.005 * math.sqrt(2)
        assert p["start"][1] > p["box"][1] and math.dist(p["goal"], p["box"][:2]) > 0.14
    assert len({p["box"] for p in drawn}) == len(drawn)            # not the training placements again
    training = replace(TASK.scheme, workspace=1.0, restart_prob=0.0).begin(TASK, 5)
    starts = [training.start(TASK.train[0]) for k in range(5)]
    assert all(s != TASK.train[0] and s["box"] not in [t["box"] for t in TASK.train] for s in starts)


def filled_learner(agent, critic_warmup=0):
    rng = np.random.default_rng(4)
    actor = make_actor(agent, 10, 3, Protocol(actor_hidden=(32,)), rng)
    cfg = DDPGConfig(critic_hidden=(16,), batch_size=16, warmup_steps=0, policy_delay=1)
    learner = DemoDDPG(actor, 10, 3, cfg, rng, demo_batch=8, bc_weight=10.0, critic_warmup=critic_warmup)
    obs = rng.uniform(-1, 1, (64, 10)).astype(np.float32)
    labels = np.clip(obs[:, :3] * 0.8, -1, 1).astype(np.float32)   # a policy the actor can copy
    for o, a in zip(obs, labels):
        learner.add_demo(o, a, 0.0, o, False, a)
        learner.buffer.add(o, a, 0.0, o, False)
    return learner, obs, labels


@pytest.mark.parametrize("agent", ["hybrid", "ddpg"])
def test_pretraining_clones_the_demonstrations_and_sets_the_target(agent):
    learner, obs, labels = filled_learner(agent)
    before = float(bc_loss(learner.actor(obs), labels, np.ones(64)).data)
    learner.pretrain(150, 16, 3e-3)
    after = float(bc_loss(learner.actor(obs), labels, np.ones(64)).data)
    assert after < 0.5 * before and learner.actor_opt.lr == learner.config.actor_lr
    target, actor = learner.target_actor.state_dict(), learner.actor.state_dict()
    assert all(np.array_equal(target[k].data, actor[k].data) for k in actor)


def test_critic_warmup_holds_the_actor_while_the_critics_learn():
    learner, *_ = filled_learner("ddpg", critic_warmup=3)
    actor0 = weights(learner.actor)
    critic0 = weights(learner.critics[0])
    for _ in range(3):
        learner.update(*learner.buffer.sample(16, learner.rng))
    assert all(np.array_equal(actor0[k], v.data) for k, v in learner.actor.state_dict().items())
    assert not all(np.array_equal(critic0[k], v.data) for k, v in learner.critics[0].state_dict().items())
    learner.update(*learner.buffer.sample(16, learner.rng))           # the fourth: the actor learns
    assert not all(np.array_equal(actor0[k], v.data) for k, v in learner.actor.state_dict().items())


def weights(net):
    return {k: t.data.copy() for k, t in net.state_dict().items()}


# ---- Phi, the knock and the observation, by hand ----------------------------------------

def hand_dist(d):
    return min(math.log1p(d / 0.003) / math.log1p(1.0 / 0.003), 1.0)    # snnrl.env.dist, written out


class StubWorld:
    """The world's state that _measure, _reward and _observe read, set by hand."""

    def __init__(self, grasp, box, opening=0.04, holding=False, contact=(False, False), velocity=(0.0, 0.0)):
        self.grasp_xy, self.box_pose, self.opening, self.holding = grasp, box, opening, holding
        self.contact, self.velocity = contact, velocity


def stub_env(world, goal=(0.3, 0.1)):
    env = PickPlaceEnv()
    env.reset(options=TASK.train[0])
    env.world, env.goal, env._box_ref = world, goal, world.box_pose
    return env


def test_the_default_potential_is_the_tuned_one():
    assert DEFAULT_SHAPING == Shaping(gamma=0.95, w_reach=5.0, w_open=2.0, w_hold=5.0, w_carry=10.0)
    assert PickPlaceEnv.shaping is DEFAULT_SHAPING and Shaping() == Shaping(0.95, 0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("name, world, terms", [
    # reach alone: far from the box, open, not over it
    ("reach", StubWorld((0.0, 0.30), (0.1, 0.05, 0.0)), dict(open=0, hold=0)),
    # open (30 mm >= 27 mm) over the box: |b_x - g_x| = 10 mm < 25 mm, 0 < g_y - b_y = 60 mm < 95 mm
    ("open over", StubWorld((0.01, 0.11), (0.0, 0.05, 0.0), opening=0.030), dict(open=1, hold=0)),
    ("not open enough", StubWorld((0.01, 0.11), (0.0, 0.05, 0.0), opening=0.026), dict(open=0, hold=0)),
    ("open beside", StubWorld((0.03, 0.11), (0.0, 0.05, 0.0), opening=0.030), dict(open=0, hold=0)),
    ("open too high", StubWorld((0.01, 0.15), (0.0, 0.05, 0.0), opening=0.030), dict(open=0, hold=0)),
    ("open below", StubWorld((0.01, 0.04), (0.0, 0.05, 0.0), opening=0.030), dict(open=0, hold=0)),
    ("open over, off centre", StubWorld((0.21, 0.11), (0.2, 0.05, 0.0), opening=0.030), dict(open=1, hold=0)),
    # held: hold and carry, the box 0.2 m from the goal; closed, so no open term
    ("hold and carry", StubWorld((0.1, 0.101), (0.1, 0.1, 0.0), opening=0.025, holding=True), dict(open=0, hold=1)),
])
def test_phi_term_by_term_by_hand(name, world, terms):
    env = stub_env(world, goal=(0.3, 0.1))
    (gx, gy), (bx, by, _) = world.grasp_xy, world.box_pose
    r_dis, b_dis = math.hypot(bx - gx, by - gy), math.hypot(0.3 - bx, 0.1 - by)
    phi = 5.0 * (1 - hand_dist(r_dis)) + 2.0 * terms["open"] + terms["hold"] * (5.0 + 10.0 * (1 - hand_dist(b_dis)))
    measured = env._measure()
    assert measured[:2] == pytest.approx((r_dis, b_dis), abs=1e-12)
    assert measured[2] == pytest.approx(phi, abs=1e-12), name


def test_the_rewards_branches_by_hand():
    """Eq. 6 in its order with F = gamma Phi' - Phi: the goal, the reach zone (no knock check
    there), the knock while not held, a held box moved (no knock), the otherwise case."""
    r = PickPlaceEnv.Rewards()
    start = (0.0, 0.05, 0.0)
    env = stub_env(StubWorld((0.0, 0.2), start))
    before = (0.15, 0.3, 1.5)
    env.world.box_pose = (0.01, 0.05, 0.0)                        # moved 10 mm > knock_shift 5 mm
    assert env._reward(before, (0.1, 0.2, 1.0)) == (r.R_col - 1.5, True, "collision")
    env.world.box_pose = (0.0, 0.05, 0.2)                         # turned 0.2 rad > 0.1 rad
    assert env._reward(before, (0.1, 0.2, 1.0)) == (r.R_col - 1.5, True, "collision")
    reward, done, event = env._reward(before, (0.005, 0.2, 1.0))  # R_dis <= d_th: case 2 first
    assert (done, event) == (False, None) and reward == pytest.approx(r.am * (0.3 - 0.2) + 0.95 * 1.0 - 1.5)
    env.world.holding = True                                      # held: moved is no knock
    reward, done, event = env._reward(before, (0.1, 0.2, 1.0))
    assert (done, event) == (False, None) and reward == pytest.approx(r.am * (0.15 - 0.1) + 0.95 * 1.0 - 1.5)
    assert env._reward(before, (0.1, 0.009, 1.0)) == (r.R_goal - 1.5, True, "goal")
    env.world.holding, env.world.box_pose = False, (0.004, 0.05, 0.09)   # within both limits
    reward, done, event = env._reward(before, (0.1, 0.009, 1.0))  # at the goal but not held
    assert (done, event) == (False, None) and reward == pytest.approx(r.am * (0.15 - 0.1) + 0.95 * 1.0 - 1.5)


def hand_signed(d):
    return math.copysign(hand_dist(abs(d)), d)


def test_the_observation_by_hand():
    world = StubWorld((0.02, 0.12), (0.05, 0.06, 0.0), opening=0.0340, contact=(True, False), velocity=(0.25, -0.6))
    env = stub_env(world, goal=(-0.1, 0.2))
    env.collinearity, env.finger_span = 0.001, 0.05
    expected = [hand_signed(0.03), hand_signed(-0.06), 2 * 0.034 / 0.0425 - 1, 1.0, -1.0,
                math.tanh(2 * 0.001 / 0.05 / 0.005), hand_signed(-0.15), hand_signed(0.14), 0.5, -1.0]
    np.testing.assert_allclose(env._observe(), np.array(expected, np.float32), rtol=1e-6, atol=1e-7)


def test_the_observation_of_a_placed_configuration_by_hand():
    """Just after reset on a training placement: the offsets from the placement's own
    numbers, the fingers as the world starts them, no contact, at rest."""
    config = TASK.train[1]
    env = PickPlaceEnv()
    obs, info = env.reset(options=config)
    (gx, gy), (bx, by), (Gx, Gy) = config["start"], config["box"][:2], config["goal"]
    assert info["gripper_xy"] == pytest.approx((gx, gy), abs=1e-6)
    expected = [hand_signed(bx - gx), hand_signed(by - gy), 2 * env.world.opening / 0.0425 - 1, -1.0, -1.0,
                math.tanh(2 * env.collinearity / env.finger_span / 0.005), hand_signed(Gx - bx), hand_signed(Gy - by),
                0.0, 0.0]
    np.testing.assert_allclose(obs, np.array(expected, np.float32), rtol=1e-5, atol=1e-6)
    assert abs(obs[0]) > 0.1 and abs(obs[6]) > 0.1 and abs(obs[7]) > 0.1      # the offsets are not zero


def test_evaluation_resets_run_no_scripted_step(monkeypatch):
    seen = []
    setup = PickPlaceEnv._setup

    def recording(self, options):
        keys = set(options)
        setup(self, options)
        seen.append((keys, self.demo_steps, self.demo_ended))
    monkeypatch.setattr(PickPlaceEnv, "_setup", recording)
    actor = make_actor("ddpg", 10, 3, small_protocol(), np.random.default_rng(0))
    evaluate(TASK.name, actor, trials=2, configs=TASK.evaluation[:2])
    assert len(seen) == 4
    assert all("handover" not in keys and steps == 0 and ended is None for keys, steps, ended in seen)


def test_the_demonstrator_branch_by_branch_by_hand():
    """demo_action on stub worlds: a proportional step moves 60 % of the error in one control
    step (clipped to +-1); at the grasp pose (its 3 mm edge included) hold still and close;
    fingers not open beside the box: wait, open; a grip needs the box within 8 mm (excluded)."""
    step = pp.MAX_SPEED * pp.CONTROL_DT
    assert pp.toward(0.1, 0.1 + 0.2 * step) == pytest.approx(0.6 * 0.2)
    assert pp.toward(0.0, 5 * step) == 1.0 and pp.toward(0.0, -5 * step) == -1.0
    goal, wide = (0.3, 0.1), 0.05
    assert wide > pp.OPEN_ENOUGH and wide > 0.5 * pp.BOX_SIZE + 0.004       # open: no grip
    assert demo_action(StubWorld((0.0, 0.0), (0.003, 0.003, 0.0), opening=wide), goal) == (0.0, 0.0, -1.0)
    assert demo_action(StubWorld((0.02, 0.1), (0.0, 0.05, 0.0), opening=0.01), goal) == (0.0, 0.0, 1.0)
    assert not pp.gripping(StubWorld((0.0, 0.0), (0.008, 0.0, 0.0), opening=0.0))
    assert pp.gripping(StubWorld((0.0, 0.0), (0.0079, 0.0, 0.0), opening=0.0))
    closed = 0.5 * pp.BOX_SIZE + 0.004                      # closed means narrower than this
    assert not pp.gripping(StubWorld((0.0, 0.0), (0.0, 0.0, 0.0), opening=closed))

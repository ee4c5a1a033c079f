"""Tests of the optional Gymnasium adapter (snnrl/gym.py); skipped without gymnasium."""

import importlib
import sys
import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

import snnrl.gym  # noqa: E402
from snnrl.tasks import MAX_EPISODE_STEPS, make_env  # noqa: E402

IDS = {"snnrl/Reach-v0": "reach", "snnrl/Transfer-v0": "transfer",
       "snnrl/EndToEnd-v0": "end_to_end"}


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_passes_without_warnings(env_id):
    env = gymnasium.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")         # gymnasium's checker reports through warnings
        check_env(env.unwrapped)               # unwrapped: the checker wants the raw env
    env.close()


@pytest.mark.parametrize("env_id, task", IDS.items())
def test_spaces_and_registered_time_limit(env_id, task):
    env = gymnasium.make(env_id)
    inner = make_env(task)
    assert env.spec.max_episode_steps == MAX_EPISODE_STEPS[task]
    for space, ref in ((env.observation_space, inner.observation_space),
                       (env.action_space, inner.action_space)):
        assert isinstance(space, gymnasium.spaces.Box)
        assert space.dtype == np.float32 and space.shape == ref.shape
        assert np.all(space.low == -1.0) and np.all(space.high == 1.0)
    assert env.metadata["render_modes"] == ["rgb_array"] and env.metadata["render_fps"] == 20


def test_import_is_idempotent():
    with warnings.catch_warnings():
        warnings.simplefilter("error")         # re-registering an id would warn
        importlib.reload(snnrl.gym)
        snnrl.gym.register()
    assert gymnasium.make("snnrl/Reach-v0").spec.max_episode_steps == 200


def test_missing_gymnasium_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnasium", None)   # makes `import gymnasium` fail
    monkeypatch.delitem(sys.modules, "snnrl.gym")
    with pytest.raises(ImportError, match=r'pip install -e "\.\[gym\]"') as err:
        importlib.import_module("snnrl.gym")
    assert isinstance(err.value.__cause__, ImportError)


@pytest.mark.parametrize("env_id, task", IDS.items())
def test_reset_seed_is_deterministic_and_matches_tasks(env_id, task):
    env = gymnasium.make(env_id)
    obs_a, _ = env.reset(seed=7)
    obs_b, _ = env.reset(seed=7)
    obs_c, _ = env.reset(seed=8)
    np.testing.assert_array_equal(obs_a, obs_b)
    assert not np.array_equal(obs_a, obs_c)
    np.testing.assert_array_equal(obs_a, make_env(task).reset(seed=7)[0])   # same seed, same start
    # seeded once, unseeded resets after it repeat too
    env.reset(seed=3)
    first = [env.reset()[0] for _ in range(2)]
    env.reset(seed=3)
    np.testing.assert_array_equal(first, [env.reset()[0] for _ in range(2)])


def test_reset_options_reach_the_wrapped_env():
    env = gymnasium.make("snnrl/Reach-v0")
    _, info = env.reset(seed=0, options={"start": (0.1, 0.6), "box": (0.1, 0.3, 0.0)})
    assert np.allclose(info["box_xy"], (0.1, 0.3), atol=1e-6)


@pytest.mark.parametrize("env_id", IDS)
def test_returns_are_python_scalars(env_id):
    env = gymnasium.make(env_id)
    env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert type(reward) is float and type(terminated) is bool and type(truncated) is bool
    assert obs.dtype == np.float32 and obs in env.observation_space and isinstance(info, dict)


def test_time_limit_truncates_at_the_requested_length():
    env = gymnasium.make("snnrl/Reach-v0", max_episode_steps=5)
    env.reset(seed=0, options={"start": (0.0, 0.6), "box": (0.2, 0.2, 0.0)})
    ends = [env.step(np.zeros(2, np.float32))[2:4] for _ in range(5)]
    assert ends == [(False, False)] * 4 + [(False, True)]


def test_registered_limit_is_gymnasiums_alone():
    """The wrapped env's own limit is off, so a longer TimeLimit is honoured."""
    env = gymnasium.make("snnrl/Reach-v0", max_episode_steps=250)
    assert env.unwrapped.env.max_episode_steps > 250
    direct = snnrl.gym.ReachEnv()                      # built directly: the task's own limit
    assert direct.env.max_episode_steps == MAX_EPISODE_STEPS["reach"]
    direct.reset(seed=0, options={"start": (0.0, 0.6), "box": (0.2, 0.2, 0.0)})
    truncated = [direct.step(np.zeros(2, np.float32))[3] for _ in range(200)]
    assert truncated == [False] * 199 + [True]


def test_extra_kwargs_go_to_make_env():
    env = gymnasium.make("snnrl/Reach-v0", R_goal=50.0)
    assert env.unwrapped.env.rewards.R_goal == 50.0
    with pytest.raises(ValueError, match="unknown config"):
        gymnasium.make("snnrl/Reach-v0", no_such_option=1)


def test_render_rgb_array():
    env = gymnasium.make("snnrl/EndToEnd-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3


@pytest.mark.parametrize("mode", ["human", "ansi", "rgb"])
def test_bad_render_mode_raises(mode):
    with pytest.raises(ValueError, match="render_mode"):
        snnrl.gym.ReachEnv(render_mode=mode)

"""Tests of the optional Gymnasium adapter (snnrl/gym.py); skipped without gymnasium.

render_mode="human" runs in a child process (pyplot picks its backend once per process):
under a virtual display, Xvfb from Debian's xvfb package, and with no display at all.
Without Xvfb (or tkinter) the virtual-display test skips, unless SNNRL_REQUIRE_XVFB=1
(as .ci/run sets it) turns that skip into a failure.
"""

import importlib
import json
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402
from gymnasium.utils.passive_env_checker import env_render_passive_checker  # noqa: E402

import snnrl.gym  # noqa: E402
from snnrl.tasks import TASKS, make_env  # noqa: E402

IDS = {"snnrl/Reach-v0": "reach", "snnrl/Transfer-v0": "transfer",
       "snnrl/EndToEnd-v0": "end_to_end"}


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_passes_without_warnings(env_id):
    """The render check makes the env in every declared mode, "human" too, which needs a
    display: it runs in test_render_human_draws_a_window_under_a_virtual_display."""
    env = gymnasium.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")         # gymnasium's checker reports through warnings
        check_env(env.unwrapped, skip_render_check=True)   # unwrapped: the checker wants the raw env
        rgb = gymnasium.make(env_id, render_mode="rgb_array")
        rgb.reset(seed=0)
        env_render_passive_checker(rgb)
    env.close()


@pytest.mark.parametrize("env_id, task", IDS.items())
def test_spaces_and_registered_time_limit(env_id, task):
    env = gymnasium.make(env_id)
    inner = make_env(task)
    assert env.spec.max_episode_steps == TASKS[task].max_episode_steps
    for space, ref in ((env.observation_space, inner.observation_space),
                       (env.action_space, inner.action_space)):
        assert isinstance(space, gymnasium.spaces.Box)
        assert space.dtype == np.float32 and space.shape == ref.shape
        assert np.all(space.low == -1.0) and np.all(space.high == 1.0)
    assert env.metadata["render_modes"] == ["human", "rgb_array"] and env.metadata["render_fps"] == 20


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
    assert direct.env.max_episode_steps == TASKS["reach"].max_episode_steps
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


@pytest.mark.parametrize("mode", ["ansi", "rgb", "rgb_array_list"])
def test_bad_render_mode_raises(mode):
    with pytest.raises(ValueError, match="render_mode"):
        snnrl.gym.ReachEnv(render_mode=mode)


# ---- render_mode="human" ---------------------------------------------------------------------

HUMAN_EPISODE = """
import json, warnings, numpy as np, gymnasium, matplotlib, snnrl.gym
from gymnasium.utils.env_checker import check_env
from matplotlib.colors import to_rgb
from snnrl.scene import BOX_COLOUR
with warnings.catch_warnings():
    warnings.simplefilter("error")
    check_env(gymnasium.make("snnrl/Reach-v0").unwrapped)   # with its render check: both modes
env = gymnasium.make("snnrl/Reach-v0", render_mode="human")
env.reset(seed=0, options={"start": (0.0, 0.6), "box": (0.1, 0.3, 0.0)})
for _ in range(5):
    env.step(np.array([0.5, -0.5], np.float32))
window = env.unwrapped.window
rgb = np.asarray(window.fig.canvas.buffer_rgba())[..., :3].astype(int)
pink = (np.abs(rgb - np.array(to_rgb(BOX_COLOUR)) * 255).max(axis=2) < 10).sum()
report = {"backend": matplotlib.get_backend(), "mapped": bool(window.fig.canvas.manager.window.winfo_ismapped()),
          "pink": int(pink), "render": env.render(), "text": window.text.get_text()}
env.close()
env.close()                                   # closing twice is harmless
print(json.dumps(report))
"""


def child(code, display):
    """Run code in a child Python with DISPLAY=display (None: no display at all)."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MPLBACKEND")}
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).resolve().parents[1]), env.get("PYTHONPATH", "")])
    if display is not None:
        env["DISPLAY"] = display
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)


@pytest.fixture
def virtual_display():
    """An Xvfb server on a display number it picks itself (-displayfd), stopped by its pid."""
    missing = [name for name, there in (("Xvfb (apt-get install -y xvfb)", shutil.which("Xvfb")),
                                        ("tkinter", importlib.util.find_spec("tkinter"))) if not there]
    if missing:
        message = f"{' and '.join(missing)} missing: render_mode='human' not tested under a display"
        if os.environ.get("SNNRL_REQUIRE_XVFB") == "1":
            pytest.fail(message + " (SNNRL_REQUIRE_XVFB=1)")
        pytest.skip(message)
    read, write = os.pipe()
    server = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "800x600x24", "-nolisten", "tcp"],
                              pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    try:
        with os.fdopen(read) as f:
            number = f.readline().strip()     # written once the server accepts clients
        assert number, f"Xvfb did not start (exit status {server.poll()})"
        yield f":{number}"
    finally:
        server.terminate()
        server.wait(timeout=10)


def test_render_human_draws_a_window_under_a_virtual_display(virtual_display):
    result = child(HUMAN_EPISODE, virtual_display)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert report["backend"].lower() == "tkagg" and report["mapped"]
    assert report["pink"] > 50                     # the box is drawn in the window
    assert report["render"] is None and report["text"] == "reach: t = 0.25 s"


def test_render_human_without_a_display_says_so_when_made():
    code = ("import gymnasium, snnrl.gym\n"
            "try:\n    gymnasium.make('snnrl/Reach-v0', render_mode='human')\n"
            "except snnrl.gym.NoDisplay as err:\n"
            "    print(isinstance(err, gymnasium.error.Error), isinstance(err, RuntimeError), err)\n")
    result = child(code, None)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("True True render_mode=\"human\" cannot open a window here")
    assert 'render_mode="rgb_array"' in result.stdout and "xvfb-run" in result.stdout


def test_no_pyplot_unless_human():
    code = ("import sys, gymnasium, numpy as np, snnrl.gym\n"
            "env = gymnasium.make('snnrl/Reach-v0', render_mode='rgb_array')\n"
            "env.reset(seed=0)\nenv.step(np.zeros(2, np.float32))\nenv.render()\n"
            "print('matplotlib.pyplot' in sys.modules)\n")
    result = child(code, None)
    assert result.returncode == 0 and result.stdout.strip() == "False", result.stderr

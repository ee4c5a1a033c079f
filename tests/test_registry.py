"""A task and an agent are added in one place each (snnrl.registry): declared here, in this
file alone, they run through the same plan as reproduce.py (trained, evaluated, in
metrics.json and REPORT.md), and a task added moves no other task's random streams."""

import json

import numpy as np
import pytest

from snnrl import experiments as E
from snnrl.autograd import Tensor
from snnrl.nets import Linear, load_named, named_parameters
from snnrl.registry import Agent, Figure, Task, register, unregister
from snnrl.run.plan import Options, run
from snnrl.tasks import TASKS, ReachEnv


# ---- the toy task: reach with a short time limit, over one box --------------------------

class ShortReachEnv(ReachEnv):
    """Reach (tasks.ReachEnv) with 60 control steps to get there."""

    task = "short_reach"
    max_episode_steps_default = 60


SHORT_REACH = Task(
    "short_reach", ShortReachEnv, train=({"start": (-0.30, 0.60), "box": (0.05, 0.30, 0.0), "goal": (0.2, 0.5)},),
    trials=3, caption="Short reach (a toy task declared in a test)",
    figures=(Figure("success_bars", "fig_short_reach.png", "Short reach: success per environment"),),
    views=True)


# ---- the toy agent: one linear layer and a tanh -----------------------------------------

class LinearActor:
    """a = tanh(o W + b): the smallest actor DDPG can train."""

    def __init__(self, obs_dim, act_dim, rng):
        self.layer = Linear(obs_dim, act_dim, rng)
        self.preactivation = None

    def __call__(self, obs):
        x = obs if isinstance(obs, Tensor) else Tensor(np.asarray(obs, np.float32))
        self.preactivation = self.layer(x)
        return self.preactivation.tanh()

    def parameters(self):
        return self.layer.parameters()

    def state_dict(self):
        return named_parameters([self.layer])

    def load_state_dict(self, state):
        load_named(self.state_dict(), state)


LINEAR = Agent("linear", lambda obs_dim, act_dim, protocol, rng: LinearActor(obs_dim, act_dim, rng),
               "Linear DDPG", color="tab:green")


@pytest.fixture
def declared():
    """The toy task and agent, declared for one test and gone after it."""
    task, agent = register(SHORT_REACH), register(LINEAR)
    yield task, agent
    unregister(task.name)
    unregister(agent.name)


def test_a_task_and_an_agent_declared_here_run_through_the_plan(declared, tmp_path):
    metrics = run(Options(quick=True, trials=1, jobs=1, only=("short_reach",), out=str(tmp_path)),
                  log=lambda line: None)
    written = json.loads((tmp_path / "metrics.json").read_text())
    assert written["short_reach"] == json.loads(json.dumps(metrics["short_reach"]))
    assert set(written["short_reach"]) == {"hybrid", "ddpg", "linear"}        # every declared agent
    entry = written["short_reach"]["linear"]
    assert len(entry["per_env_success"]) == 10 and entry["training"]["updates"][0] > 0
    assert written["comparison"]["short_reach"]["verdict"] == "cannot tell"   # hybrid against DDPG, one seed
    assert written["config"]["protocol"]["eval_trials"]["short_reach"] == 1
    assert (tmp_path / "checkpoints" / "short_reach-linear-seed0.npz").exists()
    report = (tmp_path / "REPORT.md").read_text()
    assert "**Short reach (a toy task declared in a test)**" in report
    assert "| success, Linear DDPG |" in report and "time (s), Linear DDPG |" in report
    assert (tmp_path / "fig_short_reach.png").exists() and (tmp_path / "episode_short_reach_linear.gif").exists()
    assert "reach" not in written and "chained" not in written                # only what was asked


def streams():
    """What each declared task draws: its stream, its placements and its first trials' jitter."""
    return {name: (t.stream, t.evaluation, t.generalisation, E.trial_rng(name, 0).random(4).tolist(),
                   E.trial_rng(name, 7).random(4).tolist()) for name, t in TASKS.items()}


def test_a_task_added_moves_no_stream_of_the_others():
    before = streams()
    task = register(SHORT_REACH)
    try:
        after = streams()
    finally:
        unregister(task.name)
    assert {name: after[name] for name in before} == before
    assert after["short_reach"][0] not in [s[0] for s in before.values()]    # a stream of its own
    # the streams the tasks had before the registry: their position among reach, transfer,
    # end_to_end, and 3 for the chained evaluation
    assert {name: TASKS[name].stream for name in ("reach", "transfer", "end_to_end", "chained")} == \
        {"reach": 0, "transfer": 1, "end_to_end": 2, "chained": 3}
    chained = np.random.default_rng([0, 3]).random(4).tolist()
    assert before["chained"][3] == chained


def test_a_declaration_that_does_not_fit_is_refused():
    with pytest.raises(ValueError, match="declared already"):
        register(Task("reach", ReachEnv, train=TASKS["reach"].train))
    with pytest.raises(ValueError, match=r"chains \['grasp'\], which are not trained"):
        register(Task("grasp_chain", chain=("reach", "grasp")))
    with pytest.raises(ValueError, match="whose .task is 'other_reach'"):
        register(Task("other_reach", ReachEnv, train=TASKS["reach"].train))
    with pytest.raises(ValueError, match="unknown task 'grasp'; valid tasks: reach, transfer"):
        E.train("grasp", "hybrid", 0)
    with pytest.raises(ValueError, match="unknown agent 'spiking'; valid agents: hybrid, ddpg"):
        E.train("reach", "spiking", 0)

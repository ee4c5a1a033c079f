"""The experimental protocol (design §7): train an agent on a task's training
environments and pick its checkpoint; snnrl.evaluation evaluates it on the 10
evaluation environments and chains reach -> scripted grasp -> transfer in one episode.

An agent (snnrl.agents) is an actor and a learner; `train` builds both from its
declaration, under the run's Protocol with the agent's changes (`agent_protocol`), and
lets a task's scheme (Task.scheme) place the episodes. The tasks are declared in
snnrl.tasks; a run's files and jobs are snnrl.run's.
"""

import sys
import time
from dataclasses import asdict, dataclass, field, fields, replace

import numpy as np

from snnrl.agents import AGENTS, COMPARISONS, DDPG_ALGORITHM, algorithm_of  # noqa: F401 (declarations, loaded)
from snnrl.ddpg import PLAIN, DDPGConfig
from snnrl.evaluation import (SpikeTally, evaluate, evaluate_chained, rollout, summarise,  # noqa: F401
                              trial_rng)   # (the protocol's evaluation, read from here too)
from snnrl.lif import DECODINGS, ENCODINGS
from snnrl.placements import GENERALISATION_SIZE, jitter
from snnrl.registry import agent_of
from snnrl.blas import single_thread
from snnrl.tasks import TASKS, make_env, task_of, trained_tasks
from snnrl.validate import check_fields, check_seed, positive_int, widths


def plain_variants(agents=None):
    """The paper's algorithm, plain DDPG (Lillicrap et al.; Tang et al. for the spiking
    actor), trained beside the stabilised default on the tasks declared `plain`, for the
    agents that DDPG trains: {label: agent}."""
    agents = agents or AGENTS
    return {f"{a}-plain": a for a in agents if algorithm_of(AGENTS[a]) is DDPG_ALGORITHM}


# The energy-aware actors (design §9), trained beside the default on the tasks declared `lean`,
# per kind: the smallest layers that solve them in the study and, for the spiking actor, the
# spike penalty chosen there on tuning seeds (docs/energy.md); the other settings the default's.
LEAN = {"spiking": {"actor_hidden": (32, 32), "ddpg": {"spike_penalty": 0.5}},
        "mlp": {"actor_hidden": (32, 32)}}


def lean_variants(agents=None):
    """The energy-aware variant of each agent of a kind in LEAN that DDPG trains: {label: agent}."""
    agents = agents or AGENTS
    return {f"{a}-lean": a for a in agents
            if AGENTS[a].kind in LEAN and algorithm_of(AGENTS[a]) is DDPG_ALGORITHM}


def lean_protocol(agent, protocol):
    """The protocol of `agent`'s energy-aware variant: `protocol` with LEAN's changes of its kind."""
    return ablation_protocol(protocol, LEAN[AGENTS[agent].kind])


WHITE_NOISE = {"noise_theta": 0.0, "noise_start": 0.5}         # the former default noise
# Variants trained beside the main agents (reproduce.py --ablations):
# label -> (task, agent, changes for ablation_protocol)
ABLATIONS = {
    "hybrid-rate": ("reach", "hybrid", {"decoding": "rate"}),            # Tang et al.'s rate decoding
    "hybrid-bernoulli": ("reach", "hybrid", {"encoding": "bernoulli"}),  # Tang et al.'s input spikes
    "hybrid-white": ("reach", "hybrid", {"ddpg": WHITE_NOISE}),          # uncorrelated noise, std 0.5
}


def _per_task(value):
    return isinstance(value, dict) and set(value) == set(trained_tasks()) and all(map(positive_int, value.values()))


@dataclass
class Protocol:
    """Settings of a run (design §2.10, §7). (*) marks a default that departs from the paper
    or Tang et al.; docs/tuning.md holds the measurements behind each choice."""

    episodes_per_env: int = 100
    """training episodes per training environment (§3.2, design §2.10)"""
    eval_trials: dict = field(default_factory=lambda: {t: TASKS[t].trials for t in trained_tasks()})
    """trials per evaluation environment, per trained task (its declaration's: §4.1, §4.2, design §7)"""
    chained_trials: int = 50
    """trials per environment of the chained evaluations (beyond the paper; as end_to_end's)"""
    generalisation_configs: int = 100
    """how many of a task's generalisation placements the best-check actors meet (design §13)"""
    generalisation_trials: int = 3
    """trials per generalisation configuration (design §13)"""
    actor_hidden: tuple = (256, 256)
    """hidden widths of either actor (*) Tang et al.: 256-256-256 (design §5: sizes for 2 cores)"""
    timesteps: int = 5
    """the spiking actor's T (Tang et al.: 5)"""
    encoding: str = "deterministic"
    """input spikes (*) Tang et al.: "bernoulli", whose noise costs reach its precision
    (design §6; docs/tuning.md#input-encoding)"""
    decoding: str = "population"
    """output decoding (*) Tang et al.: "rate"; PopSAN's learned readout of 10 neurons per
    action (design §6; docs/tuning.md#output-decoding)"""
    select_every: int = 10
    """episodes between noise-free checks; the best check's weights are evaluated (design §6;
    docs/tuning.md#checkpoint-selection)"""
    select_trials: int = 3
    """jittered trials per training environment, and per low start, in each check"""
    update_every: dict = field(default_factory=lambda: {t: TASKS[t].update_every for t in trained_tasks()})
    """environment steps per gradient update, per trained task, its declaration's (*) Tang et
    al.: 1; end_to_end's failing episodes run to the time limit (docs/tuning.md#updates-per-step)"""
    ddpg: DDPGConfig = field(default_factory=DDPGConfig)
    """the DDPG hyperparameters, the same for both agents"""

    def __post_init__(self):
        # a dict per task may name some tasks only: the others keep their declaration's value
        self.eval_trials = {**{t: TASKS[t].trials for t in trained_tasks()}, **self.eval_trials}
        self.update_every = {**{t: TASKS[t].update_every for t in trained_tasks()}, **self.update_every}
        check_fields(self, {
            "episodes_per_env": (positive_int, "a positive integer"),
            "eval_trials": (_per_task, f"a dict {{task: trials}} for {trained_tasks()}"),
            "chained_trials": (positive_int, "a positive integer"),
            "generalisation_configs": (lambda v: positive_int(v) and v <= GENERALISATION_SIZE,
                                       f"a positive integer up to {GENERALISATION_SIZE}"),
            "generalisation_trials": (positive_int, "a positive integer"),
            "actor_hidden": (widths, "a non-empty sequence of positive integers"),
            "timesteps": (positive_int, "a positive integer"),
            "encoding": (lambda v: v in ENCODINGS, f"one of {ENCODINGS}"),
            "decoding": (lambda v: v in DECODINGS, f"one of {DECODINGS}"),
            "select_every": (positive_int, "a positive integer"),
            "select_trials": (positive_int, "a positive integer"),
            "update_every": (_per_task, f"a dict {{task: steps}} for {trained_tasks()}"),
            "ddpg": (lambda v: isinstance(v, DDPGConfig), "a DDPGConfig"),
        })

    def to_dict(self):
        return {**asdict(self), "ddpg": self.ddpg.to_dict()}

    @classmethod
    def from_settings(cls, settings, task):
        """The Protocol a training of task was made under, from its checkpoint's header
        (checkpoints.training_settings: no evaluation fields, update_every of task alone)."""
        d = dict(settings)
        d["update_every"] = {task: d["update_every"]}
        d["actor_hidden"] = tuple(d["actor_hidden"])
        d["ddpg"] = DDPGConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in d["ddpg"].items()})
        try:
            return cls(**d)
        except TypeError as err:   # fields of another version of snnrl
            raise ValueError(f"the checkpoint's protocol does not fit this version: {err}") from None


def ablation_protocol(protocol, changes):
    """`protocol` with a variant's changes: Protocol fields, "ddpg" (DDPGConfig fields) and
    "plain" (ddpg.PLAIN's options off). ValueError naming a field that is neither."""
    changes = dict(changes)
    ddpg = dict(changes.pop("ddpg", {}))
    if changes.pop("plain", False):
        ddpg = {**PLAIN, **ddpg}
    unknown = sorted(set(changes) - {f.name for f in fields(Protocol)})
    unknown += sorted(f"ddpg.{k}" for k in set(ddpg) - {f.name for f in fields(DDPGConfig)})
    if unknown:
        raise ValueError(f"unknown protocol changes {unknown}; valid: Protocol's fields, "
                         f"'ddpg' (DDPGConfig's fields), 'plain'")
    if ddpg:
        changes["ddpg"] = replace(protocol.ddpg, **ddpg)
    return replace(protocol, **changes)


def agent_protocol(agent, protocol):
    """The protocol `agent` trains and is evaluated under: `protocol` with the agent's
    declared changes (registry.Agent.changes)."""
    changes = agent_of(agent).changes
    return ablation_protocol(protocol, changes) if changes else protocol


def check_choice(name, value, valid):
    if value not in valid:
        raise ValueError(f"unknown {name} {value!r}; valid: {', '.join(valid)}")


def make_actor(agent, obs_dim, act_dim, protocol, rng):
    """The actor of `agent`, as its declaration builds it, under the agent's protocol."""
    return agent_of(agent).make_actor(obs_dim, act_dim, agent_protocol(agent, protocol), rng)


def make_agent(task, agent, protocol, rng, scheme_run=None):
    """The learner of `agent` (its Algorithm: DDPG unless declared) on its actor, or the one
    a task's scheme builds from them (registry.SchemeRun.learner)."""
    env, declared = make_env(task), agent_of(agent)
    protocol = agent_protocol(agent, protocol)
    actor = declared.make_actor(env.obs_dim, env.act_dim, protocol, rng)
    algorithm, update_every = algorithm_of(declared), protocol.update_every[task]
    if scheme_run is not None:
        return scheme_run.learner(algorithm, actor, env.obs_dim, env.act_dim, protocol, rng, update_every)
    return algorithm.build(actor, env.obs_dim, env.act_dim, protocol, rng, update_every)


# ---- training (design §2.10, §6, §7) ------------------------------------------------------

def run_episode(env, learner, options):
    """One exploring training episode; every transition goes to the learner. Returns
    (return, steps, the last info)."""
    obs, info = env.reset(options=options)
    total, steps = 0.0, 0
    takes_info = getattr(learner, "takes_info", False)     # e.g. a relabelling replay
    while True:
        action = learner.act(obs, explore=True)
        next_obs, reward, terminated, truncated, info = env.step(action)
        # store `terminated` only: a time-limit truncation is not a terminal state
        if takes_info:
            learner.observe(obs, action, reward, next_obs, terminated, truncated, info=info)
        else:
            learner.observe(obs, action, reward, next_obs, terminated, truncated)
        obs, total, steps = next_obs, total + reward, steps + 1
        if terminated or truncated:
            return total, steps, info


def check_order(check, low_start_check):
    """How checks rank (design §6): training-environment success, then success on the low
    starts (the task's low_starts; a task without them: None, no tie-break), then the later
    episode. Both are (episode, rate)."""
    return check[1], low_start_check[1] or 0.0, check[0]


class BestCheck:
    """A training's checks and the weights of the best one (check_order ranks them)."""

    def __init__(self):
        self.checks, self.low_start_checks = [], []   # (episode, success) each
        self.key, self.weights = None, None

    def offer(self, episode, success, low_start_success, actor):
        self.checks.append((episode, success))
        self.low_start_checks.append((episode, low_start_success))
        key = check_order(self.checks[-1], self.low_start_checks[-1])
        if self.key is None or key > self.key:
            self.key, self.weights = key, snapshot(actor)

    def summary(self):
        """The record's fields: the checks and which one won."""
        best_check, _, best_episode = self.key
        return {"checks": self.checks, "low_start_checks": self.low_start_checks,
                "best_episode": best_episode, "best_check": best_check,
                "best_low_start_check": dict(self.low_start_checks)[best_episode]}


@single_thread()   # the same bits whatever the caller's BLAS pool (snnrl.blas)
def train(task, agent, seed, protocol=None, progress=None):
    """Train one agent on one task with the paper's budget (design §2.10, §7).

    Episodes cycle through the task's training placements, each with the per-trial jitter of
    design §2.9. Every `select_every` episodes (and after the last) the noise-free policy
    is checked on every training environment and on the low starts; the weights of the
    best check are kept as the checkpoint to evaluate, as Tang et al. did (design §6),
    beside the final weights. The checks draw random streams of their own and act
    without noise, so how often they run leaves the training as it is (with Bernoulli
    input spikes they do draw the actor's stream). `progress(dict)` is called after
    every episode; progress=True prints the run's per-episode lines.
    """
    declared, _ = task_of(task), agent_of(agent)
    if not declared.trained:
        raise ValueError(f"task {task!r} is an evaluation of trained tasks, not trained itself")
    seed = check_seed(seed)
    protocol = protocol or Protocol()
    if not isinstance(protocol, Protocol):
        raise TypeError(f"protocol must be an experiments.Protocol, got {protocol!r}")
    if progress is True:                    # the run's per-episode lines, printed
        progress = progress_printer(f"[{task} {agent} seed {seed}]")
    agent_rng, env_rng, jitter_rng, low_rng, check_rng = np.random.default_rng(seed).spawn(5)
    scheme_run = declared.scheme.begin(declared, seed) if declared.scheme else None   # its own stream
    learner = make_agent(task, agent, protocol, agent_rng, scheme_run)
    env = make_env(task, seed=int(env_rng.integers(2 ** 31)))
    configs = declared.train
    episodes = protocol.episodes_per_env * len(configs)
    curve = {"return": [], "success": [], "steps": [], "event": []}
    best = BestCheck()
    start = time.perf_counter()
    for episode in range(1, episodes + 1):
        options = jitter(configs[(episode - 1) % len(configs)], jitter_rng)
        if scheme_run:                      # e.g. a restart along a demonstration
            options = scheme_run.start(options)
        total, steps, info = run_episode(env, learner, options)
        if scheme_run:                      # e.g. a curriculum moves on
            scheme_run.end(info)
        for key, value in zip(curve, (total, bool(info["success"]), steps, info["event"])):
            curve[key].append(value)
        if episode % protocol.select_every == 0 or episode == episodes:
            best.offer(episode, check_success(task, learner, configs, protocol.select_trials, check_rng),
                       check_success(task, learner, declared.low_starts, protocol.select_trials, low_rng),
                       learner.actor)
        if progress:
            progress({"task": task, "agent": agent, "seed": seed, "episode": episode,
                      "episodes": episodes, "success": info["success"],
                      "elapsed": time.perf_counter() - start, "checks": best.checks,
                      "low_start_checks": best.low_start_checks})
    return {"task": task, "agent": agent, "seed": seed, "curve": curve, **best.summary(),
            "best_actor": best.weights, "final_actor": snapshot(learner.actor),
            "env_steps": learner.steps, "updates": learner.updates,
            "wall_s": time.perf_counter() - start}


def _say(line):
    """The line and its newline in one write, flushed (as run.log.say: lines never mix)."""
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


def progress_printer(prefix, log=None, every=10):
    """A train() progress callback: `prefix` (task, agent, seed), episode, recent success,
    the best check so far, an ETA, every `every` episodes; `log(line)` (None: stdout)."""
    history = []
    log = log or _say

    def callback(p):
        history.append(bool(p["success"]))
        episode, episodes = p["episode"], p["episodes"]
        if episode % every and episode != episodes:
            return
        eta = p["elapsed"] / episode * (episodes - episode)
        best = max(zip(p["checks"], p["low_start_checks"]), key=lambda c: check_order(*c)) \
            if p["checks"] else None
        low_text = f" (low starts {best[1][1]:.2f})" if best and best[1][1] is not None else ""
        best_text = f"best check {best[0][1]:.2f}{low_text} @ {best[0][0]}" if best else "no check yet"
        log(f"{prefix} episode {episode}/{episodes}  success (last 20) {np.mean(history[-20:]):.2f}  "
            f"{best_text}  {p['elapsed']:.0f} s, ETA {eta:.0f} s")
    return callback


def snapshot(actor):
    return {k: t.data.copy() for k, t in actor.state_dict().items()}


def check_success(task, learner, configs, trials, rng):
    """Noise-free success rate on `configs`, `trials` jittered runs each (None if none)."""
    if not configs:
        return None
    options = [jitter(config, rng) for config in configs for _ in range(trials)]
    records = rollout([make_env(task) for _ in options], learner.actor, options)
    return float(np.mean([r["success"] for r in records]))


# ---- actors from weights ----------------------------------------------------------------

def load_actor(task, agent, state, protocol, rng):
    """An actor for task with the weights `state` (a snapshot or a checkpoint's), built
    under the agent's protocol (its changes applied to `protocol`)."""
    env = make_env(task)
    actor = make_actor(agent, env.obs_dim, env.act_dim, protocol, rng)
    actor.load_state_dict(state)
    return actor

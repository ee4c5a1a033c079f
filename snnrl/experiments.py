"""The experimental protocol (design §7): train an agent on a task's training
environments, pick its checkpoint, evaluate it on the 10 evaluation environments, and
chain reach -> scripted grasp -> transfer in one episode.

The agent registry (snnrl.registry.Agent), declared here: "hybrid" (spiking actor, deep
critic: the paper's) and "ddpg" (deep actor, deep critic: classical DDPG), and the
comparison the tables draw, hybrid against DDPG. Every agent is trained by the same
`DDPG` class with the same settings; only the actor differs. The tasks are declared in
snnrl.tasks; a run's files and jobs are snnrl.run's.
"""

import time
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from snnrl.autograd import no_grad
from snnrl.ddpg import DDPG, PLAIN, DDPGConfig
from snnrl.lif import DECODINGS, ENCODINGS, SpikingActor
from snnrl.nets import MLP
from snnrl.placements import GENERALISATION_SIZE, jitter
from snnrl.registry import AGENTS, COMPARISONS, Agent, Comparison, agent_of, register  # noqa: F401
from snnrl.blas import single_thread
from snnrl.tasks import TASKS, make_env, task_of, trained_tasks
from snnrl.validate import check_fields, positive_int, widths


# ---- the agents ----------------------------------------------------------------------------

def spiking_actor(obs_dim, act_dim, protocol, rng):
    """The hybrid agent's actor: LIF layers trained by STBP (lif.SpikingActor; §3)."""
    return SpikingActor(obs_dim, act_dim, protocol.actor_hidden, protocol.timesteps,
                        protocol.encoding, rng=rng, decoding=protocol.decoding)


def deep_actor(obs_dim, act_dim, protocol, rng):
    """Classical DDPG's actor: an MLP with ReLU hidden layers and a tanh output."""
    return MLP((obs_dim,) + tuple(protocol.actor_hidden) + (act_dim,), "relu", "tanh", rng=rng)


register(Agent("hybrid", spiking_actor, "Hybrid DDPG", short="hybrid", noun="the hybrid agent",
               kind="spiking", color="tab:blue", training_cost=2.0))   # a hybrid update costs ~2x
register(Agent("ddpg", deep_actor, "DDPG", short="DDPG", noun="classical DDPG", kind="mlp",
               color="tab:orange"))
register(Comparison("hybrid", "ddpg", claim="the paper's claim that the hybrid agent beats classical DDPG"))


def plain_variants(agents=None):
    """The paper's algorithm, plain DDPG (Lillicrap et al.; Tang et al. for the spiking
    actor), trained beside the stabilised default on the tasks declared `plain`:
    {label: agent}."""
    return {f"{a}-plain": a for a in (agents or AGENTS)}


WHITE_NOISE = {"noise_theta": 0.0, "noise_start": 0.5}         # the former default noise
# Variants of reach trained beside the main agents (reproduce.py --ablations):
# label -> (agent, changes for ablation_protocol)
ABLATIONS = {
    "hybrid-rate": ("hybrid", {"decoding": "rate"}),            # Tang et al.'s rate decoding
    "hybrid-bernoulli": ("hybrid", {"encoding": "bernoulli"}),  # Tang et al.'s input spikes
    "hybrid-white": ("hybrid", {"ddpg": WHITE_NOISE}),          # uncorrelated noise, std 0.5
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
    "plain" (ddpg.PLAIN's options off)."""
    changes = dict(changes)
    ddpg = dict(changes.pop("ddpg", {}))
    if changes.pop("plain", False):
        ddpg = {**PLAIN, **ddpg}
    if ddpg:
        changes["ddpg"] = replace(protocol.ddpg, **ddpg)
    return replace(protocol, **changes)


def check_choice(name, value, valid):
    if value not in valid:
        raise ValueError(f"unknown {name} {value!r}; valid: {', '.join(valid)}")


def make_actor(agent, obs_dim, act_dim, protocol, rng):
    """The actor of `agent`, as its declaration builds it."""
    return agent_of(agent).make_actor(obs_dim, act_dim, protocol, rng)


def make_agent(task, agent, protocol, rng, training=None):
    """DDPG on the actor of `agent`, or the learner of a task's own training (Task.trainer)."""
    env = make_env(task)
    actor = make_actor(agent, env.obs_dim, env.act_dim, protocol, rng)
    learner = training.learner if training else DDPG
    return learner(actor, env.obs_dim, env.act_dim, protocol.ddpg, rng, protocol.update_every[task])


# ---- training (design §2.10, §6, §7) ------------------------------------------------------

def run_episode(env, learner, options):
    """One exploring training episode; every transition goes to the learner. Returns
    (return, steps, the last info)."""
    obs, info = env.reset(options=options)
    total, steps = 0.0, 0
    while True:
        action = learner.act(obs, explore=True)
        next_obs, reward, terminated, truncated, info = env.step(action)
        # store `terminated` only: a time-limit truncation is not a terminal state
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
    every episode.
    """
    declared, _ = task_of(task), agent_of(agent)
    if not declared.trained:
        raise ValueError(f"task {task!r} is an evaluation of trained tasks, not trained itself")
    protocol = protocol or Protocol()
    agent_rng, env_rng, jitter_rng, low_rng, check_rng = np.random.default_rng(seed).spawn(5)
    training = declared.trainer(declared, seed) if declared.trainer else None   # its own stream
    learner = make_agent(task, agent, protocol, agent_rng, training)
    env = make_env(task, seed=int(env_rng.integers(2 ** 31)))
    configs = declared.train
    episodes = protocol.episodes_per_env * len(configs)
    curve = {"return": [], "success": [], "steps": [], "event": []}
    best = BestCheck()
    start = time.perf_counter()
    for episode in range(1, episodes + 1):
        options = jitter(configs[(episode - 1) % len(configs)], jitter_rng)
        if training:                        # e.g. a restart along a demonstration
            options = training.start(options, episode, episodes)
        total, steps, info = run_episode(env, learner, options)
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
    """An actor for task with the weights `state` (a snapshot or a checkpoint's)."""
    env = make_env(task)
    actor = make_actor(agent, env.obs_dim, env.act_dim, protocol, rng)
    actor.load_state_dict(state)
    return actor


# ---- evaluation (design §7, §2.8, §2.9) ---------------------------------------------------

class SpikeTally:
    """Spikes per layer summed over every action the spiking actor took (for energy.py)."""

    def __init__(self):
        self.sums, self.actions = None, 0

    def add(self, actor):
        counts = [c.sum(axis=0) for c in actor.spike_counts()]   # over the batch
        self.sums = counts if self.sums is None else [a + b for a, b in zip(self.sums, counts)]
        self.actions += len(actor.last_spikes[0][0])

    def per_action(self):
        """Mean spikes per neuron per action, one array (n_l,) per layer."""
        return [s / max(1, self.actions) for s in self.sums]


def rollout(envs, actor, options, tally=None):
    """Run len(envs) episodes in lockstep, the actor acting on all live ones in one batch,
    noise-free. Returns one record per episode: success, event, time (§2.8), path."""
    obs = np.stack([env.reset(options=o)[0] for env, o in zip(envs, options)])
    paths = [[env.world.grasp_xy] for env in envs]
    infos = [None] * len(envs)
    live = list(range(len(envs)))
    while live:
        with no_grad():
            actions = actor(obs[live]).data
        if tally is not None and hasattr(actor, "spike_counts"):
            tally.add(actor)
        still = []
        for i, action in zip(live, actions):
            obs[i], _, terminated, truncated, infos[i] = envs[i].step(action)
            paths[i].append(infos[i]["gripper_xy"])
            if not (terminated or truncated):
                still.append(i)
        live = still
    return [{"success": bool(info["success"]), "event": info["event"],
             "time": info["time"] if info["success"] else None,
             "path": np.asarray(path, np.float32)} for info, path in zip(infos, paths)]


def trial_rng(task, seed):
    """The generator of the per-trial jitter of evaluate(task) or, for a chained task, of
    evaluate_chained(): the task's own stream; its first draw is the first trial of the
    first environment."""
    return np.random.default_rng([seed, task_of(task).stream])


@single_thread()   # the same bits whatever the caller's BLAS pool (snnrl.blas)
def evaluate(task, actor, trials=None, seed=0, configs=None, tally=None, together=False):
    """Every evaluation environment of task x trials, each trial jittered (design §2.9).
    Returns a list (one per environment) of lists of trial records. `together` runs all
    configurations in one lockstep batch (many configurations of few trials each)."""
    configs = task_of(task).evaluation if configs is None else configs
    trials = trials or task_of(task).trials
    rng = trial_rng(task, seed)
    options = [[jitter(config, rng) for _ in range(trials)] for config in configs]
    if together:
        flat = rollout([make_env(task) for _ in range(len(configs) * trials)], actor,
                       [o for config in options for o in config], tally)
        return [flat[k * trials:(k + 1) * trials] for k in range(len(configs))]
    return [rollout([make_env(task) for _ in range(trials)], actor, config, tally) for config in options]


@single_thread()   # the same bits whatever the caller's BLAS pool (snnrl.blas)
def evaluate_chained(reach_actor, transfer_actor, trials, seed=0, configs=None, task="chained"):
    """Beyond the paper: reach, the scripted grasp, then transfer, in one episode (the
    chain of `task`), on its evaluation environments (reach's: each has a goal). Success =
    the box carried to the goal; time = the whole episode's simulated time, grasp included."""
    declared = task_of(task)
    reach, transfer = declared.chain
    configs = declared.evaluation if configs is None else configs
    rng = trial_rng(task, seed)
    results = []
    for config in configs:
        reach_envs = [make_env(reach) for _ in range(trials)]
        records = rollout(reach_envs, reach_actor, [jitter(config, rng) for _ in range(trials)])
        held = []
        for env, record in zip(reach_envs, records):
            if record["success"] and not env.world.grasp():
                record.update(success=False, event="grasp failed", time=None)
            elif record["success"]:
                held.append((env, record))
        if held:
            transfer_envs = [make_env(transfer) for _ in held]
            options = [{"world": env.world, "goal": config["goal"]} for env, _ in held]
            for (env, record), carried in zip(held, rollout(transfer_envs, transfer_actor, options)):
                record.update(success=carried["success"], event=carried["event"],
                              time=env.world.time if carried["success"] else None,
                              path=np.concatenate([record["path"], carried["path"]]))
        results.append(records)
    return results


def summarise(results):
    """The paper's table entries from evaluate()'s records (design §7): success per
    environment, its mean and std over environments, execution time of successes."""
    per_env_success = [float(np.mean([r["success"] for r in env])) for env in results]
    times = [[r["time"] for r in env if r["success"]] for env in results]
    per_env_time = [float(np.mean(t)) if t else None for t in times]
    all_times = [t for env in times for t in env]
    return {"success_mean": float(np.mean(per_env_success)), "success_std": float(np.std(per_env_success)),
            "time_mean": float(np.mean(all_times)) if all_times else None,
            "time_std": float(np.std(all_times)) if all_times else None,
            "per_env_success": per_env_success, "per_env_time": per_env_time}

"""The two registries: every task and every agent a run knows is declared once, here
defined and filled by the modules that build them (snnrl.tasks declares the tasks,
snnrl.agents the agents and the comparisons the tables draw).

A declaration holds everything a run needs of its task or agent; the protocol, the job
plan, metrics, report, figures, views and the Gymnasium ids read the declarations, so a
task or an agent is added in one place: `register(Task(...))`, `register(Agent(...))`.
Read them through snnrl.tasks.TASKS and snnrl.agents.AGENTS, which are these dicts
with the declarations in.

An agent is an actor and a learner (design §11): `Agent.make_actor` builds the policy,
`Agent.algorithm` (an `Algorithm`: DDPG unless declared) builds the `Learner` that trains
it; a task may bring a training `Scheme` of its own (episodes' starts, a learner built
around the agent's algorithm). The contracts below are what snnrl.experiments.train calls
and what a checkpoint records (snnrl.checkpoints).
"""

import zlib
from dataclasses import dataclass, field, replace
from typing import Callable, Protocol as Interface, runtime_checkable

from snnrl import placements


# ---- the learner's contract -----------------------------------------------------------------

@runtime_checkable
class Learner(Interface):
    """What experiments.train calls on a learner, and what it reads of it (ddpg.DDPG is one)."""

    actor: object
    """the policy being learned: __call__(obs) -> Tensor in [-1, 1], state_dict(), load_state_dict()"""
    steps: int
    """environment steps observed"""
    updates: int
    """gradient updates made"""

    def act(self, obs, explore=False):
        """The action (numpy, in [-1, 1]) for one observation; explore: with exploration."""

    def observe(self, obs, action, reward, next_obs, terminated, truncated):
        """One transition, and whatever learning it triggers (terminated: a true terminal
        state; truncated: a time limit, not terminal). A learner whose `takes_info` is True
        gets the step's info too, as keyword `info` (a relabelling replay reads it)."""


@dataclass(frozen=True)
class Algorithm:
    """A learner's declaration: how to build it and what a checkpoint records of it."""

    name: str
    """its name in checkpoint headers (e.g. "ddpg", "sac")"""
    build: Callable
    """build(actor, obs_dim, act_dim, protocol, rng, update_every) -> a Learner; `protocol`
    is the run's experiments.Protocol with the agent's changes"""
    settings: dict = field(default_factory=dict)
    """its hyperparameters beyond the Protocol's: recorded in training checkpoints, so a
    checkpoint made under others is not resumed"""
    demonstrations: Callable = None
    """the same algorithm learning from demonstrations, for a task whose scheme asks for it:
    demonstrations(actor, obs_dim, act_dim, protocol, rng, update_every, **levers) -> a Learner
    with add_demo() and pretrain() (snnrl.demo_ddpg.DemoDDPG for DDPG); None: it has none"""
    relabelling: Callable = None
    """the same algorithm with a replay that relabels goals, for a task whose scheme asks for
    it: relabelling(actor, obs_dim, act_dim, protocol, rng, update_every, relabel=, achieved=,
    k=) -> a Learner (snnrl.her_ddpg.HerDDPG for DDPG); None: it has none"""

    def header(self):
        return {"name": self.name, **self.settings}


class Scheme(Interface):
    """A task's training of its own (Task.scheme): per training, `begin` returns the state
    that builds the learner and places each episode."""

    def settings(self):
        """Its levers, as a JSON-able dict: recorded in training checkpoints."""

    def begin(self, task, seed):
        """A SchemeRun for one training of `task` (a Task) with seed `seed`."""


class SchemeRun(Interface):
    """One training's scheme state (Scheme.begin)."""

    def learner(self, algorithm, actor, obs_dim, act_dim, protocol, rng, update_every):
        """The Learner of this training, built from the agent's `algorithm` (an Algorithm);
        ValueError if the scheme cannot train with it."""

    def start(self, options):
        """The reset options of the next episode, from the jittered training placement."""

    def end(self, info):
        """After each training episode, with its last step's info (e.g. a curriculum moves on)."""

@dataclass(frozen=True)
class Figure:
    """One figure a task draws from its evaluation records (snnrl.results.figures): `kind`
    names the drawing, `file` the PNG, `agent` whose records it shows (None: every agent)."""

    kind: str           # "elliptical", "success_bars", "time_bars", "heatmaps", "end_to_end"
    file: str
    title: str
    agent: str = None
    options: dict = field(default_factory=dict)   # e.g. heatmaps' desired path: {"desired": "x_first"} or "straight"


@dataclass(frozen=True)
class Task:
    """Everything a run needs of one task. A trained task has an `env`; a task with a
    `chain` is an evaluation of trained tasks in sequence in one world (chained)."""

    name: str
    env: type = None
    """the GantryEnv subclass (its max_episode_steps_default is the episode's budget)"""
    stream: int = None
    """the task's random stream: evaluation placements, trial jitter, generalisation set.
    Fixed by the task itself (None: a number derived from its name), never by its position,
    so adding a task moves no other task's draws"""
    train: tuple = ()
    """training placements: episodes cycle through them (§4.2, design §7)"""
    evaluation: tuple = None
    """the evaluation environments (§4.1); None: placements.EVAL_SIZE drawn from the stream"""
    low_starts: tuple = ()
    """placements that break ties between training checks (design §6)"""
    trials: int = 50
    """evaluation trials per environment (§4.1, §4.2, design §7)"""
    update_every: int = 1
    """environment steps per gradient update (docs/tuning.md#updates-per-step)"""
    chain: tuple = ()
    """tasks run one after the other in one world, each by its own trained actor"""
    generalise: bool = False
    """also evaluate on placements.GENERALISATION_SIZE placements over the workspace (design §13)"""
    plain: bool = False
    """also train the paper's algorithm (plain DDPG) beside the default, row "<name>_plain" """
    lean: bool = False
    """also train (a chain: evaluate) the energy-aware actors beside the default, row
    "<name>_lean" (experiments.LEAN; design §9)"""
    table: str = None
    """the table the task is a row of (None: a table of its own)"""
    caption: str = ""
    """the caption of its own table"""
    row: str = None
    """its row's label in another task's table"""
    paper: dict = None
    """the paper's numbers: {agent: {"success": (mean, std), "time": (mean, std)}}"""
    figures: tuple = ()
    """Figure declarations"""
    views: bool = False
    """an episode GIF per agent of seed 0's best checkpoints (snnrl.results.animation)"""
    gym_id: str = None
    """the Gymnasium id (snnrl.gym), if any"""
    training_cost: float = 1.0
    """relative wall time of a training: the plan starts the longest first"""
    generalisation: tuple = None
    """the generalisation placements; None: drawn at registration if `generalise`"""
    scheme: Scheme = None
    """a training of its own (a Scheme); None: the agent's learner on the placements as drawn"""
    fixed_point: bool = False
    """also evaluate the spiking agents' actors at the chip's precision (design §15)"""
    energy: bool = False
    """the task whose evaluation the energy table counts (design §9; one task declares it)"""

    @property
    def trained(self):
        return self.env is not None

    @property
    def max_episode_steps(self):
        return self.env.max_episode_steps_default if self.env else None

    @property
    def has_start(self):
        """Whether a placement has a gripper start (transfer starts at the box)."""
        return "start" in (self.env or task_of(self.chain[0]).env).option_keys


TASKS = {}


def _register_task(task):
    """Check a declaration, draw its placements (stream, evaluation, generalisation) and
    add it to TASKS."""
    if task.name in TASKS:
        raise ValueError(f"task {task.name!r} is declared already")
    if not (task.env is None) ^ (not task.chain):
        raise ValueError(f"task {task.name!r} needs an env or a chain, not both")
    if task.trained and (task.env.task != task.name or not task.train):
        raise ValueError(f"task {task.name!r} needs an env whose .task is {task.name!r} and training placements")
    unknown = [t for t in task.chain if t not in TASKS or not TASKS[t].trained]
    if task.energy and any(t.energy for t in TASKS.values()):
        raise ValueError(f"task {task.name!r} declares energy=True, as {energy_task()!r} does already")
    if unknown:
        raise ValueError(f"task {task.name!r} chains {unknown}, which are not trained tasks")
    stream = zlib.crc32(task.name.encode()) if task.stream is None else task.stream
    task = replace(task, stream=stream)
    if task.evaluation is None:
        task = replace(task, evaluation=placements.evaluation_set(stream, task.train, task.has_start))
    if task.generalisation is None:
        taken = list(task.train) + list(task.evaluation)
        drawn = placements.generalisation_set(stream, taken, task.has_start) if task.generalise else ()
        task = replace(task, generalisation=drawn)
    TASKS[task.name] = task
    return task


def task_of(name):
    """The declaration of task `name`; ValueError naming the valid ones otherwise."""
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; valid tasks: {', '.join(TASKS)}")
    return TASKS[name]


def energy_task():
    """The name of the task whose evaluation the energy table counts (None: no such task)."""
    return next((name for name, task in TASKS.items() if task.energy), None)


def trained_tasks():
    """The names of the tasks with an environment, in declaration order."""
    return [name for name, task in TASKS.items() if task.trained]


AGENTS, COMPARISONS = {}, []


@dataclass(frozen=True)
class Agent:
    """Everything a run needs of one agent: its actor, its configuration, its names."""

    name: str
    """its key in file names and metrics.json (e.g. "hybrid", "ddpg")"""
    make_actor: object
    """make_actor(obs_dim, act_dim, protocol, rng) -> an actor: __call__(obs) -> Tensor in
    [-1, 1], parameters(), state_dict(), load_state_dict() (ddpg.DDPG's contract)"""
    label: str
    """its column in tables and legend in figures (e.g. "Hybrid DDPG")"""
    short: str = None
    """its name in differences and verdicts: "hybrid" (hybrid − DDPG, "hybrid ahead")"""
    noun: str = None
    """its name in sentences (e.g. "the hybrid agent")"""
    kind: str = "other"
    """"spiking" (energy in synaptic operations, spike rasters, NIR export, integer
    inference) or "mlp" (energy in multiply-accumulates); any other kind has neither"""
    algorithm: Algorithm = None
    """the learner that trains its actor; None: DDPG with the run's DDPGConfig (snnrl.agents)"""
    changes: dict = field(default_factory=dict)
    """Protocol changes it trains and is evaluated under (experiments.agent_protocol: Protocol
    fields, "ddpg": DDPGConfig fields); {}: the run's protocol. Checkpoints record them"""
    color: str = "tab:grey"
    """its colour in figures"""
    training_cost: float = 1.0
    """relative cost of its updates: the plan starts the longest trainings first"""

    def acts_at_random(self, protocol):
        """Whether acting draws random numbers (Bernoulli input spikes), so that the same
        weights on the same trials need not act alike twice (`protocol`: the agent's own)."""
        return self.kind == "spiking" and protocol.encoding == "bernoulli"


@dataclass(frozen=True)
class Comparison:
    """A comparison the tables draw (design §13): `treatment` against `baseline`."""

    treatment: str
    baseline: str
    claim: str
    """the claim a verdict for the treatment supports"""


def register(declaration):
    """Add a Task or an Agent to its registry (Task: after drawing its placements) or a
    Comparison to the comparisons. Returns the completed declaration."""
    if isinstance(declaration, Task):
        return _register_task(declaration)
    if isinstance(declaration, Agent):
        if declaration.name in AGENTS:
            raise ValueError(f"agent {declaration.name!r} is declared already")
        if declaration.algorithm is not None and not isinstance(declaration.algorithm, Algorithm):
            raise TypeError(f"agent {declaration.name!r}: algorithm must be a registry.Algorithm, "
                            f"got {declaration.algorithm!r}")
        if not isinstance(declaration.changes, dict):
            raise TypeError(f"agent {declaration.name!r}: changes must be a dict, got {declaration.changes!r}")
        agent = replace(declaration, short=declaration.short or declaration.name,
                        noun=declaration.noun or declaration.label)
        AGENTS[agent.name] = agent
        return agent
    if isinstance(declaration, Comparison):
        unknown = [a for a in (declaration.treatment, declaration.baseline) if a not in AGENTS]
        if unknown:
            raise ValueError(f"comparison of undeclared agents {unknown}")
        COMPARISONS.append(declaration)
        return declaration
    raise TypeError(f"a Task, an Agent or a Comparison, got {declaration!r}")


def unregister(name):
    """Remove a declared task or agent (tests declare their own), and its comparisons."""
    if name in TASKS:
        del TASKS[name]
    else:
        del AGENTS[name]
        COMPARISONS[:] = [c for c in COMPARISONS if name not in (c.treatment, c.baseline)]


def agent_of(name):
    """The declaration of agent `name`; ValueError naming the valid ones otherwise."""
    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; valid agents: {', '.join(AGENTS)}")
    return AGENTS[name]

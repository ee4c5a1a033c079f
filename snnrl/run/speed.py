"""The machine's speed in the budget's unit (design §8): a benchmark of a second or two that
times what a full default run spends its time on, each part as a rate, combined by the
parts' shares of the reference run's time into one speed, REFERENCE_SPEED on a machine
that does the run's work as fast as the reference machine.

    from snnrl.run.speed import measure
    reading = measure(np.random.default_rng(0))
    reading.speed              # the budget's unit (12,000 on the reference machine)
    reading.rates["pymunk"]    # reach control steps/s on one core: the older unit S

The parts, each on one core (one BLAS thread) on inputs drawn from the one generator:

    pymunk         reach control steps/s, random actions, resets included (the older S)
    update_hybrid  updates/s of the hybrid agent at the default sizes (Protocol(), batch 128)
    update_ddpg    the same of the DDPG agent
    acting         actions/s at batch 1 with exploration noise, as a training acts, the
                   hybrid and the DDPG actor in turns
    evaluation     control steps/s of lockstep evaluation steps (evaluation.rollout's work):
                   each actor noise-free on EVALUATION_ENVS reach environments in one batch

A run of N processes takes its readings with N readers at once (`measure_together`), each
on a core of its own if the machine has them free: what other work takes from the run's
processes it takes from the readers too, so a busy core lowers the speed as it lengthens
the run (design §8).

The run's time here is the reference run's there times sum_p share_p x reference_p / rate_p
(each part's time scales with its own rate), so the speed is REFERENCE_SPEED over that sum.
"""

import math
import multiprocessing
import queue
import time
from dataclasses import dataclass

import numpy as np

from snnrl.autograd import no_grad
from snnrl.blas import single_thread
from snnrl.experiments import Protocol, make_agent
from snnrl.placements import jitter
from snnrl.results.metrics import BUDGET_MINUTES, REFERENCE_SPEED
from snnrl.tasks import TASKS, make_env

PARTS = ("pymunk", "update_hybrid", "update_ddpg", "acting", "evaluation")

# The parts' shares of the reference run's process time and the reference machine's rates
# (per second), both from benchmarks/speed_shares.py (design §8 says where they come from).
SHARES = {"pymunk": 0.032, "update_hybrid": 0.532, "update_ddpg": 0.267, "acting": 0.046, "evaluation": 0.123}
REFERENCE_RATES = {"pymunk": 11_360.0, "update_hybrid": 96.79, "update_ddpg": 207.6, "acting": 7020.0,
                   "evaluation": 7964.0}

# How much of each part one reading times (a second or two).
STEPS, UPDATES, ACTIONS, EVALUATION_ENVS, EVALUATION_STEPS = 2000, 24, 300, 50, 10
WARM_UPDATES, BUFFER = 4, 512   # updates untimed first (allocations), transitions to sample from


@dataclass(frozen=True)
class Reading:
    """One measurement: the combined speed, and each part's rate per second."""

    speed: float
    rates: dict


def check_rates(rates, name="rates"):
    """`rates` must give every part a positive finite rate, and nothing else."""
    if not isinstance(rates, dict) or set(rates) != set(PARTS):
        got = sorted(rates) if isinstance(rates, dict) else type(rates).__name__
        raise ValueError(f"{name} must give a rate for each of {', '.join(PARTS)}; got {got}")
    bad = {p: r for p, r in rates.items() if not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0)}
    if bad:
        raise ValueError(f"{name}: every rate must be a positive finite number per second; got {bad}")


def check_shares(shares):
    """Non-negative shares of every part that sum to 1."""
    if not isinstance(shares, dict) or set(shares) != set(PARTS):
        raise ValueError(f"shares must give a share for each of {', '.join(PARTS)}; got {shares!r}")
    if any(not (isinstance(s, (int, float)) and s >= 0) for s in shares.values()):
        raise ValueError(f"shares must be non-negative numbers; got {shares}")
    if abs(sum(shares.values()) - 1.0) > 1e-6:
        raise ValueError(f"shares must sum to 1; they sum to {sum(shares.values())}")


def combine(rates, shares=None, reference=None):
    """The speed of `rates` ({part: per second}): REFERENCE_SPEED / sum_p share_p x
    reference_p / rate_p, the reference run's time on the reference machine over its time
    at `rates` (None: SHARES, REFERENCE_RATES)."""
    shares, reference = shares or SHARES, reference or REFERENCE_RATES
    check_rates(rates)
    check_rates(reference, "reference")
    check_shares(shares)
    return REFERENCE_SPEED / sum(shares[p] * reference[p] / rates[p] for p in PARTS)


def step_rate(task, rng, steps=STEPS):
    """Control steps/s of `task`, uniform random actions, resets included (of reach: the
    older S)."""
    env = make_env(task, seed=int(rng.integers(2 ** 31)))
    env.reset()
    actions = rng.uniform(-1.0, 1.0, (steps, env.act_dim))
    start = time.perf_counter()
    for action in actions:
        if any(env.step(action)[2:4]):   # terminated or truncated
            env.reset()
    return steps / (time.perf_counter() - start)


def learner(kind, rng):
    """A reach learner of `kind` at the default sizes, past warm-up, its buffer holding
    BUFFER random transitions (an update's cost does not depend on the values)."""
    agent = make_agent("reach", kind, Protocol(), rng)
    agent.steps = agent.config.warmup_steps   # acting uses the actor, not random actions
    dims = (agent.obs_dim, agent.act_dim, agent.obs_dim)
    for _ in range(BUFFER):
        obs, act, next_obs = (rng.uniform(-1, 1, d).astype(np.float32) for d in dims)
        agent.buffer.add(obs, act, float(rng.normal()), next_obs, bool(rng.random() < 0.05))
    return agent


def update_rate(agent, rng, updates=UPDATES):
    """Updates/s at the agent's batch size, on samples of its buffer drawn beforehand."""
    batches = [agent.buffer.sample(agent.config.batch_size, rng) for _ in range(WARM_UPDATES + updates)]
    for batch in batches[:WARM_UPDATES]:
        agent.update(*batch)
    start = time.perf_counter()
    for batch in batches[WARM_UPDATES:]:
        agent.update(*batch)
    return updates / (time.perf_counter() - start)


def acting_rate(agents, rng, actions=ACTIONS):
    """Actions/s at batch 1 with exploration noise, the agents in turns."""
    observations = rng.uniform(-1, 1, (actions, agents[0].obs_dim)).astype(np.float32)
    start = time.perf_counter()
    for i, obs in enumerate(observations):
        agents[i % len(agents)].act(obs, explore=True)
    return actions / (time.perf_counter() - start)


def evaluation_rate(agents, rng, envs=EVALUATION_ENVS, steps=EVALUATION_STEPS):
    """Control steps/s of lockstep evaluation steps: each agent's actor, noise-free, acts on
    `envs` jittered reach evaluation environments in one batch and each of them steps,
    restarted when its episode ends, `steps` times (evaluation.rollout's work at a full
    batch, the same whatever the actor does)."""
    configs = TASKS["reach"].evaluation
    seconds = 0.0
    for agent in agents:
        options = [jitter(configs[k % len(configs)], rng) for k in range(envs)]
        worlds = [make_env("reach") for _ in options]
        obs = np.stack([env.reset(options=o)[0] for env, o in zip(worlds, options)])
        start = time.perf_counter()
        for _ in range(steps):
            with no_grad():
                actions = agent.actor(obs).data
            for i, (env, action) in enumerate(zip(worlds, actions)):
                obs[i], _, terminated, truncated, _ = env.step(action)
                if terminated or truncated:
                    obs[i] = env.reset(options=options[i])[0]
        seconds += time.perf_counter() - start
    return len(agents) * envs * steps / seconds


def check_counts(**counts):
    for name, value in counts.items():
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")


@single_thread()   # as a run's jobs run: one BLAS thread
def measure_rates(rng, steps=STEPS, updates=UPDATES, actions=ACTIONS, envs=EVALUATION_ENVS,
                  evaluation_steps=EVALUATION_STEPS):
    """{part: rate per second} of one reading."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {rng!r}")
    check_counts(steps=steps, updates=updates, actions=actions, envs=envs, evaluation_steps=evaluation_steps)
    agents = [learner("hybrid", rng), learner("ddpg", rng)]
    return {"pymunk": step_rate("reach", rng, steps),
            "update_hybrid": update_rate(agents[0], rng, updates),
            "update_ddpg": update_rate(agents[1], rng, updates),
            "acting": acting_rate(agents, rng, actions),
            "evaluation": evaluation_rate(agents, rng, envs, evaluation_steps)}


def measure(rng=None, **counts):
    """One Reading; `rng` None: a generator of seed 0, so every reading times the same work."""
    rates = measure_rates(np.random.default_rng(0) if rng is None else rng, **counts)
    return Reading(combine(rates), rates)


def _reader(barrier, results):
    """One of measure_together's readers: start with the others, report this reading's rates."""
    try:
        barrier.wait(timeout=60)
        results.put(measure_rates(np.random.default_rng(0)))
    except BaseException as err:   # the parent raises it; a reader never hangs the run
        results.put(f"{type(err).__name__}: {err}")


def measure_together(processes=1, timeout=120.0):
    """One Reading of `processes` readers at once, each a forked process timing the same
    work: the speed is the mean of theirs, each rate the mean of theirs (one: measure())."""
    check_counts(processes=processes)
    if processes == 1:
        return measure()
    context = multiprocessing.get_context("fork")
    barrier, results = context.Barrier(processes), context.Queue()
    readers = [context.Process(target=_reader, args=(barrier, results), daemon=True) for _ in range(processes)]
    for reader in readers:
        reader.start()
    try:
        rates = [results.get(timeout=timeout) for _ in readers]
    except queue.Empty:
        raise RuntimeError(f"a machine-speed reader gave no reading within {timeout:.0f} s") from None
    finally:
        for reader in readers:
            reader.join(timeout=5)
            if reader.is_alive():
                reader.kill()
    failed = [r for r in rates if isinstance(r, str)]
    if failed:
        raise RuntimeError(f"a machine-speed reader failed: {failed[0]}")
    return Reading(float(np.mean([combine(r) for r in rates])),
                   {p: float(np.mean([r[p] for r in rates])) for p in PARTS})


class Readings:
    """A run's readings of the machine speed, each logged as it is taken (`measure`: a
    function returning a Reading, a test's fixed ones; None: measure_together(readers))."""

    def __init__(self, started, log, measure=None, clock=time.time, readers=1):
        self.started, self.log, self.clock, self.readers = started, log, clock, readers
        self.measure = measure or (lambda: measure_together(readers))   # None: `readers` at once
        self.entries = []

    def read(self, at):
        """Measure now; `at` names the moment ("at the start", "after the jobs", ...)."""
        reading = self.measure()
        self.entries.append({"at": at, "seconds": self.clock() - self.started, "speed": reading.speed,
                             "rates": reading.rates, "readers": self.readers})
        together = f", {self.readers} readers at once" if self.readers > 1 else ""
        self.log(f"[run] machine speed {reading.speed:,.0f} {at} (design §8; {REFERENCE_SPEED:,} on the "
                 f"reference machine{together}); reach {reading.rates['pymunk']:,.0f} control steps/s on one core, "
                 f"the older S")
        return reading

    def summary(self, wall_s):
        return run_speed(self.entries, wall_s)


def mean_over_time(times, values):
    """The time-weighted mean of `values` read at `times` (in order), linear between
    readings; one reading (or none apart in time): their mean."""
    span = times[-1] - times[0]
    if span <= 0:
        return float(np.mean(values))
    area = sum((t1 - t0) * (v0 + v1) / 2 for t0, t1, v0, v1 in zip(times, times[1:], values, values[1:]))
    return area / span


def run_speed(readings, wall_s):
    """metrics.json's "speed" of a run from its readings, [{"at": phase, "seconds": since
    the start, "speed": ..., "rates": {...}}] in order: how the speed moved (min, max), its
    mean over the run's time, the run's normalised minutes (wall minutes x mean /
    REFERENCE_SPEED) and the budget's minutes at that mean."""
    if not readings:
        raise ValueError("a run's speed needs at least one reading")
    times = [r["seconds"] for r in readings]
    if times != sorted(times):
        raise ValueError(f"readings must be in the order they were taken; their times: {times}")
    speeds = [r["speed"] for r in readings]
    mean = mean_over_time(times, speeds)
    reach = [r["rates"]["pymunk"] for r in readings]
    return {"readings": readings, "min": min(speeds), "max": max(speeds), "mean": mean,
            "normalised_minutes": wall_s / 60 * mean / REFERENCE_SPEED,
            "budget_minutes": BUDGET_MINUTES * REFERENCE_SPEED / mean,
            "reach_min": min(reach), "reach_max": max(reach)}

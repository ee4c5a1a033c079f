"""The experimental protocol (SPEC §7): train an agent on a task's training
environments, pick its checkpoint, evaluate it on the 10 evaluation environments, and
chain reach -> scripted grasp -> transfer in one episode.

Two agents: "hybrid" (spiking actor, deep critic: the paper's) and "ddpg" (deep actor,
deep critic: classical DDPG). Both are trained by the same `DDPG` class with the same
settings; only the actor differs.
"""

import hashlib
import json
import sys
import time
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from snnrl.autograd import no_grad
from snnrl.ddpg import DDPG, PLAIN, DDPGConfig, read_checkpoint, save_npz_atomic
from snnrl.lif import SpikingActor
from snnrl.nets import MLP
from snnrl.configs import EVAL_CONFIGS, LOW_STARTS, TASKS, TRAIN_CONFIGS, jitter
from snnrl.tasks import env_settings, make_env

AGENTS = ("hybrid", "ddpg")
# Variants of reach trained beside the main agents (reproduce.py --ablations):
# label -> (agent, Protocol fields to change); "plain" switches off ddpg.PLAIN's options,
# "ddpg" changes DDPGConfig fields.
WHITE_NOISE = {"noise_theta": 0.0, "noise_start": 0.5}   # the former default: white, 0.5 -> 0.1
ABLATIONS = {
    "hybrid-rate": ("hybrid", {"decoding": "rate"}),          # Tang et al.'s rate decoding
    "hybrid-bernoulli": ("hybrid", {"encoding": "bernoulli"}),  # Tang et al.'s input spikes
    "hybrid-plain": ("hybrid", {"plain": True}),              # no TD3 stabilisers
    "hybrid-white": ("hybrid", {"ddpg": WHITE_NOISE}),        # uncorrelated noise, std 0.5
    "ddpg-plain": ("ddpg", {"plain": True}),                  # Lillicrap et al.'s DDPG
}
EVAL_TRIALS = {"reach": 50, "transfer": 17, "end_to_end": 50}   # §4.1, §4.2; SPEC §7


@dataclass
class Protocol:
    """Settings of a run. Defaults follow the paper where it is explicit (SPEC §2.10, §7).

    episodes_per_env: training episodes per training environment (§3.2: 100).
    eval_trials:      trials per evaluation environment; None = the paper's (reach 50, transfer 17).
    actor_hidden:     hidden widths of either actor (SPEC §5; Tang et al. 256-256-256).
    timesteps:        spiking actor's T (Tang et al.: 5).
    encoding:         spiking actor's input encoding (SPEC §6: "deterministic" by default;
                      `reproduce.py --ablations`, reach, seeds 0-2: Bernoulli 0.92,
                      deterministic 0.88; with white exploration noise 0.78 and 0.86, with
                      that and the reach box gain of 1 0.82 and 0.72: differences within
                      the spread over seeds, and the sign changes). On tuning seeds 3-14
                      (validation / low start, as in tasks.RewardConfig's table) Bernoulli
                      is clearly worse: 0.87 / 0.38 against 0.97 / 0.85.
    decoding:         spiking actor's output decoding: "population" (PopSAN's 10 neurons per
                      action and a learned readout). Tang et al.'s rate decoding: ablations
                      0.51 on reach (seeds 0.00, 0.53, 1.00; seed 0 times out in every trial).
    select_every:     episodes between noise-free checks on the training environments;
                      the best check's weights are the evaluated checkpoint (SPEC §6), ties
                      broken on configs.LOW_STARTS. Every 5 episodes, reach's tuning seeds 3-7
                      (validation / low start as in tasks.RewardConfig's table): 0.98 / 0.90
                      against 1.00 / 0.99 (then the checks drew the training's jitter stream,
                      so this changed the training too). Again on the same trainings (the
                      weights kept every 5 episodes, each scored afterwards as a check would
                      and on those sets, 2 trials each, seeds 3-12): every 5 0.99 / 0.97
                      against every 10 0.99 / 0.98. The more checks, the more lucky ones
                      (seed 5: 0.80 against 0.97). Picking each training's weights by the
                      held-out low-start set itself would give 0.997 and 0.990: the rule
                      already finds nearly the best weights a training has; what is left
                      are trainings that never learn the low approach well.
    select_trials:    trials per training environment (and per low start) in each check.
    update_every:     environment steps per gradient update, per task. end_to_end's
                      failing episodes run to the 400-step limit, so 400 episodes are up
                      to 160k steps; one update per 16 steps brought the full run from
                      41 to 22.5 min on 2 cores, on a machine that ran reach in
                      benchmarks/bench_world.py at 17,755 control steps/s (on one that
                      runs it at 5,992 the full run takes 50.3 min). Measured: with one
                      per 4 steps (4x the updates) both agents also succeed in 0 of 500
                      evaluation trials, 3 seeds. Reach needs its update per step: with
                      one per 2 steps (34% less training time), hybrid, tuning seeds 3-8,
                      best check on validation / low starts (tasks.RewardConfig's table)
                      0.78 / 0.48 against 0.97 / 0.93, still improving at the end.
    ddpg:             the DDPG hyperparameters, the same for both agents.
    """

    episodes_per_env: int = 100
    eval_trials: dict = None
    actor_hidden: tuple = (256, 256)
    timesteps: int = 5
    encoding: str = "deterministic"
    decoding: str = "population"
    select_every: int = 10
    select_trials: int = 3
    update_every: dict = field(default_factory=lambda: {"reach": 1, "transfer": 1, "end_to_end": 16})
    ddpg: DDPGConfig = field(default_factory=DDPGConfig)

    def trials(self, task):
        return (self.eval_trials or EVAL_TRIALS)[task]

    def to_dict(self):
        d = asdict(self)
        d["ddpg"] = self.ddpg.to_dict()
        return d


def ablation_protocol(protocol, changes):
    """`protocol` with an ablation's changes (ABLATIONS)."""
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
    """The spiking actor (hybrid) or an MLP with tanh output (classical DDPG)."""
    check_choice("agent", agent, AGENTS)
    if agent == "hybrid":
        return SpikingActor(obs_dim, act_dim, protocol.actor_hidden, protocol.timesteps,
                            protocol.encoding, rng=rng, decoding=protocol.decoding)
    return MLP((obs_dim,) + tuple(protocol.actor_hidden) + (act_dim,), "relu", "tanh", rng=rng)


def make_agent(task, agent, protocol, rng):
    env = make_env(task)
    actor = make_actor(agent, env.obs_dim, env.act_dim, protocol, rng)
    return DDPG(actor, env.obs_dim, env.act_dim, protocol.ddpg, rng)


def train(task, agent, seed, protocol=None, progress=None):
    """Train one agent on one task with the paper's budget (SPEC §2.10, §7).

    Episodes cycle through TRAIN_CONFIGS[task], each with the per-trial jitter of
    SPEC §2.9. Every `select_every` episodes the noise-free policy is tried on every
    training environment; the weights of the best such check are kept as the checkpoint
    to evaluate, as Tang et al. did (SPEC §6), beside the final weights. Among checks with
    the same training success, the better one on the low starts over the training boxes
    (configs.LOW_STARTS) wins, then the later one. The checks draw random streams of their
    own and act without noise, so they leave the training as it would be without them
    (with Bernoulli input spikes they do draw the actor's stream).
    `progress(dict)` is called after every episode.
    """
    check_choice("task", task, TASKS)
    protocol = protocol or Protocol()
    root = np.random.default_rng(seed)
    # the checks draw streams of their own: how often they run leaves the training as it is
    agent_rng, env_rng, jitter_rng, low_rng, check_rng = root.spawn(5)
    cfg = replace(protocol.ddpg, update_every=protocol.update_every[task])
    protocol = replace(protocol, ddpg=cfg)
    learner = make_agent(task, agent, protocol, agent_rng)
    env = make_env(task, seed=int(env_rng.integers(2 ** 31)))
    configs = TRAIN_CONFIGS[task]
    episodes = protocol.episodes_per_env * len(configs)
    curve = {"return": [], "success": [], "steps": [], "event": []}
    checks, low_checks = [], []
    best = (None, None)
    start = time.perf_counter()
    for episode in range(episodes):
        options = jitter(configs[episode % len(configs)], jitter_rng)
        obs, info = env.reset(options=options)
        total, steps = 0.0, 0
        while True:
            action = learner.act(obs, explore=True)
            next_obs, reward, terminated, truncated, info = env.step(action)
            # store `terminated` only: a time-limit truncation is not a terminal state
            learner.observe(obs, action, reward, next_obs, terminated, truncated)
            obs, total, steps = next_obs, total + reward, steps + 1
            if terminated or truncated:
                break
        curve["return"].append(total)
        curve["success"].append(bool(info["success"]))
        curve["steps"].append(steps)
        curve["event"].append(info["event"])
        if (episode + 1) % protocol.select_every == 0 or episode + 1 == episodes:
            rate = check_success(task, learner, configs, protocol.select_trials, check_rng)
            low = check_success(task, learner, LOW_STARTS[task], protocol.select_trials, low_rng)
            checks.append((episode + 1, rate))
            low_checks.append((episode + 1, low))
            key = check_order(checks[-1], low_checks[-1])
            if best[0] is None or key > best[0]:
                best = (key, snapshot(learner.actor))
        if progress:
            progress({"task": task, "agent": agent, "seed": seed, "episode": episode + 1,
                      "episodes": episodes, "success": info["success"],
                      "elapsed": time.perf_counter() - start, "checks": checks,
                      "low_start_checks": low_checks})
    best_check, _, best_episode = best[0]
    best_low = dict(low_checks)[best_episode]       # None in a task without low starts
    return {"task": task, "agent": agent, "seed": seed, "curve": curve, "checks": checks,
            "low_start_checks": low_checks, "best_episode": best_episode,
            "best_check": best_check, "best_low_start_check": best_low,
            "best_actor": best[1], "final_actor": snapshot(learner.actor),
            "env_steps": learner.steps, "updates": learner.updates,
            "wall_s": time.perf_counter() - start}


def check_order(check, low_start_check):
    """How checks rank (SPEC §6): training-environment success, then success on the low
    starts (configs.LOW_STARTS; a task without them: None, no tie-break), then the later
    episode. Both are (episode, rate)."""
    return check[1], low_start_check[1] or 0.0, check[0]


def snapshot(actor):
    return {k: t.data.copy() for k, t in actor.state_dict().items()}


def digest(state):
    """A short fingerprint of a snapshot's weights: evaluation records name the actor."""
    h = hashlib.sha256()
    for key in sorted(state):
        h.update(key.encode())
        h.update(np.ascontiguousarray(state[key]).tobytes())
    return h.hexdigest()[:16]


def check_success(task, learner, configs, trials, rng):
    """Noise-free success rate on `configs`, `trials` jittered runs each (None if none)."""
    if not configs:
        return None
    options = [jitter(config, rng) for config in configs for _ in range(trials)]
    records = rollout([make_env(task) for _ in options], learner.actor, options)
    return float(np.mean([r["success"] for r in records]))


# ---- evaluation (SPEC §7, §2.8, §2.9) ---------------------------------------------------

def load_actor(task, agent, state, protocol, rng):
    """An actor for task with the weights `state` (a snapshot or a checkpoint's)."""
    env = make_env(task)
    actor = make_actor(agent, env.obs_dim, env.act_dim, protocol, rng)
    actor.load_state_dict(state)
    return actor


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


def evaluate(task, actor, trials=None, seed=0, configs=None, tally=None):
    """Every evaluation environment of task x trials, each trial jittered (SPEC §2.9).
    Returns a list (one per environment) of lists of trial records."""
    check_choice("task", task, TASKS)
    configs = EVAL_CONFIGS[task] if configs is None else configs
    trials = trials or EVAL_TRIALS[task]
    rng = np.random.default_rng([seed, TASKS.index(task)])
    results = []
    for config in configs:
        envs = [make_env(task) for _ in range(trials)]
        results.append(rollout(envs, actor, [jitter(config, rng) for _ in range(trials)], tally))
    return results


def evaluate_chained(reach_actor, transfer_actor, trials, seed=0, configs=None):
    """Beyond the paper: reach, the scripted grasp, then transfer, in one episode, on
    the reach evaluation environments (each has a goal). Success = the box carried to
    the goal; time = the whole episode's simulated time, grasp included."""
    configs = EVAL_CONFIGS["reach"] if configs is None else configs
    rng = np.random.default_rng([seed, len(TASKS)])
    results = []
    for config in configs:
        reach_envs = [make_env("reach") for _ in range(trials)]
        records = rollout(reach_envs, reach_actor, [jitter(config, rng) for _ in range(trials)])
        held = []
        for env, record in zip(reach_envs, records):
            if record["success"] and not env.world.grasp():
                record.update(success=False, event="grasp failed", time=None)
            elif record["success"]:
                held.append((env, record))
        if held:
            transfer_envs = [make_env("transfer") for _ in held]
            options = [{"world": env.world, "goal": config["goal"]} for env, _ in held]
            for (env, record), carried in zip(held, rollout(transfer_envs, transfer_actor, options)):
                record.update(success=carried["success"], event=carried["event"],
                              time=env.world.time if carried["success"] else None,
                              path=np.concatenate([record["path"], carried["path"]]))
        results.append(records)
    return results


def summarise(results):
    """The paper's table entries from evaluate()'s records (SPEC §7): success per
    environment, its mean and std over environments, execution time of successes."""
    per_env_success = [float(np.mean([r["success"] for r in env])) for env in results]
    times = [[r["time"] for r in env if r["success"]] for env in results]
    per_env_time = [float(np.mean(t)) if t else None for t in times]
    all_times = [t for env in times for t in env]
    return {"success_mean": float(np.mean(per_env_success)), "success_std": float(np.std(per_env_success)),
            "time_mean": float(np.mean(all_times)) if all_times else None,
            "time_std": float(np.std(all_times)) if all_times else None,
            "per_env_success": per_env_success, "per_env_time": per_env_time}


# ---- files: training checkpoints and evaluation records ---------------------------------

def save_training(path, result, protocol):
    """The trained actors (best-check and final weights), the curve, the protocol, the env
    settings, the training configurations and the low starts that break ties among checks,
    in one .npz written atomically; `load_training` refuses one made with other settings."""
    arrays = {f"best/{k}": v for k, v in result["best_actor"].items()}
    arrays.update({f"final/{k}": v for k, v in result["final_actor"].items()})
    meta = {k: v for k, v in result.items() if k not in ("best_actor", "final_actor")}
    arrays["header"] = np.array(json.dumps({"meta": meta, "protocol": protocol.to_dict(),
                                            "env": env_settings(result["task"]),
                                            "configs": TRAIN_CONFIGS[result["task"]],
                                            "low_starts": LOW_STARTS[result["task"]]}))
    save_npz_atomic(path, arrays)


def training_settings(protocol_dict, task):
    """What shapes a training run of task: the protocol without the evaluation's trials
    and with only this task's update_every (so changing those does not void the others)."""
    d = json.loads(json.dumps(protocol_dict))   # tuples -> lists, as read back from a header
    d.pop("eval_trials", None)
    d["update_every"] = d["update_every"][task]
    return d


def load_training(path, protocol):
    """train()'s result from save_training(); ValueError if made with other settings."""
    header, arrays = read_checkpoint(path)
    task = header.get("meta", {}).get("task")
    low_starts = header.get("low_starts", [])   # none from before the tie-break, as transfer's still
    if task not in TASKS or "protocol" not in header or \
            training_settings(header["protocol"], task) != training_settings(protocol.to_dict(), task) or \
            header.get("env") != json.loads(json.dumps(env_settings(task))) or \
            header.get("configs") != json.loads(json.dumps(TRAIN_CONFIGS[task])) or \
            low_starts != json.loads(json.dumps(LOW_STARTS[task])):
        raise ValueError(f"{path} was trained with other settings")
    result = dict(header["meta"])
    for part in ("best", "final"):
        result[f"{part}_actor"] = {k.split("/", 1)[1]: v for k, v in arrays.items()
                                   if k.startswith(part + "/")}
    return result


def save_records(path, results, extra=None):
    """evaluate()'s records (envs x trials) as flat arrays in an .npz, atomically."""
    flat = [(e, t, r) for e, env in enumerate(results) for t, r in enumerate(env)]
    paths = [r["path"] for _, _, r in flat]
    arrays = {
        "env": np.array([e for e, _, _ in flat], np.int32),
        "success": np.array([r["success"] for _, _, r in flat], bool),
        "event": np.array([str(r["event"]) for _, _, r in flat]),
        "time": np.array([np.nan if r["time"] is None else r["time"] for _, _, r in flat]),
        "path_len": np.array([len(p) for p in paths], np.int32),
        "paths": np.concatenate(paths) if paths else np.zeros((0, 2), np.float32),
        "header": np.array(json.dumps(extra or {})),
    }
    save_npz_atomic(path, arrays)


def load_records(path):
    """(results, extra) as written by save_records."""
    header, a = read_checkpoint(path)
    ends = np.cumsum(a["path_len"])
    results = [[] for _ in range(int(a["env"].max()) + 1 if len(a["env"]) else 0)]
    for i, e in enumerate(a["env"]):
        results[e].append({"success": bool(a["success"][i]),
                           "event": None if a["event"][i] == "None" else str(a["event"][i]),
                           "time": None if np.isnan(a["time"][i]) else float(a["time"][i]),
                           "path": a["paths"][ends[i] - a["path_len"][i]:ends[i]]})
    return results, header


# ---- jobs of a full run (reproduce.py), each resumable from its files -------------------

def say(line, flush=True):
    """print() for parallel jobs: the line and its newline in one write, so that lines
    from two processes do not run together (print writes them apart, which an unbuffered
    stdout passes on as two writes)."""
    sys.stdout.write(line + "\n")
    if flush:
        sys.stdout.flush()


def progress_printer(prefix, every=10, log=say):
    """A train() progress callback printing `prefix` (task, agent, seed), episode, recent
    success and an ETA."""
    history = []

    def callback(p):
        history.append(bool(p["success"]))
        episode, episodes = p["episode"], p["episodes"]
        if episode % every and episode != episodes:
            return
        eta = p["elapsed"] / episode * (episodes - episode)
        lows = p.get("low_start_checks") or [(c[0], None) for c in p["checks"]]
        best = max(zip(p["checks"], lows), key=lambda c: check_order(*c)) if p["checks"] else None
        low_text = f" (low starts {best[1][1]:.2f})" if best and best[1][1] is not None else ""
        best_text = f"best check {best[0][1]:.2f}{low_text} @ {best[0][0]}" if best else "no check yet"
        log(f"{prefix} episode {episode}/{episodes}  "
            f"success (last 20) {np.mean(history[-20:]):.2f}  {best_text}  "
            f"{p['elapsed']:.0f} s, ETA {eta:.0f} s", flush=True)
    return callback


def job_paths(out_dir, task, agent, seed):
    name = f"{task}-{agent}-seed{seed}.npz"
    return out_dir / "checkpoints" / name, out_dir / "evals" / name


def training_job(task, agent, seed, protocol, out_dir, retrain=False, log=say, label=None):
    """Train (or reuse the finished checkpoint of) one agent on one task; returns
    (train result, True if it was trained now). `label` names a variant's files."""
    label = label or agent
    checkpoint, _ = job_paths(out_dir, task, label, seed)
    prefix = f"[{task} {label} seed {seed}]"
    if checkpoint.exists() and not retrain:
        try:
            result = load_training(checkpoint, protocol)
            log(f"{prefix} reusing {checkpoint}", flush=True)
            return result, False
        except ValueError as err:
            log(f"{prefix} {err}: training again", flush=True)
    checkpoint.parent.mkdir(parents=True, exist_ok=True)
    result = train(task, agent, seed, protocol, progress_printer(prefix, log=log))
    save_training(checkpoint, result, protocol)
    return result, True


def evaluation_job(task, agent, seed, protocol, out_dir, result, fresh, log=say, label=None):
    """Evaluate the best-check actor (records kept) and the final actor (summary only) on
    the evaluation environments; reuses saved records of the same actor and trials unless
    the training is fresh. Where the best check is the final one (every transfer and
    end_to_end training of the default run) the final actor is not run a second time."""
    label = label or agent
    _, path = job_paths(out_dir, task, label, seed)
    key = {"trials": protocol.trials(task), "actor": digest(result["best_actor"])}
    if path.exists() and not fresh:
        records, extra = load_records(path)
        if all(extra.get(k) == v for k, v in key.items()):
            return records, extra
    rng = np.random.default_rng(seed)
    tally = SpikeTally()
    best = load_actor(task, agent, result["best_actor"], protocol, rng)
    records = evaluate(task, best, key["trials"], seed, tally=tally)
    if digest(result["final_actor"]) == key["actor"] and protocol.encoding == "deterministic":
        final = summarise(records)   # the same weights, the same trials: the same records
    else:   # other weights, or Bernoulli input spikes (drawn anew from the actor's stream)
        final = load_actor(task, agent, result["final_actor"], protocol, rng)
        final = summarise(evaluate(task, final, key["trials"], seed))
    extra = {**key, "final": final,
             "spikes_per_action": [s.tolist() for s in tally.per_action()] if tally.sums else None,
             "actions": tally.actions}
    path.parent.mkdir(parents=True, exist_ok=True)
    save_records(path, records, extra)
    s = summarise(records)
    log(f"[{task} {label} seed {seed}] evaluated: success {s['success_mean']:.3f} "
        f"± {s['success_std']:.3f} (final checkpoint {extra['final']['success_mean']:.3f})", flush=True)
    return records, extra


def chained_job(agent, seed, protocol, out_dir, reach, transfer, fresh, log=say):
    """The chained evaluation of one (agent, seed) from its reach and transfer actors."""
    _, path = job_paths(out_dir, "chained", agent, seed)
    key = {"trials": protocol.trials("end_to_end"),
           "actors": [digest(reach["best_actor"]), digest(transfer["best_actor"])]}
    if path.exists() and not fresh:
        records, extra = load_records(path)
        if all(extra.get(k) == v for k, v in key.items()):
            return records, extra
    rng = np.random.default_rng(seed)
    reach_actor = load_actor("reach", agent, reach["best_actor"], protocol, rng)
    transfer_actor = load_actor("transfer", agent, transfer["best_actor"], protocol, rng)
    records = evaluate_chained(reach_actor, transfer_actor, key["trials"], seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_records(path, records, key)
    log(f"[chained {agent} seed {seed}] evaluated: success {summarise(records)['success_mean']:.3f}", flush=True)
    return records, key

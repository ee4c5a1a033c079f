"""Why end_to_end fails, and what end_to_end_learned and end_to_end_reward change:
instrument the training episodes of any of them (docs/tuning.md#end-to-end-diagnosis,
docs/tuning.md#end-to-end-from-the-reward-alone).

    python benchmarks/e2e_diagnosis.py [--task end_to_end] [--agent hybrid] [--seeds 3-5] [--episodes 100] [--block 100]
    python benchmarks/e2e_diagnosis.py --task end_to_end_reward --lever '{"her_k": 0}' --seeds 3

Trains with experiments.train on a copy of the task whose environment watches every
step (the same random streams, so the same training). Per block of training episodes,
pooled over seeds: the outcome shares, the nearest approach of the grasp point to the box
centre (median and the share within 1 cm), the steps with the fingers open (half-opening
> 27 mm) within 3 cm of the box, the steps in Eq. 6's grasp case (R_dis <= d_th), the
steps holding the box (both contacts) and the episodes that held it, and each knock by
its cause, read from the geometry at the step the box started to move:

    tip above   a finger's lower end came down onto the box's top face
    side        a finger beside the box struck it while the gantry moved
    closing     the box between the fingers was pushed while they closed
    palm        the palm (past the box's far side) pushed it
    other       none of these

Tuning seeds only (3-14): the report uses 0-2. end_to_end_learned's restarted episodes
start where the demonstrator handed over; end_to_end_reward's "restarted" ones start with
the box held or between the open fingers (the columns "held start", "around start"), and
the learning curve under the table is its checks (success on the training placements,
noise-free) with the curriculum's level. `--lever` (end_to_end_reward) changes its
RewardScheme's fields, a JSON object, as e2e_study.py's "scheme" does.
"""

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"

import argparse                                                        # noqa: E402
import json                                                            # noqa: E402
import math                                                            # noqa: E402
import subprocess                                                      # noqa: E402
import sys                                                             # noqa: E402
import time                                                            # noqa: E402
from pathlib import Path                                               # noqa: E402

import numpy as np                                                     # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from dataclasses import replace                                       # noqa: E402

from snnrl.env import DIST_FULL, DIST_KNEE                              # noqa: E402
from snnrl.experiments import AGENTS, Protocol, ablation_protocol, train  # noqa: E402
from snnrl.exploration import EntropyNoise                             # noqa: E402
from snnrl.registry import register, unregister                        # noqa: E402
from snnrl.tasks import TASKS                                          # noqa: E402
from snnrl.world import BOX_SIZE, FINGER_ABOVE, FINGER_WIDTH, PAD_BELOW  # noqa: E402
from tune import low_start_configs, parse_seeds, success, validation_configs  # noqa: E402

OPEN = 0.027           # m, half-opening that lets the box pass between the fingers
NEAR = 0.03            # m, "within a few cm of the box"
MOVED = 0.0005         # m, box displacement per step that counts as moving
CAUSES = ("tip above", "side", "closing", "palm", "other")
HALF = 0.5 * BOX_SIZE


def knock_cause(before, after):
    """The cause of a knock from the snapshots before and after the step the box began to
    move in: where the gripper's shapes met the box at the end of that step."""
    gx, gy = after["grasp"]
    bx, by = after["box"]
    lx, rx = after["left_x"], after["right_x"]
    top, bottom = by + HALF, by - HALF
    low_end = gy - PAD_BELOW                          # the fingers' lower ends
    if gy + FINGER_ABOVE <= top + 0.006:              # the palm reaches the box
        return "palm"
    on_x = [lx - FINGER_WIDTH - 0.003 < bx + HALF and lx + 0.003 > bx - HALF,     # a finger's x span
            rx - 0.003 < bx + HALF and rx + FINGER_WIDTH + 0.003 > bx - HALF]   # meets the box's
    if any(on_x) and low_end >= top - 0.008 and before["grasp"][1] - PAD_BELOW >= top - 0.008:
        return "tip above"                            # came down onto the top face
    if any(on_x) and low_end < top:
        if lx < bx < rx and after["opening"] < before["opening"] - 0.0003:
            return "closing"                          # the box between closing fingers
        return "side"                                 # a finger beside the box, gantry moving
    return "other"


class Watch:
    """Per-episode statistics of one env's episodes (the training env: the one with most)."""

    def __init__(self):
        self.episodes = []
        self.knocks = []          # the snapshots around each knock, for --dump

    def snap(self, env):
        w = env.world
        return {"grasp": w.grasp_xy, "box": w.box_pose[:2], "left_x": w.left_xy[0],
                "right_x": w.right_xy[0], "opening": w.opening, "holding": w.holding}

    def start(self, env):
        self.trace = [self.snap(env)]
        nearest = math.dist(self.trace[0]["grasp"], self.trace[0]["box"])
        held, around = self.trace[0]["holding"], nearest < 0.01 and not self.trace[0]["holding"]
        self.stats = {"nearest": nearest, "open_near": 0, "grasp_case": 0, "holding": 0,
                      "held": held, "around": around,
                      "restarted": getattr(env, "demo_steps", 0) > 0 or held or around}

    def step(self, env, info):
        s, st = self.snap(env), self.stats
        self.trace.append(s)
        r = math.dist(s["grasp"], s["box"])
        st["nearest"] = min(st["nearest"], r)
        st["open_near"] += s["opening"] > OPEN and r < NEAR
        st["grasp_case"] += r <= env.rewards.d_th
        st["holding"] += s["holding"]
        if info["event"] is not None or info["success"]:
            st["event"], st["success"] = info["event"], bool(info["success"])
            st["cause"] = self.cause() if info["event"] == "collision" else None
            self.episodes.append(st)

    def cause(self):
        """The knock's first moving step: walk back while the box moved step by step."""
        k = len(self.trace) - 1
        while k > 1 and math.dist(self.trace[k - 1]["box"], self.trace[k - 2]["box"]) > MOVED:
            k -= 1
        cause = knock_cause(self.trace[k - 1], self.trace[k])
        self.knocks.append({"cause": cause, "onset": k, "trace": self.trace[max(0, k - 3):]})
        return cause


def table(episodes, block):
    head = ("episodes | restarted | held start | around start | goal | knock | timeout | "
            "nearest median (cm) | nearest < 1 cm | "
            "open steps near box | grasp-case steps | holding steps | episodes holding | "
            + " | ".join(f"knock: {c}" for c in CAUSES))
    lines = ["| " + head + " |", "|" + "---|" * (13 + len(CAUSES))]
    n_blocks = max(len(e) for e in episodes) // block
    for b in range(n_blocks):
        rows = [ep for seed in episodes for ep in seed[b * block:(b + 1) * block]]
        n = len(rows)
        events = [r["event"] for r in rows]
        knocks = [r["cause"] for r in rows if r["event"] == "collision"]
        cells = [f"{b * block + 1}-{(b + 1) * block}", f"{np.mean([r['restarted'] for r in rows]):.2f}",
                 f"{np.mean([r['held'] for r in rows]):.2f}", f"{np.mean([r['around'] for r in rows]):.2f}",
                 f"{events.count('goal') / n:.2f}", f"{events.count('collision') / n:.2f}",
                 f"{events.count('timeout') / n:.2f}",
                 f"{100 * np.median([r['nearest'] for r in rows]):.1f}",
                 f"{np.mean([r['nearest'] < 0.01 for r in rows]):.2f}",
                 f"{np.mean([r['open_near'] for r in rows]):.1f}",
                 f"{np.mean([r['grasp_case'] for r in rows]):.2f}",
                 f"{np.mean([r['holding'] for r in rows]):.2f}",
                 f"{np.mean([r['holding'] > 0 for r in rows]):.2f}"]
        cells += [str(knocks.count(c)) for c in CAUSES]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def watched(name, lever=None):
    """A copy of task `name` (its scheme's fields changed by `lever`) whose training env (the
    one made with a seed: experiments.train seeds it, checks and demonstrations do not)
    reports every step to a Watch."""
    base = TASKS[name]
    if lever:
        base = replace(base, scheme=replace(base.scheme, **lever))
    if base.scheme:
        base = replace(base, scheme=Recorded(base.scheme))

    class Watched(base.env):
        task = f"{name}:watched"

        def __init__(self, rewards=None, seed=None, max_episode_steps=None):
            super().__init__(rewards, seed, max_episode_steps)
            self.watch, self.resetting = None, False
            if seed is not None:
                self.watch = Watch()
                WATCHES.append(self.watch)

        def reset(self, seed=None, options=None):
            self.resetting = True         # a restart's demonstrator steps are not watched
            out = super().reset(seed, options)
            self.resetting = False
            if self.watch:
                self.watch.start(self)
            return out

        def step(self, action):
            out = super().step(action)
            if self.watch and not self.resetting:
                self.watch.step(self, out[4])
            return out

    return register(replace(base, name=Watched.task, env=Watched, generalise=False, generalisation=(),
                            table=None, row=None, views=False, figures=()))


class Recorded:
    """A task's scheme whose training runs are kept in SCHEME_RUNS (the curriculum is read)."""

    def __init__(self, scheme):
        self.scheme = scheme

    def settings(self):
        return self.scheme.settings()

    def begin(self, task, seed):
        run = self.scheme.begin(task, seed)
        if hasattr(run, "exploring"):          # keep the learner it builds (its exploration is read)
            exploring = run.exploring

            def kept(learner):
                LEARNERS.append(exploring(learner))
                return LEARNERS[-1]
            run.exploring = kept
        SCHEME_RUNS.append(run)
        return run


WATCHES, SCHEME_RUNS, LEARNERS = [], [], []
BANDS = ((0.0, 0.03), (0.03, 0.10), (0.10, float("inf")))   # m, the grasp point's distance from the box


def noise_summary(learner):
    """EntropyNoise's sigma(s), the mean of its entries, over the replay's observations by
    the grasp point's distance from the box (decoded from obs 0, 1: snnrl.env.dist
    inverted), and its mean log sigma and temperature at its first and last step."""
    obs = learner.buffer.obs[:len(learner.buffer)]
    gap = DIST_KNEE * np.expm1(np.abs(obs[:, :2]).astype(np.float64) * math.log1p(DIST_FULL / DIST_KNEE))
    r, sigma = np.hypot(gap[:, 0], gap[:, 1]), np.exp(learner.log_sigma(obs).data).mean(axis=1)
    bands = [(sigma[(r >= lo) & (r < hi)], lo, hi) for lo, hi in BANDS]
    parts = [f"{s.mean():.3f} at {lo * 100:g}-{hi * 100:g} cm ({s.size} states)" if s.size else
             f"none at {lo * 100:g}-{hi * 100:g} cm" for s, lo, hi in bands]
    ls, alpha = learner.mean_log_sigmas, learner.alphas
    return (f"entropy noise, sigma over the replay's states by distance from the box: {'; '.join(parts)}; "
            f"mean log sigma {ls[0]:.2f} -> {ls[-1]:.2f} (sigma {np.exp(ls[0]):.3f} -> {np.exp(ls[-1]):.3f}), "
            f"alpha {alpha[0]:.3g} -> {alpha[-1]:.3g} over {len(ls)} steps")
LEVELS = {}       # episode -> the curriculum's level then (end_to_end_reward)


def curve_printer(levels):
    """A train() progress callback that keeps the scheme's curriculum level per episode: read
    from the training's scheme run (SCHEME_RUNS)."""
    levels.clear()

    def callback(p):
        run = SCHEME_RUNS[-1] if SCHEME_RUNS else None
        if run is not None and hasattr(run, "level"):
            levels[p["episode"]] = run.level
    return callback


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", choices=["end_to_end", "end_to_end_learned", "end_to_end_reward"],
                        default="end_to_end")
    parser.add_argument("--lever", type=json.loads, default=None,
                        help="changes of the task's scheme fields, a JSON object")
    parser.add_argument("--agent", choices=list(AGENTS), default="hybrid")
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("3-5"))
    parser.add_argument("--episodes", type=int, default=100, help="episodes per training environment")
    parser.add_argument("--block", type=int, default=100, help="episodes per table row")
    parser.add_argument("--dump", type=Path, help="write every knock's snapshots here (JSON)")
    parser.add_argument("--trials", type=int, default=0,
                        help="score best-check and final weights on tune.py's validation and low-start "
                             "sets with this many trials each (0: not scored)")
    args = parser.parse_args(argv)
    if min(args.seeds) < 3:
        parser.error("seeds 0-2 are the reported ones: tune on 3 and up")
    if args.lever and not TASKS[args.task].scheme:
        parser.error(f"{args.task} has no training scheme to change")
    task = watched(args.task, args.lever)   # before the Protocol, which reads the declared tasks
    protocol = ablation_protocol(Protocol(), {"episodes_per_env": args.episodes})
    commit = subprocess.run(["git", "describe", "--always", "--dirty"], capture_output=True, text=True,
                            cwd=Path(__file__).resolve().parents[1]).stdout.strip()
    print(f"{args.task} {json.dumps(args.lever or {})}, {args.agent}, seeds {args.seeds}, "
          f"{args.episodes} episodes per environment; "
          f"{time.strftime('%Y-%m-%d')}, {commit}", flush=True)
    episodes, knocks = [], []
    for seed in args.seeds:
        WATCHES.clear()
        cpu = time.process_time()
        result = train(task.name, args.agent, seed, protocol, progress=curve_printer(LEVELS))
        cpu = time.process_time() - cpu
        (watch,) = WATCHES                                        # the training env's
        episodes.append(watch.episodes)
        knocks += [{"seed": seed, **k} for k in watch.knocks]
        if args.dump:
            args.dump.write_text(json.dumps(knocks, default=float))
        print(f"seed {seed}: {result['wall_s']:.0f} s ({cpu:.0f} s of one core), best check "
              f"{result['best_check']:.2f} at episode {result['best_episode']}, {result['env_steps']} steps",
              flush=True)
        if args.trials:
            sets = (validation_configs(args.task), low_start_configs(args.task))
            scores = [" / ".join(f"{success(args.task, args.agent, result[f'{part}_actor'], protocol, c, args.trials, seed):.2f}"
                                 for c in sets) for part in ("best", "final")]
            print(f"validation / low start, {args.trials} trials: best check {scores[0]}, final {scores[1]}",
                  flush=True)
        print(table([watch.episodes], args.block), flush=True)
        if LEARNERS and isinstance(LEARNERS[-1], EntropyNoise) and LEARNERS[-1].alphas:
            print(noise_summary(LEARNERS[-1]), flush=True)
        LEARNERS.clear()
        print("learning curve: " + ", ".join(f"{e}: {c:.2f}" + (f" (level {LEVELS[e]:.2f})" if e in LEVELS else "")
                                              for e, c in result["checks"]), flush=True)
    unregister(task.name)
    print(f"\nall seeds ({', '.join(map(str, args.seeds))}), per block of {args.block} episodes:")
    print(table(episodes, args.block))
    return 0


if __name__ == "__main__":
    sys.exit(main())

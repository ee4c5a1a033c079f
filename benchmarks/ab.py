"""Two revisions of snnrl timed in turns on a shared, noisy machine: ms per DDPG update and
per action at batch 1, for both agents (reach, default sizes, one BLAS thread).

    python benchmarks/ab.py REV_A REV_B [--rounds N] [--updates N] [--actions N]

Each revision's snnrl/ is exported (git archive; WORK: the working tree) and runs in a
fresh process per round, A then B, then B then A, ...: load that comes and goes hits
both alike. Prints the min and the median over the rounds, and B / A, of the wall time and
of the process's CPU time (time.process_time: on a machine shared with other work, the
time the process was not on a core drops out of it, though not the caches it shares).
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MEASURES = ("hybrid update", "ddpg update", "hybrid act", "ddpg act")


def child(updates, actions):
    """Runs inside a revision's tree: prints {measure: ms}."""
    import numpy as np

    from snnrl.blas import set_threads
    from snnrl.experiments import Protocol, make_agent
    from snnrl.tasks import make_env

    set_threads(1)
    out = {}
    for kind in ("hybrid", "ddpg"):
        rng = np.random.default_rng(0)
        agent, env = make_agent("reach", kind, Protocol(), rng), make_env("reach", seed=0)
        obs, _ = env.reset()
        observations = []
        for _ in range(max(actions, 200)):
            action = rng.uniform(-1, 1, env.act_dim).astype(np.float32)
            next_obs, reward, terminated, truncated, _ = env.step(action)
            agent.buffer.add(obs, action, reward, next_obs, terminated)
            observations.append(obs)
            obs = env.reset()[0] if terminated or truncated else next_obs
        batches = [agent.buffer.sample(128, rng) for _ in range(updates + 4)]
        for b in batches[:4]:
            agent.update(*b)
        start, cpu = time.perf_counter(), time.process_time()
        for b in batches[4:]:
            agent.update(*b)
        out[f"{kind} update"] = (time.perf_counter() - start) / updates * 1e3
        out[f"{kind} update cpu"] = (time.process_time() - cpu) / updates * 1e3
        agent.steps = agent.config.warmup_steps   # past warm-up: the actor acts
        start, cpu = time.perf_counter(), time.process_time()
        for o in observations[:actions]:
            agent.act(o, explore=True)
        out[f"{kind} act"] = (time.perf_counter() - start) / actions * 1e3
        out[f"{kind} act cpu"] = (time.process_time() - cpu) / actions * 1e3
    print(json.dumps(out))


def export(rev, folder):
    if rev == "WORK":
        return ROOT
    target = Path(folder) / rev
    target.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "snnrl"], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(target)], input=archive, check=True)
    return target


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("revs", nargs=2)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--updates", type=int, default=100)
    parser.add_argument("--actions", type=int, default=2000, help="actions timed (and transitions stored)")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        return child(args.updates, args.actions)
    with tempfile.TemporaryDirectory() as folder:
        trees = [export(rev, folder) for rev in args.revs]
        runs = {rev: [] for rev in args.revs}
        for r in range(args.rounds):
            order = list(zip(args.revs, trees))
            for rev, tree in order if r % 2 == 0 else order[::-1]:
                env = {**os.environ, "PYTHONPATH": str(tree), "OPENBLAS_NUM_THREADS": "1"}
                out = subprocess.run([sys.executable, __file__, "--child", "--updates", str(args.updates),
                                      "--actions", str(args.actions), *args.revs], env=env, check=True,
                                     capture_output=True, text=True, cwd=tree).stdout
                runs[rev].append(json.loads(out.splitlines()[-1]))
    print(f"load average {os.getloadavg()[0]:.2f}; {args.rounds} rounds, ms: min / median")
    a, b = args.revs
    print(f"{'':<19} {a:>17} {b:>17} {'B/A (min)':>10}")
    for m in [m + clock for clock in ("", " cpu") for m in MEASURES]:
        va, vb = ([run[m] for run in runs[rev]] for rev in (a, b))
        print(f"{m:<19} {min(va):8.3f} {statistics.median(va):8.3f} "
              f"{min(vb):8.3f} {statistics.median(vb):8.3f} {min(vb) / min(va):10.2f}")


if __name__ == "__main__":
    main()

"""How a run speaks: progress lines, one write each, and the training's progress line.

Every job's function takes a keyword `log`, the way its lines reach the run's terminal:
`say` in this process and in local workers, a Dask event on a cluster (snnrl.run.cluster).
"""

import sys

import numpy as np

from snnrl.experiments import check_order


def say(line):
    """The line and its newline in one write, flushed: lines of two workers never mix."""
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


def progress_printer(prefix, log=say, every=10):
    """A train() progress callback: `prefix` (task, agent, seed), episode, recent success,
    the best check so far, an ETA."""
    history = []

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

"""The full run's budget on this machine (design §8), and a run's normalised minutes against it.

    python benchmarks/budget.py [--metrics PATH]

Reads the machine speed as reproduce.py does (snnrl.run.speed.measure: the run's own work,
12,000 on the reference machine), with S, reach control steps/s on one core (the older
unit), beside it, and prints the budget 30 min x 12,000 / speed. Given a run's
metrics.json, prints its wall minutes and its normalised minutes: wall minutes x the
speed over the run / 12,000 (metrics.json "speed"), and wall minutes x S / 12,000 with the S
the run measured at its start ("machine_speed"), against the budget's 30 normalised minutes.
"""

import argparse
import json
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from snnrl.run.speed import measure  # noqa: E402
from snnrl.results.metrics import BUDGET_MINUTES, REFERENCE_SPEED  # noqa: E402  (design §8)


def normalised(wall_minutes, speed):
    return wall_minutes * speed / REFERENCE_SPEED


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--metrics", help="a full run's metrics.json")
    args = parser.parse_args()
    reading = measure()
    speed, s = reading.speed, reading.rates["pymunk"]
    print(f"machine speed {speed:,.0f} (snnrl.run.speed; {REFERENCE_SPEED:,} on the reference machine); "
          f"S = {s:,.0f} reach control steps/s on one core; load average {os.getloadavg()[0]:.2f}")
    print(f"budget: {BUDGET_MINUTES} min x {REFERENCE_SPEED:,} / speed = {BUDGET_MINUTES * REFERENCE_SPEED / speed:.1f} "
          f"min on this machine (x {REFERENCE_SPEED:,} / S: {BUDGET_MINUTES * REFERENCE_SPEED / s:.1f} min)")
    if args.metrics:
        metrics = json.loads(Path(args.metrics).read_text())
        wall = metrics["wall_s"] / 60
        if metrics.get("speed"):
            run = metrics["speed"]
            print(f"run: {wall:.1f} wall min at its speed {run['mean']:,.0f} ({run['min']:,.0f} to {run['max']:,.0f}): "
                  f"{run['normalised_minutes']:.1f} normalised min (budget {BUDGET_MINUTES})")
        if metrics.get("machine_speed"):
            print(f"run: {wall:.1f} wall min at its S = {metrics['machine_speed']:,.0f}: "
                  f"{normalised(wall, metrics['machine_speed']):.1f} normalised min in the older unit S")
        print(f"     at this machine's speed: {normalised(wall, speed):.1f} normalised min")


if __name__ == "__main__":
    main()

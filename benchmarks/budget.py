"""The full run's budget on this machine (design §8), and a run's normalised minutes against it.

    python benchmarks/budget.py [--metrics PATH]

Measures S, reach control steps/s on one core, as reproduce.py does before its
trainings (snnrl.run.plan.machine_speed), and prints the budget 30 min x 12,000 / S. Given a
run's metrics.json, prints its wall minutes and its normalised minutes, wall minutes x
S / 12,000 with the S the run measured itself (metrics.json "machine_speed"), against
the budget's 30 normalised minutes.
"""

import argparse
import json
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from snnrl.run.plan import machine_speed  # noqa: E402
from snnrl.results.metrics import BUDGET_MINUTES, REFERENCE_SPEED  # noqa: E402  (design §8)


def normalised(wall_minutes, speed):
    return wall_minutes * speed / REFERENCE_SPEED


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--metrics", help="a full run's metrics.json")
    args = parser.parse_args()
    speed = machine_speed()
    print(f"S = {speed:,.0f} reach control steps/s on one core (snnrl.run.plan.machine_speed); "
          f"load average {os.getloadavg()[0]:.2f}")
    print(f"budget: {BUDGET_MINUTES} min x {REFERENCE_SPEED:,} / S = {BUDGET_MINUTES * REFERENCE_SPEED / speed:.1f} "
          "min on this machine")
    if args.metrics:
        metrics = json.loads(Path(args.metrics).read_text())
        wall = metrics["wall_s"] / 60
        run_speed = metrics.get("machine_speed")
        if run_speed:
            print(f"run: {wall:.1f} wall min at its S = {run_speed:,.0f}: "
                  f"{normalised(wall, run_speed):.1f} normalised min (budget {BUDGET_MINUTES})")
        print(f"     at this S: {normalised(wall, speed):.1f} normalised min")


if __name__ == "__main__":
    main()

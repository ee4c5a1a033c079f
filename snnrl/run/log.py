"""How a run speaks: progress lines, one write each (the training's own progress line is
experiments.progress_printer's).

Every job's function takes a keyword `log`, the way its lines reach the run's terminal:
`say` in this process and in local workers, a Dask event on a cluster (snnrl.run.cluster).
"""

import sys
import time


def say(line):
    """The line and its newline in one write, flushed: lines of two workers never mix."""
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


def minutes(seconds):
    return f"{seconds / 60:.1f} min"


class RunProgress:
    """The whole-run line, one per finished job: jobs done of all, the elapsed time and the
    time to go. `costs` {job name: relative cost} (snnrl.run.plan.job_costs); the time to
    go is the remaining cost at `seconds_per_cost` (the plan's estimate) until a job has
    been computed here, then at the rate the computed jobs went (reused files cost nothing).
    `cpu_s` and `wall_s` sum the computed jobs' CPU and wall seconds (jobs.timed)."""

    def __init__(self, names, costs=None, seconds_per_cost=None, started=None, log=say, clock=time.time):
        self.costs = {name: (costs or {}).get(name, 1.0) for name in names}
        self.seconds_per_cost, self.log, self.clock = seconds_per_cost, log, clock
        self.started = clock() if started is None else started
        self.first = None                 # when this process began computing jobs
        self.done, self.computed = set(), 0.0
        self.cpu_s, self.wall_s, self.jobs = 0.0, 0.0, 0

    def begun(self):
        """A job was handed to the executor: the rate counts from the first such."""
        if self.first is None:
            self.first = self.clock()

    def finished(self, name, reused, seconds=None):
        """`name` is done; `seconds` (CPU, wall) of a computed job, where known."""
        self.done.add(name)
        if not reused:
            self.computed += self.costs[name]
        if seconds:
            self.jobs += 1
            self.cpu_s, self.wall_s = self.cpu_s + seconds[0], self.wall_s + seconds[1]
        remaining = sum(c for n, c in self.costs.items() if n not in self.done)
        now = self.clock()
        if self.computed and self.first is not None:
            rate = (now - self.first) / self.computed
        else:
            rate = self.seconds_per_cost
        to_go = "" if rate is None else f", about {minutes(remaining * rate)} to go"
        trainings = [n for n in self.costs if n[0] == "train"]
        trained = sum(n in self.done for n in trainings)
        self.log(f"[run] {len(self.done)}/{len(self.costs)} jobs done ({trained}/{len(trainings)} trainings), "
                 f"{minutes(now - self.started)} elapsed{to_go}")

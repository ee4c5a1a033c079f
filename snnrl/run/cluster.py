"""A run's jobs on a Dask cluster (design §14; the optional extra `cluster`): the executor
interface of snnrl.run.executors, backed by `dask.distributed`.

    reproduce.py --dask tcp://scheduler:8786      # a running scheduler and its workers
    reproduce.py --dask local                     # a LocalCluster on 127.0.0.1, --jobs workers

Workers compute and return results; the client (reproduce.py) writes every file, so no
shared file system is needed. A worker lost mid-job costs that job a new start on
another worker (the scheduler reschedules it; after `distributed.scheduler.allowed-failures`
losses of the same job it gives up and the run stops, naming the job). An exception
raised by the job itself is not retried: it stops the run like a local one. Progress
lines travel as Dask events (topic "snnrl") to the client, which prints them; every
worker pins its BLAS pool to one thread (snnrl.blas), so the numbers are a local run's.
SLURM, PBS and other batch systems reach Dask through dask-jobqueue.
"""

import os
import uuid

import distributed

from snnrl import blas
from snnrl.run.log import say

TOPIC = "snnrl"


def _log(line):
    """A job's progress line, sent to the client (runs on a worker)."""
    distributed.get_worker().log_event(TOPIC, {"line": line})


def _run(label, fn, args):
    """A job on a worker: announce where it runs (the client sees restarts), then work."""
    blas.set_threads(1)
    worker = distributed.get_worker()
    worker.log_event(TOPIC, {"start": label, "worker": worker.address, "pid": os.getpid()})
    return fn(*args, log=_log)


class DaskExecutor:
    """Jobs as Dask futures on `address` ("local": a LocalCluster of `workers` processes)."""

    def __init__(self, address, workers=2, connect_timeout=5):
        self.cluster, self.starts = None, {}
        # an unreachable scheduler raises OSError or TimeoutError (executors.make_executor says so)
        if address == "local":
            self.cluster = distributed.LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                dashboard_address="127.0.0.1:0", silence_logs=40)
            self.client = distributed.Client(self.cluster)
        else:
            self.client = distributed.Client(address, timeout=connect_timeout)
        self.client.subscribe_topic(TOPIC, self._event)
        if self.client.dashboard_link:
            say(f"[dask] dashboard: {self.client.dashboard_link}")

    def _event(self, event):
        _, message = event
        if "line" in message:
            say(message["line"])
            return
        label = message["start"]
        self.starts[label] = self.starts.get(label, 0) + 1
        where = f"worker {message['worker']} (pid {message['pid']})"
        if self.starts[label] == 1:
            say(f"[dask] {label} started on {where}")
        else:
            say(f"[dask] {label} started again on {where}: the worker it ran on was lost")

    def submit(self, fn, args, label=""):
        """fn(*args, log=...) on a worker; `label` names the job in progress lines."""
        return self.client.submit(_run, label, fn, args, pure=False, key=f"snnrl {label} {uuid.uuid4().hex[:8]}")

    def wait_first(self, futures):
        return distributed.wait(futures, return_when="FIRST_COMPLETED").done

    def cancel(self, futures):
        if futures:
            self.client.cancel(futures)

    def close(self, abandon=False):
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()

"""Where a run's jobs execute (design §14): one interface, `submit(fn, args, label)` /
`wait_first` / `cancel` / `close`, behind which stand this process (one job at a time),
a pool of local worker processes, or a Dask cluster (snnrl.run.cluster). A job's function
takes a keyword `log`, the way its progress lines reach the run's terminal (snnrl.run.log).

Local workers live no longer than their run: each asks the kernel to kill it when its
parent dies (Linux's PR_SET_PDEATHSIG), and, everywhere, a watchdog thread ends it once
its parent is gone, so a `kill -9` of reproduce.py leaves no worker holding memory.
Every worker, and this process while it runs a job, uses one BLAS thread (snnrl.blas).
"""

import concurrent.futures as cf
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from contextlib import contextmanager

from snnrl import blas
from snnrl.commands import extra_hint
from snnrl.run.log import say

PR_SET_PDEATHSIG = 1     # linux/prctl.h
INTERRUPTED = threading.Event()   # a Ctrl-C that the run's main process received


@contextmanager
def catching_interrupts():
    """Ctrl-C raises KeyboardInterrupt at once, as by default, and sets INTERRUPTED, which
    the job loop checks at each turn (jobs.run_jobs): Python drops an exception raised
    inside a __del__ or a weakref callback (a file the garbage collector closes), and Ctrl-C
    must stop the run all the same. Outside the main thread signals are not ours to take,
    and a process started with Ctrl-C ignored (a shell's background job) keeps ignoring it."""
    INTERRUPTED.clear()   # a mark of an earlier run's Ctrl-C (in this process) is not this run's
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        yield
        return

    def interrupted(signum, frame):
        INTERRUPTED.set()
        raise KeyboardInterrupt
    previous = signal.signal(signal.SIGINT, interrupted)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _die_with(parent):
    """End this process when `parent` is gone, however it ended."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
        except (OSError, AttributeError):
            pass

    def watch():
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)
    threading.Thread(target=watch, daemon=True).start()


def _worker_start(parent):
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is the run's to handle
    _die_with(parent)
    blas.set_threads(1)


class InlineExecutor:
    """Runs each job at once, in this process (`--jobs 1`)."""

    def submit(self, fn, args, label=""):
        future = cf.Future()
        with blas.single_thread():
            try:
                future.set_result(fn(*args, log=say))
            except Exception as err:
                future.set_exception(err)
        return future

    def wait_first(self, futures):
        return [f for f in futures if f.done()]

    def cancel(self, futures):
        pass

    def close(self, abandon=False):
        pass


class LocalExecutor:
    """A pool of `jobs` forked worker processes on this machine."""

    def __init__(self, jobs):
        self.pool = cf.ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("fork"),
                                           initializer=_worker_start, initargs=(os.getpid(),))

    def submit(self, fn, args, label=""):
        return self.pool.submit(fn, *args, log=say)

    def wait_first(self, futures):
        return cf.wait(futures, return_when=cf.FIRST_COMPLETED).done

    def cancel(self, futures):
        for future in futures:
            future.cancel()

    def close(self, abandon=False):
        """Stop the workers: once idle, or at once (`abandon`: jobs still running are lost)."""
        if abandon:
            for process in list((self.pool._processes or {}).values()):
                if process.is_alive():
                    process.kill()
        self.pool.shutdown(wait=True, cancel_futures=True)


class ClusterUnavailable(RuntimeError):
    """No Dask scheduler at the address, or no dask installed: the run cannot start."""


def require_cluster():
    """snnrl.run.cluster's DaskExecutor, or ClusterUnavailable saying how to install the extra
    (checked before a run makes its output folder, so a refused run leaves nothing)."""
    try:
        from snnrl.run.cluster import DaskExecutor   # the optional extra, imported only here
    except ImportError:
        raise ClusterUnavailable(f'--dask needs the optional extra "cluster": {extra_hint("cluster")}') from None
    return DaskExecutor


def make_executor(jobs, dask=None):
    """`--dask ADDRESS` (snnrl.run.cluster), else a local pool of `jobs`, else this process."""
    if dask:
        DaskExecutor = require_cluster()
        try:
            return DaskExecutor(dask, jobs)
        except (OSError, TimeoutError) as err:
            raise ClusterUnavailable(f"cannot reach the Dask scheduler at {dask}: {err}") from None
    return InlineExecutor() if jobs == 1 else LocalExecutor(jobs)

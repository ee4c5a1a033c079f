"""The BLAS thread pool: pinned to one thread wherever snnrl trains or evaluates.

A matrix product split over several threads sums in another order than on one, so its
float32 result differs in the last bits, and a training that starts from other bits
ends elsewhere. Pinning the pool to one thread makes a run's numbers depend on its
seeds and settings only: not on `--jobs`, the executor, or OPENBLAS_NUM_THREADS in the
caller's shell. The environment variables work only before numpy loads BLAS, so the
pool is set at run time through OpenBLAS's own `openblas_set_num_threads`, found in the
loaded library with ctypes (what threadpoolctl does, for the one library numpy ships).
"""

import ctypes
import glob
import os
from contextlib import contextmanager

import numpy as np

_PREFIXES, _SUFFIXES = ("openblas_", "scipy_openblas_"), ("", "64_")   # plain and numpy's wheels
_library = None


def _openblas():
    """(ctypes library, symbol prefix, suffix) of the OpenBLAS numpy uses, or None."""
    global _library
    if _library is None:
        candidates = []
        if os.path.exists("/proc/self/maps"):
            with open("/proc/self/maps") as f:
                candidates = sorted({line.split()[-1] for line in f if "openblas" in line.lower()})
        folder = os.path.dirname(os.path.dirname(np.__file__))
        candidates += glob.glob(os.path.join(folder, "numpy.libs", "*openblas*"))
        _library = False
        for path in candidates:
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            for prefix in _PREFIXES:
                for suffix in _SUFFIXES:
                    if hasattr(lib, f"{prefix}set_num_threads{suffix}"):
                        _library = (lib, prefix, suffix)
                        return _library
    return _library or None


def _call(name, restype=ctypes.c_int, *args):
    lib, prefix, suffix = _openblas()
    fn = getattr(lib, f"{prefix}{name}{suffix}")
    fn.restype = restype
    return fn(*args)


def threads():
    """The BLAS pool's size, or None where it cannot be read."""
    return _call("get_num_threads") if _openblas() else None


def set_threads(n):
    """Set the pool's size; False where BLAS is not OpenBLAS (reproduce.py also sets the
    environment variables, before numpy loads BLAS)."""
    if not _openblas():
        return False
    _call("set_num_threads", None, ctypes.c_int(int(n)))
    return True


@contextmanager
def single_thread():
    """One BLAS thread inside the block, the previous pool size after it."""
    before = threads()
    set_threads(1)
    try:
        yield
    finally:
        if before:
            set_threads(before)


def info():
    """What a report needs to compare two runs: library, kernel (by CPU), threads."""
    config = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
    found = {"library": f"{config.get('name')} {config.get('version')}", "kernel": None,
             "threads": threads()}
    if _openblas():
        found["kernel"] = _call("get_corename", ctypes.c_char_p).decode()
    return found

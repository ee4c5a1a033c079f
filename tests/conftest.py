"""Runs of reproduce.py that several test files compare against (made once per session)."""

import pytest

from runs import REACH, TINY, reproduce


def run_into(folder, args):
    done = reproduce(*args, "--out", str(folder))
    assert done.returncode == 0, done.stderr[-3000:]
    return folder, done.stdout


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """Every task, agent and output on tiny budgets: (folder, stdout)."""
    return run_into(tmp_path_factory.mktemp("tiny"), TINY)


@pytest.fixture(scope="session")
def reach_run(tmp_path_factory):
    """Reach alone on tiny budgets, undamaged and uninterrupted: (folder, stdout)."""
    return run_into(tmp_path_factory.mktemp("reach"), REACH)

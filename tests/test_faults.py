"""Fault injection on reproduce.py (snnrl.files, snnrl.run.jobs, snnrl.run.executors): a damaged
file costs only itself, a killed or interrupted run leaves no process behind and
resumes to the same numbers, two runs never share an output folder, and a failed
write leaves the previous file whole."""

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from runs import REACH, ROOT, metrics_of, reproduce, with_jobs
from snnrl.files import FolderLock, UnreadableFile, read_npz, save_npz, write_atomic

linux_only = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc (Linux)")


@pytest.fixture(scope="module")
def clean_run(reach_run):
    """The undamaged, uninterrupted run: the numbers every other run must give."""
    return reach_run[0], metrics_of(reach_run[0])


def copy_run(src, dst):
    subprocess.run(["cp", "-r", f"{src}/.", str(dst)], check=True)


# ---- the one reader --------------------------------------------------------------------

@pytest.mark.parametrize("damage, reason", [
    (lambda p: p.write_bytes(b""), "empty"),
    (lambda p: p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2]), "truncated"),
    (lambda p: p.write_bytes(b"\x80\x04garbage" * 20), "not an .npz"),
    (lambda p: p.unlink(), "No such file"),
])
def test_the_reader_names_the_path_and_what_is_wrong(tmp_path, damage, reason):
    path = tmp_path / "f.npz"
    save_npz(path, {"x": np.arange(3.0)}, {"format": "snnrl.test"})
    assert read_npz(path, "snnrl.test", require=("x",))[0] == {"format": "snnrl.test"}
    damage(path)
    with pytest.raises(UnreadableFile, match=reason) as err:
        read_npz(path, "snnrl.test")
    assert err.value.path == str(path)


def test_the_reader_refuses_other_headers_missing_arrays_and_objects(tmp_path):
    path = tmp_path / "f.npz"
    save_npz(path, {"x": np.arange(3.0)}, {"format": "snnrl.other"})
    with pytest.raises(UnreadableFile, match="not an snnrl.test header"):
        read_npz(path, "snnrl.test")
    with pytest.raises(UnreadableFile, match=r"missing arrays \['y'\]"):
        read_npz(path, "snnrl.other", require=("y",))
    np.savez(path, x=np.arange(2.0))
    with pytest.raises(UnreadableFile, match="no header"):
        read_npz(path, "snnrl.test")
    np.savez(path, header=np.array("{}"), x=np.array([{"a": 1}], dtype=object))
    with pytest.raises(UnreadableFile, match="Python objects"):
        read_npz(path, "snnrl.test")


def test_a_failed_write_keeps_the_previous_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "metrics.json"
    write_atomic(path, "before\n")

    def full_disk(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr("snnrl.files.os.fsync", full_disk)
    with pytest.raises(OSError, match=f"could not write {path}: No space left on device"):
        write_atomic(path, "after\n")
    assert path.read_text() == "before\n" and os.listdir(tmp_path) == ["metrics.json"]


def test_a_run_whose_write_fails_stops_with_the_path_and_the_reason(clean_run, tmp_path, monkeypatch):
    copy_run(clean_run[0], tmp_path)
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    monkeypatch.syspath_prepend(str(ROOT))
    import reproduce as R

    def full_disk(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr("snnrl.files.os.fsync", full_disk)
    with pytest.raises(SystemExit) as stop:
        R.main([*REACH, "--out", str(tmp_path)])
    assert "could not write" in str(stop.value) and "No space left on device" in str(stop.value)
    assert str(tmp_path) in str(stop.value)
    after = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    assert after == before                     # every file as it was, no temporary file


# ---- damaged files in a run ------------------------------------------------------------

@pytest.mark.parametrize("name, damage", [
    ("checkpoints/reach-hybrid-seed0.npz", lambda p: p.write_bytes(p.read_bytes()[:1000])),
    ("checkpoints/reach-ddpg-plain-seed0.npz", lambda p: p.write_bytes(b"")),
    ("evals/reach-ddpg-seed0.npz", lambda p: p.write_bytes(os.urandom(3000))),
])
def test_a_damaged_file_is_kept_aside_and_only_its_job_is_redone(clean_run, tmp_path, name, damage):
    out, metrics = clean_run
    copy_run(out, tmp_path)
    target = tmp_path / name
    damage(target)
    damaged = target.read_bytes()
    done = reproduce(*REACH, "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr[-3000:]
    aside = target.with_name(target.name + ".damaged")
    assert aside.read_bytes() == damaged                       # kept, not deleted or overwritten
    assert f"kept as {aside.name}" in done.stdout
    task, label = target.stem.rsplit("-seed", 1)[0].split("-", 1)
    trained = [line for line in done.stdout.splitlines() if "] episode " in line]
    assert trained == ([line for line in trained if line.startswith(f"[{task} {label} seed 0]")]
                       if "checkpoints" in name else [])   # only the damaged training is redone
    assert bool(trained) == ("checkpoints" in name)
    assert metrics_of(tmp_path) == {**metrics, "redone": metrics_of(tmp_path)["redone"]}
    redone = json.loads((tmp_path / "metrics.json").read_text())["redone"]
    assert [r["path"] for r in redone] == [str(target)]
    assert aside.name in (tmp_path / "REPORT.md").read_text()


def test_a_full_runs_checkpoint_survives_a_quick_run_into_the_same_folder(clean_run, tmp_path):
    """Nothing finished is written over: a checkpoint made under the full run's settings is
    kept aside byte for byte by a --quick run into its folder, which trains its own."""
    from snnrl.experiments import Protocol
    from snnrl.checkpoints import read_training, save_training
    out, metrics = clean_run
    copy_run(out, tmp_path)
    target = tmp_path / "checkpoints" / "reach-hybrid-seed0.npz"
    header, best, final = read_training(target)
    save_training(target, {**header["meta"], "best_actor": best, "final_actor": final}, Protocol())
    full = target.read_bytes()                                 # a checkpoint of the default protocol
    done = reproduce(*REACH, "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr[-3000:]
    aside = target.with_name(target.name + ".other-settings")
    assert aside.read_bytes() == full and target.read_bytes() != full
    assert f"kept as {aside.name}, doing the job again" in done.stdout
    assert metrics_of(tmp_path) == {**metrics, "redone": metrics_of(tmp_path)["redone"]}
    [redone] = json.loads((tmp_path / "metrics.json").read_text())["redone"]
    assert redone["path"] == str(target) and "made under other settings" in redone["reason"]
    assert aside.name in (tmp_path / "REPORT.md").read_text()
    retrained = target.read_bytes()
    done = reproduce(*REACH, "--out", str(tmp_path), "--retrain")
    assert done.returncode == 0, done.stderr[-3000:]
    assert aside.read_bytes() == full                          # --retrain keeps earlier files too
    assert target.with_name(target.name + ".before-retrain").read_bytes() == retrained


def test_quick_runs_write_to_a_folder_of_their_own():
    from snnrl.run.plan import Options
    assert str(Options(quick=True).folder) == "results/quick" and str(Options().folder) == "results"
    assert str(Options(quick=True, out="elsewhere").folder) == "elsewhere"


# ---- killed and interrupted runs -------------------------------------------------------

def children(pid):
    """Pids of the live processes whose parent is pid."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            found.append(int(stat.parent.name))
    return found


def alive(pid):
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return False
    return fields[0] != "Z"


def start_run(out, *extra):
    """reproduce.py as a terminal's foreground command starts it: Ctrl-C not ignored, even
    when the tests run as a background job (which starts with SIGINT ignored)."""
    return subprocess.Popen([sys.executable, str(ROOT / "reproduce.py"), *with_jobs(REACH, 2),
                             "--out", str(out), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def read_until(proc, text, timeout=240):
    deadline, lines = time.time() + timeout, []
    while time.time() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if text in line:
            return lines
    proc.kill()
    raise AssertionError(f"never saw {text!r}:\n{''.join(lines)[-3000:]}")


def gone_within(pids, seconds=10):
    deadline = time.time() + seconds
    while time.time() < deadline and any(alive(p) for p in pids):
        time.sleep(0.2)
    return [p for p in pids if alive(p)]


@linux_only
def reach_trainings():
    """How many trainings REACH's run has (its progress line counts them: run.log.RunProgress)."""
    from pathlib import Path

    from snnrl.run.plan import Options, job_list, make_protocol
    options = Options(quick=True, only=("reach",), episodes=1, trials=1)
    return sum(j.name[0] == "train" for j in job_list(options, make_protocol(options), Path("out"), [0]))


TRAININGS = reach_trainings()


@pytest.mark.parametrize("moment", [f"(1/{TRAININGS} trainings)", f"({TRAININGS}/{TRAININGS} trainings)"])
def test_a_run_killed_with_sigkill_leaves_no_process_and_resumes_to_the_same_metrics(
        clean_run, tmp_path, moment):
    proc = start_run(tmp_path)
    read_until(proc, moment)
    workers = children(proc.pid)
    assert workers                                  # the pool was running
    proc.kill()
    proc.wait(10)
    assert gone_within(workers) == []               # none left holding memory
    done = reproduce(*REACH, "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr[-3000:]
    assert "reusing" in done.stdout and metrics_of(tmp_path) == clean_run[1]


@linux_only
def test_ctrl_c_stops_the_run_cleanly_and_keeps_what_it_finished(clean_run, tmp_path):
    proc = start_run(tmp_path)
    read_until(proc, f"(1/{TRAININGS} trainings)")
    workers = children(proc.pid)
    proc.send_signal(signal.SIGINT)
    rest, _ = proc.communicate(timeout=30)
    assert proc.returncode == 130, rest[-3000:]
    assert "[run] interrupted" in rest and "Traceback" not in rest
    assert gone_within(workers) == []
    assert list((tmp_path / "checkpoints").glob("*.npz"))        # what it had finished is kept
    done = reproduce(*REACH, "--out", str(tmp_path))
    assert done.returncode == 0 and metrics_of(tmp_path) == clean_run[1]


# ---- one run per output folder ---------------------------------------------------------

def test_a_second_run_into_the_same_folder_refuses_naming_the_first(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / ".lock").write_text(f"{holder.pid}\n")
        done = reproduce(*REACH, "--out", str(tmp_path))
        assert done.returncode != 0
        assert f"another run (pid {holder.pid}) is writing to {tmp_path}" in done.stderr
        assert not (tmp_path / "checkpoints").exists()
    finally:
        holder.kill()
        holder.wait()


def test_a_stale_lock_is_taken_over(clean_run, tmp_path):
    copy_run(clean_run[0], tmp_path)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / ".lock").write_text(f"{dead.pid}\n")
    done = reproduce(*REACH, "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr[-3000:]
    assert not (tmp_path / ".lock").exists() and metrics_of(tmp_path) == clean_run[1]


def test_the_lock_is_held_for_the_run_and_released_after(tmp_path):
    with FolderLock(tmp_path):
        assert (tmp_path / ".lock").read_text().strip() == str(os.getpid())
    assert not (tmp_path / ".lock").exists()


def test_a_ctrl_c_whose_exception_python_dropped_still_stops_the_job_loop(tmp_path):
    """KeyboardInterrupt raised inside a __del__ is dropped by Python; the handler of
    executors.catching_interrupts marks the run interrupted, and the job loop stops at its
    next turn, before any further job runs."""
    from snnrl.run import executors
    from snnrl.run import jobs as J

    class DropsItsExceptions:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGINT)   # the handler raises here: dropped
            time.sleep(0.2)

    before = signal.signal(signal.SIGINT, signal.default_int_handler)   # as a foreground run has it
    ran = []
    job = J.Job(("train", "reach", "x", 0), tmp_path / "x.npz", lambda log: ran.append(1) or {},
                lambda results: (), lambda path, results: None, lambda path, result: None)
    with executors.catching_interrupts():
        DropsItsExceptions()                      # collected at once: its __del__ runs
        assert executors.INTERRUPTED.is_set()
        with pytest.raises(KeyboardInterrupt):
            J.run_jobs([job], executors.InlineExecutor(), log=lambda line: None)
    assert ran == []
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler   # restored
    signal.signal(signal.SIGINT, before)


def test_a_run_started_with_ctrl_c_ignored_keeps_ignoring_it():
    from snnrl.run import executors
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)   # as a shell starts a background job
    executors.INTERRUPTED.set()                             # an earlier run's Ctrl-C in this process
    try:
        with executors.catching_interrupts():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            assert not executors.INTERRUPTED.is_set()       # not this run's: its job loop runs
    finally:
        signal.signal(signal.SIGINT, before)

"""Smoke test of reproduce.py (in the style of CleanRL's end-to-end tests): the whole pipeline
on tiny budgets, its outputs and their layout, determinism, resuming, and bad flags."""

import functools
import json
import sys

import numpy as np
import pytest

from runs import REACH, ROOT, TINY, metrics_of, reproduce, with_jobs, without_wall_clock

FIGURES = ["fig3_elliptical.png", "fig5_reach_success.png", "fig6_reach_time.png",
           "fig7_reach_heatmaps.png", "fig8_transfer_success.png", "fig9_transfer_time.png",
           "fig10_transfer_heatmaps.png", "fig11_end_to_end.png", "training_curves.png", "fig_spikes.png",
           "fig11_end_to_end_learned.png", "fig11_end_to_end_reward.png",
           *[f"episode_{task}_{agent}.gif" for task in ("reach", "transfer", "chained", "end_to_end_learned",
                                                        "end_to_end_reward")
             for agent in ("hybrid", "ddpg")]]


@pytest.fixture(scope="module")
def first_run(tiny_run):
    return tiny_run


def test_every_output_is_written(first_run):
    out, stdout = first_run
    for name in ["metrics.json", "REPORT.md"] + FIGURES:
        assert (out / name).stat().st_size > 0, name
    assert not list(out.rglob("*.tmp*"))
    assert "[reach hybrid seed 0] episode 2/2" in stdout   # progress is printed
    report = (out / "REPORT.md").read_text()
    assert "0.974 ± 0.040" in report and "Energy per action" in report
    assert "snnrl, the paper's algorithm (plain DDPG)" in report and "Hybrid against DDPG" in report
    assert "Generalisation:" in report and "normalised minutes" in report
    # the wall time comes with the machine's speed, which it scales with (tests/test_speed.py)
    assert "control steps/s on one core" in report and stdout.startswith("[run] machine speed ")


def test_a_quick_report_says_what_it_is_counts_its_own_trials_and_embeds_every_figure(first_run):
    out, _ = first_run
    report = (out / "REPORT.md").read_text()
    top = report.split("\n## ", 1)[0]
    assert "A quick run: its budgets are tiny (1 episode per training environment, 1 trial per evaluation " \
           "environment, 1 seed)" in top
    assert "its numbers mean nothing" in top
    captions = [line for line in report.splitlines() if line.startswith("**Table ")]
    assert captions and all(line.endswith(" (1 trial × 10 environments)**") for line in captions), captions
    chained = next(line for line in report.splitlines() if line.startswith("**Chained"))
    assert chained.endswith("(1 trial × 10 environments)**")
    for name in FIGURES:   # each an image with its one-line caption under it
        assert f"]({name})\n\n*" in report, name
    assert "](fig7_reach_heatmaps.png)\n\n*Fig. 7: box reach" in report


def test_metrics_layout(first_run):
    metrics = json.loads((first_run[0] / "metrics.json").read_text())
    assert isinstance(metrics["wall_s"], float) and metrics["config"]["seeds"] == [0]
    assert metrics["machine_speed"] > 0
    from snnrl.tasks import env_settings   # the env settings the run trained under
    assert metrics["config"]["env"]["reach"] == json.loads(json.dumps(env_settings("reach")))
    for task in ("reach", "transfer", "end_to_end", "chained", "end_to_end_learned", "end_to_end_reward"):
        for agent in ("hybrid", "ddpg"):
            entry = metrics[task][agent]
            for key in ("success_mean", "success_std"):
                assert isinstance(entry[key], float)
            assert entry["time_mean"] is None or isinstance(entry["time_mean"], float)
            assert len(entry["per_env_success"]) == 10 and len(entry["per_env_time"]) == 10
            assert len(entry["seed_success"]) == 1
    for key in ("reach", "transfer", "end_to_end", "chained", "reach_plain", "transfer_plain", "end_to_end_learned",
                "end_to_end_reward"):
        for agent in ("hybrid", "ddpg"):
            entry = metrics[key][agent]
            assert entry["success_ci"] is None and entry["time_ci"] is None   # one seed: no interval
        assert metrics["comparison"][key]["verdict"] == "cannot tell"
        assert metrics["comparison"][key]["difference_ci"] is None
    assert metrics["reach_plain"]["hybrid"]["training"]["updates"][0] > 0   # the paper's algorithm, trained
    for task in ("reach", "transfer", "end_to_end_learned", "end_to_end_reward"):
        for agent in ("hybrid", "ddpg"):
            g = metrics["generalisation"][task][agent]
            assert g["configs"] == 20 and g["trials"] == 1 and 0 <= g["success_mean"] <= 1
    assert "low_start" in metrics["generalisation"]["reach"]["hybrid"]
    assert "nir" in metrics
    energy = metrics["energy"]
    assert energy["hybrid"]["sops"] > 0 and energy["ddpg"]["macs"] == 9 * 64 + 64 * 64 + 64 * 2


def test_same_seed_same_metrics_and_resume(first_run, tmp_path):
    out, _ = first_run
    again = reproduce(*TINY, "--out", str(tmp_path))
    assert again.returncode == 0, again.stderr[-3000:]
    first = json.loads((out / "metrics.json").read_text())
    second = json.loads((tmp_path / "metrics.json").read_text())
    assert without_wall_clock(first) == without_wall_clock(second)
    resumed = reproduce(*TINY, "--out", str(tmp_path), "--only", "reach")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert "reusing" in resumed.stdout and "episode 1/2" not in resumed.stdout
    resumed_metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert resumed_metrics["reach"]["hybrid"]["per_env_success"] == second["reach"]["hybrid"]["per_env_success"]
    # more evaluation trials: the trainings are reused, the evaluations are run again
    more = reproduce(*TINY, "--trials", "2", "--out", str(tmp_path), "--only", "reach")
    assert more.returncode == 0, more.stderr[-3000:]
    assert "reusing" in more.stdout and "episode 1/2" not in more.stdout
    assert "[reach hybrid seed 0] evaluated" in more.stdout


def test_training_settings_ignore_what_does_not_shape_the_training():
    from dataclasses import replace

    from snnrl.ddpg import DDPGConfig
    from snnrl.experiments import Protocol
    from snnrl.checkpoints import training_settings
    base = Protocol()
    other_eval = replace(base, eval_trials={"reach": 3, "transfer": 3, "end_to_end": 3},
                         update_every={"reach": 1, "transfer": 1, "end_to_end": 32})
    assert training_settings(other_eval.to_dict(), "reach") == training_settings(base.to_dict(), "reach")
    assert training_settings(other_eval.to_dict(), "end_to_end") != training_settings(base.to_dict(), "end_to_end")
    other_lr = replace(base, ddpg=DDPGConfig(actor_lr=1e-3))
    assert training_settings(other_lr.to_dict(), "reach") != training_settings(base.to_dict(), "reach")


def test_ablations_change_only_what_they_name():
    from dataclasses import asdict

    from snnrl.ddpg import PLAIN
    from snnrl.experiments import ABLATIONS, WHITE_NOISE, Protocol, ablation_protocol
    base = Protocol()
    ddpg = asdict(base.ddpg)
    white = ablation_protocol(base, ABLATIONS["hybrid-white"][2])
    assert asdict(white.ddpg) == {**ddpg, **WHITE_NOISE} and white.decoding == base.decoding
    plain = ablation_protocol(base, {"plain": True, "ddpg": WHITE_NOISE})
    assert asdict(plain.ddpg) == {**ddpg, **PLAIN, **WHITE_NOISE}
    rate = ablation_protocol(base, ABLATIONS["hybrid-rate"][2])
    assert rate.decoding == "rate" and rate.ddpg == base.ddpg


def test_a_checkpoint_made_under_other_env_settings_or_configurations_is_not_resumed(tmp_path, monkeypatch):
    from snnrl import tasks
    from dataclasses import replace

    from snnrl.tasks import TASKS
    from snnrl.experiments import Protocol
    from snnrl.checkpoints import load_training, save_training
    state = {"w": np.zeros(2, np.float32)}
    paths = {}
    for task in ("reach", "transfer"):
        result = {"task": task, "agent": "hybrid", "seed": 0, "best_actor": state, "final_actor": state}
        paths[task] = tmp_path / f"{task}-hybrid-seed0.npz"
        save_training(paths[task], result, Protocol())
        assert load_training(paths[task], Protocol())["best_actor"]["w"].shape == (2,)
    monkeypatch.setattr(tasks.ReachEnv, "extra_settings", {"reach_box_gain": 1.0})   # e.g. from before the gain
    with pytest.raises(ValueError, match="trained with other settings"):
        load_training(paths["reach"], Protocol())
    load_training(paths["transfer"], Protocol())        # transfer does not observe the gain
    monkeypatch.undo()
    for change in ({"far_edge": 0.03}, {"am_y": 3.0}):   # reach's own constants (ReachRewards)
        monkeypatch.setattr(tasks.ReachEnv, "Rewards", functools.partial(tasks.ReachEnv.Rewards, **change))
        with pytest.raises(ValueError, match="trained with other settings"):
            load_training(paths["reach"], Protocol())
        load_training(paths["transfer"], Protocol())    # transfer does not read them
        monkeypatch.undo()
    for env in (tasks.ReachEnv, tasks.TransferEnv):     # a constant both read voids both
        monkeypatch.setattr(env, "Rewards", functools.partial(env.Rewards, R_col=-10.0))
    for task in ("reach", "transfer"):
        with pytest.raises(ValueError, match="trained with other settings"):
            load_training(paths[task], Protocol())
    monkeypatch.undo()
    moved = [dict(c) for c in TASKS["reach"].train]
    moved[1]["box"] = (-0.22, 0.34, 0.0)                # e.g. trained on another box B
    monkeypatch.setitem(TASKS, "reach", replace(TASKS["reach"], train=tuple(moved)))
    with pytest.raises(ValueError, match="trained with other settings"):
        load_training(paths["reach"], Protocol())
    load_training(paths["transfer"], Protocol())        # transfer's configurations are its own
    monkeypatch.undo()
    monkeypatch.setitem(TASKS, "reach", replace(TASKS["reach"], low_starts=TASKS["reach"].low_starts[:3]))
    with pytest.raises(ValueError, match="trained with other settings"):
        load_training(paths["reach"], Protocol())
    load_training(paths["transfer"], Protocol())
    monkeypatch.undo()
    learned = TASKS["end_to_end_learned"]              # a task's own scheme (registry.Task.scheme)
    result = {"task": learned.name, "agent": "ddpg", "seed": 0, "best_actor": state, "final_actor": state}
    save_training(tmp_path / "learned.npz", result, Protocol())
    monkeypatch.setitem(TASKS, learned.name, replace(learned, scheme=replace(learned.scheme, bc_weight=1.0)))
    with pytest.raises(ValueError, match=r"trained with other settings \(scheme\)"):
        load_training(tmp_path / "learned.npz", Protocol())
    load_training(paths["reach"], Protocol())           # a task without a scheme: no such key
    monkeypatch.undo()


def test_progress_lines_are_written_whole(monkeypatch):
    from snnrl.experiments import progress_printer
    writes = []

    class Stdout:
        def write(self, text):
            writes.append(text)

        def flush(self):
            writes.append(None)

    monkeypatch.setattr(sys, "stdout", Stdout())
    progress_printer("[reach hybrid seed 0]", every=1)(
        {"episode": 1, "episodes": 2, "success": True, "elapsed": 1.0, "checks": [],
         "low_start_checks": []})
    assert len(writes) == 2 and writes[1] is None        # one write, then the flush
    assert writes[0].startswith("[reach hybrid seed 0] episode 1/2") and writes[0].endswith("\n")
    assert writes[0].count("\n") == 1


@pytest.mark.parametrize("flags, message", [
    (["--seeds", "0"], "positive integer"),
    (["--jobs", "two"], "positive integer"),
    (["--only", "reach,grasp"], "unknown task(s) grasp"),
    (["--fast"], "unrecognized arguments: --fast"),
    (["--agents", "spiking"], "unknown agent(s) spiking"),
    (["--quick", "--update-readme"], "--update-readme writes README.md's Results from a full default run"),
    (["--quick", "--out", "/proc/snnrl-results"], "cannot write to the output folder /proc/snnrl-results"),
])
def test_bad_flags_exit_with_status_2(flags, message):
    done = reproduce(*flags)
    assert done.returncode == 2
    assert message in done.stderr


def test_the_readme_results_section_is_written_only_when_its_tables_change(tmp_path):
    from snnrl.run import outputs as R
    readme = tmp_path / "README.md"
    readme.write_text(f"# title\n{R.README_START}\nold tables\n{R.README_END}\nrest\n")
    assert R.update_readme(readme, "new tables") == "updated"
    assert readme.read_text() == f"# title\n{R.README_START}\nnew tables\n{R.README_END}\nrest\n"
    readme.touch()
    stamp = readme.stat().st_mtime_ns
    assert R.update_readme(readme, "new tables") == "unchanged"
    assert readme.stat().st_mtime_ns == stamp       # not rewritten
    plain = tmp_path / "PLAIN.md"
    plain.write_text("no markers here\n")
    assert R.update_readme(plain, "tables") == "no markers" and plain.read_text() == "no markers here\n"


def test_the_same_metrics_whatever_jobs_and_the_callers_blas_threads(reach_run, tmp_path):
    """--jobs 1 (reach_run) against --jobs 2 with OPENBLAS_NUM_THREADS=2 exported."""
    import os
    done = reproduce(*with_jobs(REACH, 2), "--out", str(tmp_path),
                     env={**os.environ, "OPENBLAS_NUM_THREADS": "2", "OMP_NUM_THREADS": "2"})
    assert done.returncode == 0, done.stderr[-3000:]
    first, second = (json.loads((out / "metrics.json").read_text()) for out in (reach_run[0], tmp_path))
    assert (first["config"]["jobs"], second["config"]["jobs"]) == (1, 2)
    assert second["config"]["blas"]["threads"] in (1, None)
    assert metrics_of(reach_run[0], drop=["jobs"]) == metrics_of(tmp_path, drop=["jobs"])


def test_the_plan_evaluates_the_spiking_actors_at_8_6_4_bits_and_the_mlp_actors_at_8():
    """The fixed-point jobs by the agents' kinds (design §15, §9), on the tasks declared
    fixed_point; the MLP's by int_mlp."""
    from pathlib import Path
    from snnrl.run import jobs as J
    from snnrl.run.plan import Options, job_list, make_protocol
    from snnrl.tasks import TASKS
    options = Options(quick=True)
    jobs = {j.name: j for j in job_list(options, make_protocol(options), Path("out"), [0])}
    fixed = {name for name in jobs if name[0] == "fixed_point"}
    tasks = [t for t in TASKS if TASKS[t].fixed_point]
    lean = [t for t in TASKS if TASKS[t].lean]   # the energy-aware actors at 8 bits (tests/test_lean.py)
    assert fixed == {("fixed_point", t, label, 0) for t in tasks
                     for label in ("hybrid-8bit", "hybrid-6bit", "hybrid-4bit", "ddpg-8bit")} | {
                     ("fixed_point", t, f"{a}-lean-8bit", 0) for t in lean for a in ("hybrid", "ddpg")}
    assert jobs[("fixed_point", "reach", "ddpg-8bit", 0)].work is J.mlp_fixed_point_work
    assert jobs[("fixed_point", "reach", "hybrid-8bit", 0)].work is J.fixed_point_work

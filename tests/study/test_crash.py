"""SIGKILL at any point of a trial leaves the storage consistent, and a resume finishes the study.

Precise kill points use a wrapper that runs the real CLI in a process which SIGKILLs itself at
that point of its second trial (no test hook in the product code); the training kill is timed
from outside on a real SB3 run. After the kill nothing half-written is visible as a trial
folder, the killed trial is RUNNING until the resume reaps it (FAIL) and re-runs its
configuration, and every COMPLETE trial has all its artifacts, readable.
"""

from __future__ import annotations

import json
import os
import random
import signal
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from conftest import KILLER
from optuna.trial import TrialState

from linkadapt.study.artifacts._folder import PARTIAL_GLOB
from linkadapt.study.storage import trial_attrs

TEST_EPISODES = 5
REF = ["--algo", "fbl-la", "--test-episodes", str(TEST_EPISODES), "--set", "episode_slots=20",
       "--no-progress"]



def _wait_for(cond, timeout: float = 90, proc=None) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, proc.communicate() if proc else "timeout"
        if proc is not None:
            assert proc.poll() is None, proc.communicate()
        time.sleep(0.1)


@pytest.mark.parametrize("point", ["test", "write", "after-rename", "after-constraint"])
def test_sigkill_at_precise_point_then_resume(
    point, tmp_path, study_name, start_cli, run_cli, load_trials, check_exact
):
    db = f"sqlite:///{tmp_path / 's.db'}"
    res = tmp_path / "res"
    folder = res / study_name
    args = ["run", "--storage", db, "--study", study_name, "--trials", "3", "--results", str(res),
            *REF]
    # A trial calls simulate twice (its test, then the genie for the diagnostics).
    nth = "3" if point == "test" else "2"
    p = start_cli(argv=[sys.executable, KILLER, *args],
                  env={"KILL_AT": point, "KILL_NTH": nth})
    p.communicate(timeout=120)
    assert p.returncode == -signal.SIGKILL

    trials = {t.number: t for t in load_trials(db, study_name)}
    assert trials[0].state == TrialState.COMPLETE
    assert trials[1].state == TrialState.RUNNING  # the storage never saw it finish
    partials = list(folder.glob(PARTIAL_GLOB))
    if point in ("after-rename", "after-constraint"):
        assert not partials and (folder / "trial-1" / "trial.json").is_file()
        # Full-looking, but the trial never completed: evaluate refuses it.
        rc, _, err = run_cli("evaluate", "--model", str(folder / "trial-1"), "--episodes", "2")
        assert rc == 2 and "not the folder of a complete trial" in err
    else:  # the half-done work is only in the hidden partial folder, never in trial-1/
        assert len(partials) == 1 and not (folder / "trial-1").exists()
        if point == "write":
            with pytest.raises(ValueError):
                json.loads((partials[0] / "metrics.json").read_text())
    before = (folder / "trial-0" / "episodes.csv").read_bytes()

    rc, out, err = run_cli(*args)
    assert rc == 0, err
    assert "3/3 complete" in out
    trials = load_trials(db, study_name)
    check_exact(trials, 3, folder, TEST_EPISODES)
    by_number = {t.number: t for t in trials}
    killed = by_number[1]
    assert killed.state == TrialState.FAIL
    assert "died" in trial_attrs(killed)["fail_reason"]
    (retry,) = [t for t in trials if trial_attrs(t).get("retry_of") == 1]
    assert retry.state == TrialState.COMPLETE and retry.params == killed.params
    assert (folder / "trial-0" / "episodes.csv").read_bytes() == before  # untouched
    if point in ("after-rename", "after-constraint"):  # set aside, not left as trial-1
        assert not (folder / "trial-1").exists()
        assert len(list(folder.glob(".trial-1.failed-*"))) == 1
    rc, out, err = run_cli("evaluate", "--model", trial_attrs(retry)["artifact_dir"],
                           "--episodes", "5", "--json")
    assert rc == 0, err
    assert 0 <= json.loads(out)["energy_fraction"] <= 1


# Slow (30 s): the same guarantee as test_runner's QL SIGKILL-and-resume, with an SB3 learner.
@pytest.mark.slow
def test_sigkill_during_sb3_training_then_resume(
    tmp_path, study_name, start_cli, run_cli, load_trials, check_exact, stall
):
    """A real SAC trial killed mid-``learn``; the resume trains it again; the model reloads."""
    db = f"sqlite:///{tmp_path / 's.db'}"
    res = tmp_path / "res"
    folder = res / study_name
    args = ["run", "--storage", db, "--study", study_name, "--trials", "1", "--results", str(res),
            "--algo", "sac", "--train-episodes", "3", "--test-episodes", str(TEST_EPISODES),
            "--set", "episode_slots=200", "--no-progress"]
    hook_env, wait = stall()
    p = start_cli(*args, env=hook_env)
    wait(1, p)  # SAC is mid-learn (100 of its 600 steps done)
    (partial,) = folder.glob(PARTIAL_GLOB)
    p.kill()
    p.communicate(timeout=30)
    assert not (partial / "model.zip").exists(), "the kill came after training"
    (running,) = load_trials(db, study_name)
    assert running.state == TrialState.RUNNING

    rc, out, err = run_cli(*args)
    assert rc == 0, err
    trials = load_trials(db, study_name)
    check_exact(trials, 1, folder, TEST_EPISODES,
                files=("episodes.csv", "bursts.csv", "metrics.json", "trial.json", "model.zip",
                       "train_curve.csv"))
    (done,) = [t for t in trials if t.state == TrialState.COMPLETE]
    assert done.params == running.params
    curve = pd.read_csv(Path(trial_attrs(done)["artifact_dir"]) / "train_curve.csv")
    assert len(curve) == 3
    rc, out, err = run_cli("evaluate", "--model",
                           str(Path(trial_attrs(done)["artifact_dir"]) / "model.zip"),
                           "--episodes", "5", "--json")
    assert rc == 0, err
    assert json.loads(out)["policy"].startswith("sac:")


@pytest.mark.slow  # a fuzz of the kill points the tests above hit deterministically
def test_repeated_sigkill_of_two_job_run_at_random_moments(
    tmp_path, study_name, start_cli, run_cli, load_trials, check_exact
):
    """The whole process group (main process and its loky workers) killed three times at
    random moments after some progress, as by an OOM killer or a lost machine."""
    db = f"sqlite:///{tmp_path / 's.db'}"
    res = tmp_path / "res"
    args = ["run", "--storage", db, "--study", study_name, "--trials", "20", "--jobs", "2",
            "--results", str(res), "--heartbeat-interval", "1", "--grace-period", "3", *REF]
    rng = random.Random(5)

    def complete() -> int:
        try:
            return sum(t.state == TrialState.COMPLETE for t in load_trials(db, study_name))
        except Exception:  # the study does not exist yet
            return 0

    for _ in range(3):
        start = complete()
        p = start_cli(*args, new_session=True)
        _wait_for(lambda s=start: complete() > s, proc=p)
        time.sleep(rng.uniform(0.0, 0.3))
        os.killpg(p.pid, signal.SIGKILL)
        p.communicate(timeout=30)
    killed_at = complete()
    assert killed_at < 20
    time.sleep(0.5)  # the killed group's processes are gone
    rc, out, err = run_cli(*args)
    assert rc == 0, err
    trials = load_trials(db, study_name)
    check_exact(trials, 20, res / study_name, TEST_EPISODES)
    print(f"\n3 random SIGKILLs ({killed_at}/20 complete by then): "
          f"{sum(t.state == TrialState.FAIL for t in trials)} trial(s) reaped and re-run, "
          f"{len(trials)} trials in all")


@pytest.mark.filterwarnings("ignore:Heartbeat of storage")
def test_trial_orphaned_between_ask_and_tag_is_failed(
    tmp_path, study_name, run_cli, load_trials, check_exact
):
    """A worker killed right after ``ask`` leaves a RUNNING trial with no worker tag and no
    heartbeat: neither the PID reaper nor the heartbeat check sees it. It must not hold a slot
    of the study forever: it is failed ``--grace-period`` seconds after it started."""
    import optuna

    from linkadapt.study.storage._open import open_storage

    db = f"sqlite:///{tmp_path / 's.db'}"
    res = tmp_path / "res"
    args = ["run", "--storage", db, "--study", study_name, "--results", str(res),
            "--heartbeat-interval", "1", "--grace-period", "2", *REF]
    rc, _, err = run_cli(*args, "--trials", "1")
    assert rc == 0, err
    study = optuna.load_study(study_name=study_name, storage=open_storage(db))
    orphan = study.ask()  # RUNNING, untagged, never heartbeating: like a worker killed here
    rc, out, err = run_cli(*args, "--trials", "3", timeout=60)
    assert rc == 0, err
    trials = load_trials(db, study_name)
    check_exact(trials, 3, res / study_name, TEST_EPISODES)
    failed = next(t for t in trials if t.number == orphan.number)
    assert failed.state == TrialState.FAIL
    assert "vanished" in trial_attrs(failed)["fail_reason"]

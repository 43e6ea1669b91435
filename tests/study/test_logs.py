"""What a run leaves to read besides its results: SB3's ``progress.csv`` with rows at any
budget, TensorBoard runs named after their trials and written with the CSV, pruned trials'
runs marked, no empty folder, and a last line whose counts are ``status``'s, after a Ctrl-C
too. Real SB3 training at tiny budgets; a Ctrl-C lands mid-training by the ``stall`` hook,
not by a wait."""

from __future__ import annotations

import json
import os
import signal
import subprocess
from pathlib import Path

import pandas as pd
import pytest
from conftest import cli_command, cli_env

from linkadapt.envs import ScenarioConfig
from linkadapt.study.agents import get_algo, hyperparameters
from linkadapt.study.core import PrunedTraining
from linkadapt.study.run._trial import TrialSpec, run_trial

TINY = ["--trials", "2", "--train-episodes", "2", "--test-episodes", "3", "--set",
        "episode_slots=50", "--no-progress"]


@pytest.mark.parametrize("algo", ["sac", "a2c"])
def test_progress_csv_has_rows_at_the_quick_budget(run_cli, tmp_path: Path, algo: str) -> None:
    rc, _, err = run_cli("run", "--algo", algo, "--storage", str(tmp_path / "s.log"),
                         "--results", str(tmp_path / "r"), *TINY)
    assert rc == 0, err
    for n in (0, 1):
        rows = pd.read_csv(tmp_path / "r" / f"{algo}-quick" / f"trial-{n}" / "progress.csv")
        assert len(rows) >= 2 and "time/total_timesteps" in rows, rows  # was 0 bytes


def _scalars(run: Path) -> dict[str, list[int]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run))
    acc.Reload()
    return {tag: [e.step for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


def test_tensorboard_runs_are_named_after_their_trials_and_hold_the_csv_rows(
        run_cli, tmp_path: Path) -> None:
    pytest.importorskip("tensorboard")
    rc, _, err = run_cli("run", "--algo", "sac", "--storage", str(tmp_path / "s.log"),
                         "--results", str(tmp_path / "r"), "--tensorboard",
                         str(tmp_path / "tb"), *TINY)
    assert rc == 0, err
    assert sorted(p.name for p in (tmp_path / "tb").iterdir()) == ["sac-quick"]
    runs = tmp_path / "tb" / "sac-quick"
    assert sorted(p.name for p in runs.iterdir()) == ["trial-0", "trial-1"]  # was SAC_1, SAC_2
    for n in (0, 1):
        csv = pd.read_csv(tmp_path / "r" / "sac-quick" / f"trial-{n}" / "progress.csv")
        steps = _scalars(runs / f"trial-{n}")["time/fps"]
        assert steps == csv["time/total_timesteps"].tolist()  # the same rows, both written


def test_a_pruned_trials_run_is_marked(tmp_path: Path) -> None:
    pytest.importorskip("tensorboard")
    spec = get_algo("a2c")
    run = tmp_path / "tb" / "s" / "trial-0"
    tspec = TrialSpec(spec, ScenarioConfig(episode_slots=50, w1=0.3), 4, (1, 2), 0,
                      hyperparameters(spec, "paper", None, {}), tensorboard=str(run),
                      validation=(100, (7, 8)))
    with pytest.raises(PrunedTraining):
        run_trial(tspec, tmp_path / "r" / "s" / "trial-0", {"number": 0},
                  prune=lambda step, point: True)
    assert sorted(p.name for p in run.parent.iterdir()) == ["trial-0-pruned"]
    assert "time/fps" in _scalars(run.parent / "trial-0-pruned")


def test_a_run_leaves_no_empty_folder(run_cli, tmp_path: Path) -> None:
    rc, _, err = run_cli("run", "--algo", "ql", "--storage", str(tmp_path / "s.log"),
                         "--results", str(tmp_path / "r"), "--jobs", "2", "--trials", "3",
                         "--train-episodes", "1", "--test-episodes", "3", "--set",
                         "episode_slots=50", "--no-progress")
    assert rc == 0, err
    empty = [str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*")
             if p.is_dir() and not any(p.iterdir())]
    assert empty == []  # was .joblib-HOST/ and .progress/


def _sigint_as_a_terminal_sends_it() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)  # a background job starts with it ignored
    os.setpgrp()


def test_the_last_line_after_ctrl_c_counts_what_status_counts(tmp_path: Path, stall,
                                                             run_cli) -> None:
    env, wait = stall()
    storage = str(tmp_path / "s.log")
    p = subprocess.Popen(cli_command(
        "run", "--algo", "ql", "--storage", storage, "--study", "c", "--results",
        str(tmp_path / "r"), "--jobs", "2", "--trials", "4", "--train-episodes", "20",
        "--test-episodes", "3", "--set", "episode_slots=50", "--no-progress"),
        cwd=tmp_path, env=cli_env(env), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, preexec_fn=_sigint_as_a_terminal_sends_it)
    try:
        wait(2, p)  # both workers are mid-training
        os.killpg(p.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        out, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 130, err
    rc, status, serr = run_cli("status", "--storage", storage, "--json")
    assert rc == 0, serr
    (row,) = json.loads(status)
    assert row["failed"] == 2 and row["running"] == 0, row
    # was "0 failed": the workers had not yet recorded their trials when it was counted
    assert f"0/4 complete, 0 feasible, {row['failed']} failed, 0 surplus" in out, out

"""Small defects users reported (issue 21), each with a test that failed before its fix."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import cli_process


def _cli(args: list[str], cwd: Path, env: dict[str, str] | None = None
         ) -> subprocess.CompletedProcess:
    return cli_process(cwd, *args, env=env)


def test_report_refuses_an_unknown_format_at_once(tmp_path: Path) -> None:
    db = tmp_path / "absent.db"
    r = _cli(["report", "--format", "png,bmp", "--storage", f"sqlite:///{db}"], tmp_path)
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        "linkadapt: error: --format bmp: not a figure format (choose from png, pdf, svg)"]
    assert not db.exists() and not (tmp_path / "results").exists()
    assert "svg" in _cli(["report", "--help"], tmp_path).stdout


@pytest.mark.parametrize("typed", ["SAC", "sacc"])
def test_a_mistyped_algorithm_gets_the_closest_name(tmp_path: Path, typed: str) -> None:
    r = _cli(["run", "--algo", typed], tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert f"unknown algorithm '{typed}'" in r.stderr and "did you mean 'sac'?" in r.stderr


def test_sb3_training_leaves_no_temporary_log_folder(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """SB3 makes tempdir/SB3-<time> per learn() when no logger is set; ours sets one.

    SB3 asks ``tempfile.gettempdir()`` when ``learn`` sets up its logger, so this process's
    temporary folder, pointed here, is where a folder would appear. 16 steps: past SAC's
    learning start (a gradient step, its logger records) and one PPO rollout of its 16.
    """
    import tempfile

    from linkadapt.envs import InXLinkEnv, formulation
    from linkadapt.study.agents import ALGORITHMS, build_model

    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setattr(tempfile, "tempdir", None)  # gettempdir() reads TMPDIR again
    assert tempfile.gettempdir() == str(tmp_path)
    for algo in ("sac", "ppo"):
        model = build_model(algo, InXLinkEnv(formulation("aligned")), ALGORITHMS[algo].aligned,
                            0, 16)
        model.learn(total_timesteps=16)
        assert model.num_timesteps == 16 and (algo != "sac" or model._n_updates > 0)
    assert list(tmp_path.glob("SB3-*")) == []


def test_a_refused_resume_never_says_none(tmp_path: Path) -> None:
    common = ["--algo", "ql", "--study", "s", "--trials", "1", "--train-episodes", "1",
              "--test-episodes", "5", "--set", "episode_slots=50", "--no-progress"]
    assert _cli(["run", *common], tmp_path).returncode == 0
    r = _cli(["run", *common, "--w1", "0.3"], tmp_path)
    assert r.returncode == 2 and "fixed_w1 (unset -> 0.3)" in r.stderr, r.stderr
    assert "None" not in r.stderr


def test_evaluate_steps_zero_names_the_flag_not_the_field(tmp_path: Path) -> None:
    r = _cli(["evaluate", "--policy", "fbl-la", "--steps", "0"], tmp_path)
    assert r.returncode == 2 and r.stderr.strip() == \
        "linkadapt: error: --steps must be >= 1, got 0"


def test_evaluate_prints_the_parameters_a_reference_ran_with(tmp_path: Path) -> None:
    import json

    r = _cli(["evaluate", "--policy", "fbl-la", "--episodes", "2", "--steps", "20", "--json"],
             tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["params"] == {"margin_db": 3.0}  # its default, not {}


def test_a_missing_study_is_worded_alike_by_every_command(tmp_path: Path) -> None:
    db = f"sqlite:///{tmp_path / 's.db'}"
    r = _cli(["run", "--storage", db, "--algo", "ra", "--study", "x", "--trials", "1",
              "--test-episodes", "2", "--set", "episode_slots=20", "--no-progress"], tmp_path)
    assert r.returncode == 0, r.stderr
    want = f"linkadapt: error: no study 'nope' in {db}"
    for cmd in (["status", "--study", "nope"], ["report", "--studies", "nope"],
                ["judge", "--study", "nope"], ["delete", "--study", "nope", "--yes"]):
        r = _cli([*cmd, "--storage", db], tmp_path)
        assert r.returncode == 2 and r.stderr.strip() == want, (cmd, r.stderr)


def test_the_top_level_help_has_no_markup(tmp_path: Path) -> None:
    r = _cli(["--help"], tmp_path)
    assert r.returncode == 0 and "``" not in r.stdout


def test_scenario_lists_every_setting_the_sparse_ones_too(tmp_path: Path) -> None:
    import dataclasses

    from linkadapt.envs import ScenarioConfig

    r = _cli(["scenario"], tmp_path)
    assert r.returncode == 0, r.stderr
    listed = {line.split()[0] for line in r.stdout.splitlines()
              if line and not line.startswith(" ") and "named scenarios" not in line}
    assert {f.name for f in dataclasses.fields(ScenarioConfig)} <= listed
    assert any(line.startswith("obs_history ") and " 0 " in line
               for line in r.stdout.splitlines())


def test_trials_lists_every_trial_as_table_csv_and_json(tmp_path: Path) -> None:
    """``optuna trials -f`` for linkadapt studies: the same rows in three formats."""
    import io
    import json

    import pandas as pd

    db = f"sqlite:///{tmp_path / 's.db'}"
    r = _cli(["run", "--storage", db, "--algo", "fbl-la", "--study", "t", "--trials", "3",
              "--test-episodes", "2", "--set", "episode_slots=20", "--no-progress"], tmp_path)
    assert r.returncode == 0, r.stderr
    js = json.loads(_cli(["trials", "--storage", db, "-f", "json"], tmp_path).stdout)
    csv = pd.read_csv(io.StringIO(_cli(["trials", "--storage", db, "-f", "csv"],
                                       tmp_path).stdout))
    text = _cli(["trials", "--storage", db, "--study", "t"], tmp_path).stdout
    assert [x["number"] for x in js] == list(csv["number"]) == [0, 1, 2]
    assert [x["energy_fraction"] for x in js] == pytest.approx(list(csv["energy_fraction"]))
    assert all(x["param"] == "margin_db" and x["state"] == "COMPLETE" for x in js)
    assert len(text.strip().splitlines()) == 2 + 3 and text.startswith("study")
    r = _cli(["trials", "--storage", db, "--columns", "number,nope"], tmp_path)
    assert r.returncode == 2 and "no column nope" in r.stderr
    r = _cli(["trials", "--storage", db, "--study", "missing"], tmp_path)
    assert r.returncode == 2 and r.stderr.strip() == f"linkadapt: error: no study 'missing' in {db}"


def test_evaluate_names_the_parameter_it_ran_and_says_when_that_is_infeasible(run_cli) -> None:
    rc, out, err = run_cli("evaluate", "--policy", "fbl-la", "--episodes", "20")
    assert rc == 0, err
    assert out.splitlines()[0].strip() == "evaluate fbl-la margin_db=3"  # the default it used
    assert "note: fbl-la at margin_db=3 is infeasible" in err and "--param margin_db=" in err
    rc, out, err = run_cli("evaluate", "--policy", "mr", "--episodes", "20")
    assert rc == 0 and "note:" not in err  # feasible (and parameterless): nothing to say


def test_a_reader_that_stops_early_gets_no_error(tmp_path: Path) -> None:
    """`linkadapt evidence --list | head -4` printed "linkadapt: error: BrokenPipeError". The
    reader's end is closed before the command starts, so its first line already meets it."""
    r, w = os.pipe()
    os.close(r)
    try:
        p = subprocess.run([sys.executable, "-m", "linkadapt", "scenario"], cwd=tmp_path,
                           stdout=w, stderr=subprocess.PIPE, text=True, timeout=300)
    finally:
        os.close(w)
    assert p.returncode == 141 and p.stderr == ""


def test_a_broken_pipe_elsewhere_is_still_a_one_line_error(monkeypatch, capsys) -> None:
    """Only a closed stdout ends quietly: a pipe to a worker that breaks is an error."""
    from linkadapt.study import cli
    from linkadapt.study.cli import _tools

    def breaks(_a: object) -> int:
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(_tools, "cmd_scenario", breaks)
    assert cli.main(["scenario"]) == 1
    err = capsys.readouterr().err
    assert err == "linkadapt: error: BrokenPipeError: [Errno 32] Broken pipe\n"

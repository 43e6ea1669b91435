"""Where a study keeps what it stores: short user attributes that Optuna's own CLI prints in a
screen's width, everything else in system attributes read through one accessor; studies of
the old layout (all in user attributes: the committed storages under results/) read, resume
and verify as before; the package version is recorded, and a newer layout is refused."""

from __future__ import annotations

import json
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path
from typing import Any

import optuna
import pytest
from optuna.trial import TrialState

from linkadapt.envs import ScenarioConfig
from linkadapt.study.agents import find_shared_agent
from linkadapt.study.core import __version__
from linkadapt.study.run import StudyConfig, run_study
from linkadapt.study.storage import (
    SCHEMA,
    open_storage,
    shared_hashes,
    study_meta,
    study_token,
    trial_attrs,
)

OPTUNA = Path(sys.executable).with_name("optuna")
SMALL = ["--trials", "2", "--train-episodes", "1", "--test-episodes", "5", "--set",
         "episode_slots=50", "--no-progress"]
COMMITTED = Path(__file__).resolve().parents[2] / "results" / "scenarios"
OLD = "sac-cond-block-s0"  # a conditioned SAC study of the committed evidence


def _dump(db: Path) -> str:
    with sqlite3.connect(db) as con:
        return "\n".join(con.iterdump())


def _widest(*args: str) -> int:
    r = subprocess.run([str(OPTUNA), *args], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip(), "the Optuna CLI printed nothing"
    return max(len(line) for line in r.stdout.splitlines())


def test_the_optuna_cli_prints_lines_that_fit_a_screen(run_cli, tmp_path: Path) -> None:
    db = f"sqlite:///{tmp_path / 's.db'}"
    for algo in ("ql", "fbl-la"):
        rc, _, err = run_cli("run", "--algo", algo, "--storage", db, "--results",
                             str(tmp_path / "r"), *SMALL)
        assert rc == 0, err
    assert _widest("studies", "--storage", db) <= 200  # was 1,464
    for name in ("ql-quick", "fbl-la-quick"):
        assert _widest("trials", "--storage", db, "--study-name", name) <= 200  # was 1,626
    study = optuna.load_study(study_name="ql-quick", storage=db)
    assert study.user_attrs == {"algo": "ql", "scenario": "block", "formulation": "paper",
                                "agent": "per-trial", "seed": 0}
    assert all(set(t.user_attrs) == {"feasible"} for t in study.trials)
    meta = study_meta(study)
    assert meta is not None and meta["algo"] == "ql" and meta["version"] == __version__
    assert meta["scenario"]["episode_slots"] == 50
    attrs = trial_attrs(study.trials[0])
    assert set(attrs["artifact_sha256"]) >= {"metrics.json", "model.npz"}
    # the readers take what moved from the accessor: metrics, folders, hashes
    rc, out, err = run_cli("trials", "--storage", db, "--study", "ql-quick", "-f", "json")
    assert rc == 0, err
    rows = json.loads(out)
    assert [r["f1"] for r in rows] == [t.values[0] for t in study.trials]
    rc, out, err = run_cli("status", "--storage", db, "--verify")
    assert rc == 0 and "verified" in out, err
    model = Path(attrs["artifact_dir"]) / "model.npz"
    rc, out, err = run_cli("evaluate", "--model", str(model), "--episodes", "2")
    assert rc == 0, err  # verified against the hash stored in the new layout


def _old_copy(tmp_path: Path) -> tuple[str, Path]:
    if not (COMMITTED / "scenarios.db").is_file():
        pytest.skip("the committed evidence storage is not in this checkout")
    shutil.copy(COMMITTED / "scenarios.db", tmp_path / "scenarios.db")
    shutil.copytree(COMMITTED / OLD, tmp_path / OLD)
    return f"sqlite:///{tmp_path / 'scenarios.db'}", tmp_path


def _config_of(meta: dict[str, Any], db: str, results: Path, trials: int) -> StudyConfig:
    """The run that resumes a stored study: its locked settings, as stored."""
    preset = meta["preset"]
    return StudyConfig(
        algo=meta["algo"], study=OLD, storage=db, trials=trials, preset=preset["name"],
        train_episodes=preset["train_episodes"], test_episodes=preset["test_episodes"],
        space=meta["space"], seed=meta["seed"], agent_seed=meta["agent_seed"],
        sampler=meta["sampler"], agent=meta["agent"], shared_episodes=meta["shared_episodes"],
        scenario=ScenarioConfig.from_dict(meta["scenario"]), results=str(results),
        progress=False)


def test_a_study_of_the_old_layout_reads_resumes_and_verifies(run_cli, tmp_path: Path) -> None:
    db, results = _old_copy(tmp_path)
    study = optuna.load_study(study_name=OLD, storage=open_storage(db, create=False))
    assert "linkadapt" in study.user_attrs and "shared_agent" in study.user_attrs  # layout 1
    meta = study_meta(study)
    assert meta is not None and meta["agent"] == "conditioned" and "version" not in meta
    assert shared_hashes(study) == study.user_attrs["shared_agent"]
    assert study_token(study) == study.user_attrs["linkadapt_token"]
    first = study.trials[0]
    assert trial_attrs(first) == first.user_attrs
    assert find_shared_agent(results / OLD, study) is not None  # its hashes, read the old way
    told: list[str] = []
    res = run_study(_config_of(meta, db, results, trials=21), notify=told.append)
    assert res.counts["complete"] == 21 and told == []  # no version recorded: nothing to say
    new = optuna.load_study(study_name=OLD, storage=db).trials[-1]
    assert new.state == TrialState.COMPLETE and set(new.user_attrs) == {"feasible"}
    assert trial_attrs(new)["shared_agent_sha256"] == shared_hashes(study)["model.zip"]
    for args in (["status", "--verify"], ["trials", "-f", "json"], ["judge", "--json"]):
        rc, out, err = run_cli(*args, "--storage", db, "--study", OLD)
        assert rc == 0, (args, err)
    rows = json.loads(run_cli("trials", "--storage", db, "--study", OLD, "-f", "json")[1])
    assert len(rows) == 21 and all(r["f1"] is not None for r in rows)


def test_a_resume_under_another_version_is_told_and_a_newer_layout_refused(
        run_cli, tmp_path: Path) -> None:
    db = f"sqlite:///{tmp_path / 's.db'}"
    run = ["run", "--algo", "fbl-la", "--storage", db, "--study", "v", "--results",
           str(tmp_path / "r"), *SMALL]
    rc, _, err = run_cli(*run)
    assert rc == 0, err
    storage = open_storage(db)
    sid = storage.get_study_id_from_name("v")
    meta = storage.get_study_system_attrs(sid)["linkadapt:meta"]
    storage.set_study_system_attr(sid, "linkadapt:meta", {**meta, "version": "0.0.1"})
    rc, _, err = run_cli(*run[:-len(SMALL)], *SMALL[2:], "--trials", "3")
    assert rc == 0, err
    assert (f"linkadapt: study 'v' was created by linkadapt 0.0.1; resuming it under "
            f"linkadapt {__version__}") in err
    storage.set_study_system_attr(sid, "linkadapt:schema", SCHEMA + 1)
    before = _dump(tmp_path / "s.db")
    for args in (run, ["status", "--storage", db], ["trials", "--storage", db],
                 ["report", "--storage", db, "--out", str(tmp_path / "rep")]):
        rc, out, err = run_cli(*args)
        lines = err.strip().splitlines()
        assert rc != 0 and len(lines) == 1 and "Traceback" not in err, (args, err)
        assert f"in storage layout {SCHEMA + 1}; linkadapt {__version__} reads layouts up " \
               f"to {SCHEMA}: upgrade linkadapt" in lines[0], (args, err)
    assert _dump(tmp_path / "s.db") == before
    assert not (tmp_path / "rep").exists()

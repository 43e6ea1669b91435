"""Nothing lost, nothing wrong, nobody in: the silent-corruption and escape paths found by
fault injection, each reproduced on real storages, real signals and real files."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import optuna
import pytest
from conftest import KILLER
from optuna.trial import TrialState

from linkadapt.study.storage import study_meta, trial_attrs
from linkadapt.study.storage._open import open_storage
from linkadapt.study.storage._url import redact

FBL = ["--algo", "fbl-la", "--test-episodes", "5", "--set", "episode_slots=20", "--no-progress"]


def test_requeued_trial_gets_its_own_feasibility(
    tmp_path, study_name, start_cli, run_cli, load_trials
):
    """A ``ra`` trial SIGKILLed right after ``set_constraint``, then resumed: the retry (its
    own seed, hence its own feasibility) must store its own constraint, not the dead one's."""
    db = f"sqlite:///{tmp_path / 's.db'}"
    res = tmp_path / "res"
    args = ["run", "--storage", db, "--study", study_name, "--trials", "3", "--results",
            str(res), "--algo", "ra", "--set", "zeta_min_db=6", "--set", "m_min=550",
            "--set", "episode_slots=100", "--test-episodes", "100", "--no-progress"]
    p = start_cli(argv=[sys.executable, KILLER, *args],
                  env={"KILL_AT": "after-constraint", "KILL_NTH": "1"})
    p.communicate(timeout=120)
    assert p.returncode == -signal.SIGKILL
    (dead,) = load_trials(db, study_name)
    assert dead.state == TrialState.RUNNING and dead.constraints  # stored, then killed
    # Feasibility moves little between seeds; mark the dead attempt's value so that a copy of
    # it into the retry cannot pass for the retry's own.
    study = optuna.load_study(study_name=study_name, storage=open_storage(db))
    study._storage.set_trial_system_attr(dead._trial_id, "constraints:availability", -0.123)
    rc, out, err = run_cli(*args)
    assert rc == 0, err
    trials = load_trials(db, study_name)
    from linkadapt.study.evidence._status import verify_trial

    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    assert len(complete) == 3 and not [t for t in trials if t.state == TrialState.RUNNING]
    for t in complete:  # stored == metrics.json, for every trial (ra has no params to compare)
        assert verify_trial(t, 0.9) == [], t.number
    (retry,) = [t for t in trials if trial_attrs(t).get("retry_of") == dead.number]
    assert retry.state == TrialState.COMPLETE
    own = 0.9 - json.loads((Path(trial_attrs(retry)["artifact_dir"]) / "metrics.json")
                           .read_text())["feasible_episode_fraction"]
    # Optuna 5's named constraint, and the legacy list optuna-dashboard reads: both the retry's.
    assert retry.constraints == {"availability": pytest.approx(own), "0": pytest.approx(own)}
    rc, out, err = run_cli("status", "--storage", db, "--verify")
    assert rc == 0 and "verified" in out, err


def test_status_verify_catches_a_disagreeing_trial(tmp_path, study_name, run_cli):
    db = f"sqlite:///{tmp_path / 's.db'}"
    args = ["run", "--storage", db, "--study", study_name, "--trials", "2",
            "--results", str(tmp_path / "res"), *FBL]
    assert run_cli(*args)[0] == 0
    study = optuna.load_study(study_name=study_name, storage=open_storage(db))
    t = study.get_trials()[0]
    path = Path(trial_attrs(t)["artifact_dir"]) / "metrics.json"
    m = json.loads(path.read_text())
    m["feasible_episode_fraction"] = 0.5
    m["feasible"] = not m["feasible"]
    path.write_text(json.dumps(m))
    rc, out, err = run_cli("status", "--storage", db, "--verify")
    assert rc == 2 and f"trial {t.number}: constraint" in out
    assert len(err.strip().splitlines()) == 1


def test_torn_journal_tail_is_cut_before_the_next_append(tmp_path, run_cli, load_trials):
    journal = tmp_path / "j.log"
    args = ["run", "--storage", str(journal), "--study", "s", "--results", str(tmp_path / "r"),
            *FBL]
    assert run_cli(*args, "--trials", "2")[0] == 0
    size = journal.stat().st_size
    os.truncate(journal, size - 7)  # what a crash or a full disk leaves
    rc, out, err = run_cli(*args, "--trials", "3")
    assert rc == 0, err
    assert "torn last record" in err and "j.log.torn-0" in err
    assert (tmp_path / "j.log.torn-0").stat().st_size == size - 7
    lines = journal.read_bytes().splitlines(keepends=True)
    assert all(line.endswith(b"\n") for line in lines)
    for line in lines:
        json.loads(line)
    rc, out, err = run_cli("status", "--storage", str(journal), "--json")
    assert rc == 0, err
    assert json.loads(out)[0]["complete"] == 3
    assert run_cli("status", "--storage", str(journal), "--verify")[0] == 0


def _mount_tmpfs(path: Path, size: str) -> bool:
    path.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                       capture_output=True)
    return r.returncode == 0


def test_full_disk_journal_resumes_after_space_is_freed(tmp_path, run_cli, load_trials):
    disk = tmp_path / "disk"
    if not _mount_tmpfs(disk, "300k"):
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        journal = disk / "j.log"
        args = ["run", "--storage", str(journal), "--study", "s", "--results", str(disk / "r"),
                "--trials", "40", *FBL]
        rc, out, err = run_cli(*args)
        notice, error = err.strip().splitlines()  # the new storage is told, then the error
        assert rc != 0 and "Traceback" not in err and "creating new storage" in notice, err
        assert error.startswith("linkadapt: error: "), err
        subprocess.run(["mount", "-o", "remount,size=50m", str(disk)], check=True)
        rc, out, err = run_cli(*args)
        assert rc == 0, err
        assert "40/40 complete" in out
        rc, out, err = run_cli("status", "--storage", str(journal), "--verify")
        assert rc == 0, err
    finally:
        subprocess.run(["umount", "-l", str(disk)], capture_output=True)


@pytest.mark.parametrize("name", ["..", ".", "a/b", "x\nlinkadapt: error: forged"])
def test_study_name_cannot_escape_results_or_forge_lines(tmp_path, run_cli, name):
    victim = tmp_path / "res" / "victim"
    db = f"sqlite:///{tmp_path / 'v.db'}"
    assert run_cli("run", "--storage", db, "--study", "victim", "--trials", "1",
                   "--results", str(tmp_path / "res"), *FBL)[0] == 0
    before = (victim / "trial-0" / "episodes.csv").read_bytes()
    rc, out, err = run_cli("run", "--storage", f"sqlite:///{tmp_path / 't2.db'}", "--study",
                           name, "--trials", "1", "--results", str(victim / "x"), *FBL)
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "study name" in err
    assert (victim / "trial-0" / "episodes.csv").read_bytes() == before


def test_trial_folder_of_another_study_is_never_replaced(tmp_path):
    from linkadapt.study.agents._adapters import TrialError
    from linkadapt.study.artifacts._folder import check_owner

    folder = tmp_path / "trial-0"
    folder.mkdir()
    (folder / "trial.json").write_text(json.dumps({"study": "victim", "number": 0}))
    with pytest.raises(TrialError, match="refusing to replace"):
        check_owner(folder, {"study": "other", "number": 0})
    check_owner(folder, {"study": "victim", "number": 0})


@pytest.mark.parametrize("args", [
    ["evaluate", "--policy", "mr", "--set", "zeta_max_db=inf", "--json"],
    ["evaluate", "--policy", "fbl-la", "--param", "margin_db=nan"],
    ["evaluate", "--policy", "fbl-la", "--param", "margin_db=inf"],
    ["evaluate", "--policy", "olla", "--param", "step_up_db=-1"],
    ["evaluate", "--policy", "mr", "--set", "m_max=inf"],
    ["evaluate", "--policy", "mr", "--set", "outage_price=-1"],
    ["evaluate", "--policy", "mr", "--set", "outage_budget_share=0"],
    ["evaluate", "--policy", "mr", "--set", "dual_lr=nan"],
    ["evaluate", "--policy", "mr", "--set", "reward=nope"],
    ["evaluate", "--policy", "mr", "--set", "blocklength=min"],
    ["evaluate", "--policy", "mr", "--set", "genie_hopeless=x"],
    ["evaluate", "--policy", "mr", "--formulation", "nope"],
    ["evaluate", "--policy", "mr", "--set", "burst_th=1\nlinkadapt: error: forged"],
])
def test_bad_values_are_refused_in_one_line(run_cli, args):
    rc, out, err = run_cli(*args, "--episodes", "2", "--steps", "5")
    assert rc == 2, (out, err)
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert out == ""


def test_json_output_is_strict(run_cli):
    rc, out, err = run_cli("evaluate", "--policy", "genie", "--episodes", "3", "--steps", "20",
                           "--json")
    assert rc == 0, err
    json.loads(out, parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))


@pytest.mark.parametrize("cmd", ["status", "report"])
def test_read_commands_never_create_a_storage(tmp_path, run_cli, cmd):
    for url in (f"sqlite:///{tmp_path}/typo/x.db", str(tmp_path / "typo" / "j.log")):
        rc, out, err = run_cli(cmd, "--storage", url)
        assert rc == 2 and len(err.strip().splitlines()) == 1, err
        assert "typo" in err
        assert not (tmp_path / "typo").exists()
    rc, out, err = run_cli(cmd)  # the default storage, absent in this folder
    assert rc == 2 and "studies.db" in err
    assert not (tmp_path / "results").exists()


def test_sqlite_url_query_and_memory(tmp_path, run_cli):
    rc, out, err = run_cli("run", "--storage", f"sqlite:///{tmp_path}/x.db?timeout=5",
                           "--study", "s", "--trials", "1", *FBL)
    assert rc == 0, err
    assert (tmp_path / "x.db").is_file() and not list(tmp_path.glob("x.db?*"))
    for url in ("sqlite://", "sqlite:///:memory:"):
        rc, out, err = run_cli("run", "--storage", url, "--trials", "1", *FBL)
        assert rc == 2 and "outlive" in err or "vanish" in err, err


def test_storage_url_from_the_environment(tmp_path, run_cli):
    url = f"sqlite:///{tmp_path}/env.db"
    rc, out, err = run_cli("run", "--storage", "env:LA_URL", "--study", "s", "--trials", "1",
                           *FBL, env={"LA_URL": url})
    assert rc == 0, err
    assert (tmp_path / "env.db").is_file()
    rc, out, err = run_cli("status", "--storage", "env:LA_MISSING")
    assert rc == 2 and "LA_MISSING is not set" in err


def test_resume_with_another_sampler_is_refused(tmp_path, run_cli):
    db = f"sqlite:///{tmp_path / 's.db'}"
    base = ["run", "--storage", db, "--study", "s", "--trials", "1", *FBL]
    assert run_cli(*base)[0] == 0
    rc, out, err = run_cli(*base[:-1], "--sampler", "tpe", "--no-progress")
    assert rc == 2 and "sampler (random -> tpe)" in err, err


def test_half_made_study_is_completed_and_delete_works(tmp_path, run_cli):
    db = f"sqlite:///{tmp_path / 's.db'}"
    # What a kill between create_study and its metadata leaves: a study with no metadata.
    optuna.create_study(study_name="half", storage=open_storage(db),
                        directions=["minimize", "minimize"])
    rc, out, err = run_cli("run", "--storage", db, "--study", "half", "--trials", "1", *FBL)
    assert rc == 0, err
    study = optuna.load_study(study_name="half", storage=open_storage(db))
    assert study_meta(study)["algo"] == "fbl-la"
    assert study.metric_names == ["f1", "energy_fraction"]
    rc, out, err = run_cli("delete", "--storage", db, "--study", "half")
    assert rc == 2 and "--yes" in err  # no terminal to confirm on
    rc, out, err = run_cli("delete", "--storage", db, "--study", "half", "--yes")
    assert rc == 0, err
    assert not optuna.get_all_study_summaries(open_storage(db))


def test_interrupted_trial_without_a_retry_is_requeued(tmp_path, run_cli, load_trials):
    """A double Ctrl-C can leave a trial FAIL with no fail_reason and no retry."""
    db = f"sqlite:///{tmp_path / 's.db'}"
    args = ["run", "--storage", db, "--study", "s", "--results", str(tmp_path / "r"), *FBL]
    assert run_cli(*args, "--trials", "1")[0] == 0  # to create the study
    study = optuna.load_study(study_name="s", storage=open_storage(db))
    lost = study.ask({"margin_db": optuna.distributions.FloatDistribution(0.0, 25.0)})
    study.tell(lost, state=TrialState.FAIL)
    rc, out, err = run_cli(*args, "--trials", "2")
    assert rc == 0, err
    trials = load_trials(db, "s")
    (retry,) = [t for t in trials if trial_attrs(t).get("retry_of") == lost.number]
    assert retry.state == TrialState.COMPLETE and retry.params == lost.params


@pytest.mark.parametrize("url", [
    "postgresql://u:secret@127.0.0.1/db",
    "postgresql:/postgres:secret@127.0.0.1/db",
    "postgresql//postgres:secret@127.0.0.1/db",
    "postgresql://u:sec ret@127.0.0.1:5432/db",
    "postgresql://u:se@cret@127.0.0.1/db",
    "cannot open storage mysql://root:secret@localhost: refused",
])
def test_redact_hides_any_user_password_shape(url):
    out = redact(url)
    assert "secret" not in out and "sec ret" not in out and "cret" not in out, out
    assert "***" in out


def test_model_folder_without_complete_marker_is_refused(tmp_path, run_cli):
    db = f"sqlite:///{tmp_path / 's.db'}"
    res = tmp_path / "res"
    assert run_cli("run", "--storage", db, "--study", "s", "--trials", "1", "--results",
                   str(res), *FBL)[0] == 0
    folder = res / "s" / "trial-0"
    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    (copy / ".complete").unlink()
    rc, out, err = run_cli("evaluate", "--model", str(copy), "--episodes", "2")
    assert rc == 2 and "not the folder of a complete trial" in err
    rc, out, err = run_cli("evaluate", "--model", str(folder), "--episodes", "2", "--json")
    assert rc == 0, err


def test_workers_stop_when_their_parent_is_killed(tmp_path, start_cli, run_cli, load_trials,
                                                  stall):
    import time

    db = f"sqlite:///{tmp_path / 's.db'}"
    args = ["run", "--storage", db, "--study", "s", "--trials", "3", "--jobs", "2",
            "--results", str(tmp_path / "r"), "--algo", "ql", "--train-episodes", "20",
            "--test-episodes", "5", "--set", "episode_slots=100", "--no-progress"]
    hook_env, wait = stall()
    p = start_cli(*args, env=hook_env)
    wait(2, p)  # both workers are mid-training
    workers = [int(f.name.rsplit("-", 1)[1]) for f in (tmp_path / "_stalled").iterdir()]
    assert p.pid not in workers
    p.kill()  # the parent alone: its workers are reparented, not killed
    p.wait(timeout=30)  # (not communicate: the orphans hold its pipes)

    def alive(pid: int) -> bool:
        try:
            with open(f"/proc/{pid}/stat") as f:
                return f.read().rsplit(")", 1)[1].split()[0] != "Z"
        except OSError:
            return False

    deadline = time.monotonic() + 60
    while any(alive(w) for w in workers):
        assert time.monotonic() < deadline, "orphaned workers kept running"
        time.sleep(0.2)
    trials = load_trials(db, "s")
    assert not [t for t in trials if t.state == TrialState.RUNNING]
    assert len([t for t in trials if t.state == TrialState.WAITING]) == 2  # re-queued
    rc, out, err = run_cli(*args)
    assert rc == 0 and "3/3 complete" in out, err


def test_a_changed_model_file_is_refused_unless_trusted(tmp_path, run_cli):
    db = f"sqlite:///{tmp_path / 's.db'}"
    res = tmp_path / "res"
    assert run_cli("run", "--storage", db, "--study", "s", "--trials", "1", "--results",
                   str(res), "--algo", "ql", "--train-episodes", "1", "--test-episodes", "5",
                   "--set", "episode_slots=20", "--no-progress")[0] == 0
    folder = res / "s" / "trial-0"
    ok = ["evaluate", "--model", str(folder), "--episodes", "2", "--steps", "20", "--json"]
    rc, out, err = run_cli(*ok)
    assert rc == 0, err
    # Moved elsewhere (a shared folder): still verified against the storage its trial names.
    moved = tmp_path / "elsewhere" / "trial-0"
    shutil.copytree(folder, moved)
    assert run_cli(*ok[:2], str(moved), *ok[3:])[0] == 0
    model = moved / "model.npz"
    model.write_bytes(model.read_bytes() + b"\0")  # a crafted or damaged model
    rc, out, err = run_cli(*ok[:2], str(moved), *ok[3:])
    assert rc == 2 and "SHA-256 differs" in err and len(err.strip().splitlines()) == 1
    rc, out, err = run_cli(*ok[:2], str(moved), *ok[3:], "--storage",
                           f"sqlite:///{tmp_path / 'none.db'}")
    assert rc == 2 and "cannot verify" in err
    shutil.copy(folder / "model.npz", model)
    (moved / "model.npz").write_bytes((folder / "model.npz").read_bytes())
    assert run_cli(*ok[:2], str(moved), *ok[3:])[0] == 0
    model.write_bytes(model.read_bytes() + b"\0")
    rc, out, err = run_cli(*ok[:2], str(moved), *ok[3:], "--trust-model")
    assert rc in (0, 2) and "SHA-256" not in err  # trusted: loaded (or refused as corrupt)


def test_report_lists_artifacts_changed_since_their_trial_completed(tmp_path, run_cli):
    db = f"sqlite:///{tmp_path / 's.db'}"
    res = tmp_path / "res"
    assert run_cli("run", "--storage", db, "--study", "s", "--trials", "2", "--results",
                   str(res), *FBL)[0] == 0
    episodes = res / "s" / "trial-0" / "episodes.csv"
    episodes.write_text(episodes.read_text().replace("0", "1"))
    rc, out, err = run_cli("report", "--storage", db, "--out", str(tmp_path / "rep"))
    assert rc == 0, err
    md = (tmp_path / "rep" / "REPORT.md").read_text()
    assert "episodes.csv changed since its trial completed" in md
    assert "1 trial(s) have missing artifacts" in out


@pytest.mark.parametrize("layout", ["beside", "stem", "journal"])
def test_a_storage_moved_with_its_results_finds_its_trials_and_no_stranger(tmp_path, run_cli,
                                                                          layout):
    """A storage and its results copied elsewhere (a clone, another machine) keep their old
    absolute ``artifact_dir``s: readers find each trial beside the storage file instead (the
    results folder its own folder, or named after its stem), and only the folder whose
    trial.json and metrics.json are the trial's. The new storage is named relative to the cwd."""
    old = tmp_path / "old"
    file = {"beside": "s.db", "stem": "s.db", "journal": "s.log"}[layout]
    results = old / "s" if layout == "stem" else old
    args = [*FBL, "--trials", "2", "--study", "moved"]
    spell = (lambda d: str(d / file)) if layout == "journal" else \
        (lambda d: f"sqlite:///{d / file}")
    rc, _, err = run_cli("run", "--storage", spell(old), "--results", str(results), *args)
    assert rc == 0, err
    new = tmp_path / "new"
    shutil.copytree(old, new)
    shutil.rmtree(old)
    url = spell(Path("new"))  # relative to tmp_path, the cwd of run_cli
    rc, out, err = run_cli("status", "--storage", url, "--verify")
    assert rc == 0 and "verified:" in out, out + err
    moved = new / "s" / "moved" if layout == "stem" else new / "moved"
    from linkadapt.study.evidence import load_trials

    here = os.getcwd()
    os.chdir(tmp_path)
    try:
        df = load_trials(url)
        assert sorted(df["artifact_dir"]) == [str(Path(tmp_path, moved, f"trial-{i}"))
                                              for i in (0, 1)]
        # another trial's folder in trial-1's place is not taken for it: trial-1 is missing
        shutil.rmtree(moved / "trial-1")
        shutil.copytree(moved / "trial-0", moved / "trial-1")
        df = load_trials(url)
        assert str(df.set_index("number").loc[1, "artifact_dir"]).startswith(str(old))
    finally:
        os.chdir(here)
    rc, out, err = run_cli("status", "--storage", url, "--verify")
    assert rc == 2 and f"moved trial 1: {results / 'moved' / 'trial-1'}" in out, out + err
    assert "moved trial 0" not in out

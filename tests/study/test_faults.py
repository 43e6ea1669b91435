"""The second fault campaign's failures, each with the case that found it: real storages, real
processes, stopped at a known point (the ``stall`` fixture), never after a sleep."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import optuna
import pytest

from linkadapt.study.agents._lock import Lease
from linkadapt.study.core import host_name, process_start
from linkadapt.study.storage import (
    AGENT_LOCK_KEY,
    Writes,
    open_storage,
    trial_attrs,
    update_study,
)

COND = ["--algo", "sac", "--agent", "conditioned", "--formulation", "aligned", "--space",
        "aligned", "--train-episodes", "1", "--shared-episodes", "1", "--test-episodes", "5",
        "--set", "episode_slots=100", "--no-progress"]
REF = ["--algo", "ra", "--test-episodes", "5", "--set", "episode_slots=50", "--no-progress"]


def _study(url: str, name: str = "cond") -> optuna.Study:
    return optuna.create_study(study_name=name, storage=open_storage(url),
                               directions=["minimize", "minimize"])


def _lock(study: optuna.Study, age: float = 0.0, **content: object) -> None:
    """Plant the study's agent lock, held by ``content`` (this host), last beaten ``age`` s
    ago."""
    held = {"host": host_name(), "token": "t", "start": None, "folder": "/elsewhere",
            "beat": 0, "at": time.time() - age, **content}
    update_study(study, lambda _: Writes(system={AGENT_LOCK_KEY: held}))


# ---- 3. a lock naming this host and a live, unrelated PID --------------------------------

_ME = os.getpid()


@pytest.mark.parametrize(("age", "holder", "grace", "taken"), [
    (2 * 3600, {"pid": 1}, 30, True),  # PID 1 lives in every container: old means dead
    (0, {"pid": 1}, 30, False),  # without a start time, a fresh lock may be its builder's
    (0, {"pid": _ME, "start": process_start(_ME) + 1}, 3600, True),  # its PID reused
    (2 * 3600, {"pid": _ME, "start": process_start(_ME)}, 30, False),  # stopped, alive
], ids=["old-pid-1", "fresh-pid-1", "pid-reused", "stopped-builder"])
def test_a_lock_naming_this_host_is_taken_only_from_a_dead_builder(
        tmp_path: Path, age: float, holder: dict, grace: float, taken: bool) -> None:
    study = _study(f"sqlite:///{tmp_path / 's.db'}")
    _lock(study, age=age, **holder)
    assert (Lease(study, tmp_path / "res", 1, grace).take() is None) == taken


def test_a_run_never_waits_on_a_stale_pid_1_lock(tmp_path: Path, run_cli) -> None:
    """End to end: the campaign's case hung for ever; now the run takes the lock and builds.
    (The study is planted half-made, as a run killed before its metadata leaves it.)"""
    db, res = f"sqlite:///{tmp_path / 's.db'}", tmp_path / "res"
    _lock(_study(db), age=2 * 3600, pid=1, folder=str(res / "cond"))
    rc, out, err = run_cli("run", "--storage", db, "--results", str(res), "--study", "cond",
                           "--trials", "1", *COND, timeout=300)
    assert rc == 0, err
    assert "?:?" not in err and "waiting for the shared agent" not in err


# ---- 4. a password holding "/" or "@" ----------------------------------------------------

SLASHED = "Hunter2/xq"


@pytest.mark.postgres
def test_a_password_with_a_slash_is_never_printed_or_stored(pg_url, study_name, run_cli,
                                                            tmp_path: Path) -> None:
    """Trust auth accepts any password, so the whole run succeeds with it; nothing shows it."""
    user, _, rest = pg_url.partition("://")[2].partition("@")
    url = f"postgresql://{user}:{SLASHED}@{rest}"
    res = tmp_path / "res"
    rc, out, err = run_cli("run", "--storage", url, "--study", study_name, "--results",
                           str(res), "--trials", "1", *REF)
    assert rc == 0, err
    assert f"{user}:***@" in out
    rc2, out2, err2 = run_cli("status", "--storage", url)
    assert rc2 == 0, err2
    written = "".join(p.read_text(errors="replace") for p in res.rglob("*") if p.is_file())
    assert "trial.json" in {p.name for p in res.rglob("*")}
    for text in (out, err, out2, err2, written):
        assert SLASHED not in text and "Hunter2" not in text


def test_redact_agrees_with_the_parser_that_connects() -> None:
    from sqlalchemy.engine import make_url

    from linkadapt.study.storage import redact

    for url in ("postgresql://u:Hunter2/x@127.0.0.1:5432/db", "postgresql://u:p%40ss@h/db",
                "postgresql://u:a b c@h/db", "mysql+pymysql://u:s3cr/t?@h/db",
                "postgresql://u:pw@h/db?password=zz"):
        pw = make_url(url).password
        shown = redact(f"could not connect to {url} - refused")
        assert pw not in shown and "***" in shown, shown
        assert shown.startswith("could not connect to ") and shown.endswith(" - refused")


def test_a_password_with_an_unencoded_at_is_refused_without_showing_it(run_cli,
                                                                        tmp_path: Path) -> None:
    rc, out, err = run_cli("run", "--storage", "postgresql://u:p@ss@127.0.0.1:5432/db",
                           "--results", str(tmp_path / "res"), *REF)
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "%40" in err and "p@ss" not in err and "ss@" not in err
    assert not (tmp_path / "res").exists()


# ---- 5. a typo in the storage scheme ------------------------------------------------------

def test_an_unknown_scheme_is_refused_before_anything_is_written(run_cli,
                                                                  tmp_path: Path) -> None:
    rc, out, err = run_cli("run", "--storage", "sqlte:///x.db", *REF)
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "unknown storage scheme 'sqlte'" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no ./results/, no x.db


# ---- 6. study names that cannot be folders -------------------------------------------------

@pytest.mark.parametrize("name, says", [("x" * 300, "too long"),
                                        (".artifacts", "may not start with '.'")])
def test_a_bad_study_name_is_refused_before_any_write(run_cli, tmp_path: Path, name: str,
                                                      says: str) -> None:
    db = tmp_path / "s.db"
    rc, out, err = run_cli("run", "--storage", f"sqlite:///{db}", "--study", name,
                           "--results", str(tmp_path / "res"), *REF)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and says in err, err
    assert not db.exists() and not (tmp_path / "res").exists()


# ---- 1. the same study name in two storages, one results folder --------------------------

def _snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file()}


@pytest.mark.parametrize("legacy", [False, True], ids=["owner-file", "folder-from-before"])
def test_a_results_folder_of_another_storages_study_is_refused(run_cli, tmp_path: Path,
                                                               legacy: bool) -> None:
    a, b, res = f"sqlite:///{tmp_path / 'A.db'}", tmp_path / "B.log", tmp_path / "R"
    rc, _, err = run_cli("run", "--storage", a, "--study", "same", "--results", str(res),
                         "--trials", "3", *REF)
    assert rc == 0, err
    if legacy:  # a folder written before owner files: judged by its trial.json files
        (res / "same" / ".owner.json").unlink()
    before = _snapshot(res)
    rc, out, err = run_cli("run", "--storage", str(b), "--study", "same", "--results",
                           str(res), "--trials", "3", "--seed", "7", *REF)
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "holds study 'same' of storage" in err and "nothing was changed" in err
    assert _snapshot(res) == before and not b.exists()
    rc, out, err = run_cli("status", "--storage", a, "--verify")
    assert rc == 0, out + err


def test_the_same_storage_spelt_otherwise_may_resume(run_cli, tmp_path: Path) -> None:
    res = tmp_path / "R"
    rc, _, err = run_cli("run", "--storage", "sqlite:///A.db?timeout=30", "--study", "s",
                         "--results", str(res), "--trials", "1", *REF)
    assert rc == 0, err
    rc, _, err = run_cli("run", "--storage", f"sqlite:///{tmp_path / 'A.db'}", "--study", "s",
                         "--results", str(res), "--trials", "2", *REF)
    assert rc == 0, err


# ---- 2. delete while a run of the study goes on --------------------------------------------

def _stalled_run(start_cli, stall, db: str, res: Path, name: str):
    env, wait = stall()
    p = start_cli("run", "--storage", db, "--study", name, "--results", str(res), "--algo",
                  "ql", "--trials", "1", "--train-episodes", "1", "--test-episodes", "5",
                  "--set", "episode_slots=50", "--no-progress", env=env)
    wait(1, p)
    return p


def test_delete_refuses_while_trials_run_and_a_forced_delete_stops_the_run(
        tmp_path: Path, start_cli, run_cli, stall, load_trials) -> None:
    db, res = f"sqlite:///{tmp_path / 's.db'}", tmp_path / "res"
    p = _stalled_run(start_cli, stall, db, res, "live")
    rc, out, err = run_cli("delete", "--storage", db, "--study", "live", "--yes")
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "1 trial(s) running" in err and f":{p.pid}" in err and "--force" in err
    assert len(load_trials(db, "live")) == 1  # still there
    rc, out, err = run_cli("delete", "--storage", db, "--study", "live", "--yes", "--force")
    assert rc == 0, err
    # The same name again at once, in the same file: SQLite gives it the old study's id.
    rc, out, err = run_cli("run", "--storage", db, "--study", "live", "--results", str(res),
                           "--algo", "ra", "--trials", "1", "--test-episodes", "5", "--set",
                           "episode_slots=50", "--no-progress")
    assert rc == 0, err
    new = load_trials(db, "live")
    folder = res / "live" / "trial-0"
    mine = (folder / "trial.json").read_bytes()
    (tmp_path / "_release").touch()  # the old run's trial now ends
    out, err = p.communicate(timeout=120)
    assert p.returncode == 2, err
    notice, error = err.strip().splitlines()  # it made the storage, then the one-line error
    assert "creating new storage" in notice and "Traceback" not in err, err
    assert "was deleted from" in error and "its trial 0 is lost" in err
    after = load_trials(db, "live")  # the new study is untouched: its trial, its folder
    assert [(t.number, t.state, trial_attrs(t)) for t in after] == \
        [(t.number, t.state, trial_attrs(t)) for t in new]
    assert (folder / "trial.json").read_bytes() == mine


def test_delete_of_a_study_whose_run_died_needs_no_force(tmp_path: Path, start_cli, run_cli,
                                                        stall) -> None:
    db, res = f"sqlite:///{tmp_path / 's.db'}", tmp_path / "res"
    p = _stalled_run(start_cli, stall, db, res, "dead")
    p.kill()
    p.communicate(timeout=30)
    rc, out, err = run_cli("delete", "--storage", db, "--study", "dead", "--yes")
    assert rc == 0, err


# ---- smaller: a trial failed by another process -------------------------------------------

def test_a_worker_whose_trial_was_failed_elsewhere_goes_on(tmp_path: Path, start_cli,
                                                          stall, load_trials) -> None:
    """A stopped run resumed after its grace period finds its trial FAIL (a reaper on another
    host did it): one line, then the next trial, instead of ``Cannot tell a FAIL trial``."""
    from optuna.trial import TrialState

    from linkadapt.study.storage._open import open_storage

    db, res = f"sqlite:///{tmp_path / 's.db'}", tmp_path / "res"
    p = _stalled_run(start_cli, stall, db, res, "reaped")
    storage = open_storage(db)
    (t,) = load_trials(db, "reaped")
    assert storage.set_trial_state_values(t._trial_id, TrialState.FAIL)
    (tmp_path / "_release").touch()
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    assert "trial 0 of study 'reaped' was failed by another process" in err
    assert "Traceback" not in err and "Cannot tell" not in err
    states = [x.state for x in load_trials(db, "reaped")]
    # trial 0 stays FAIL, the next one completes the study (a re-queued copy of trial 0's
    # configuration may wait: a FAIL without a reason is retried, as after any crash)
    assert states[:2] == [TrialState.FAIL, TrialState.COMPLETE]
    assert states.count(TrialState.COMPLETE) == 1


# ---- smaller: a journal on a full disk -----------------------------------------------------

@pytest.fixture
def small_disk(tmpfs) -> Path:
    """A real 64 KiB tmpfs for the journal alone (the ``tmpfs`` fixture)."""
    return tmpfs("64k")


def test_a_journal_on_a_full_disk_stops_in_one_line_and_resumes(small_disk: Path, run_cli,
                                                                tmp_path: Path) -> None:
    import subprocess

    journal = small_disk / "j.log"
    args = ["run", "--storage", str(journal), "--study", "s", "--results",
            str(tmp_path / "res"), "--trials", "60", *REF]
    rc, out, err = run_cli(*args)
    notice, _ = err.strip().splitlines()  # the new storage is told, then one line of error
    assert rc != 0 and "creating new storage" in notice, err
    assert "AssertionError" not in err and "Should not reach" not in err
    assert "No space left" in err or "full" in err, err
    for backup in small_disk.glob("j.log.torn-*"):  # a backup is whole, or not there at all
        assert backup.stat().st_size > 0
    subprocess.run(["mount", "-o", "remount,size=50m", str(small_disk)], check=True)
    rc, out, err = run_cli(*args)
    assert rc == 0, err
    assert "60/60 complete" in out
    rc, out, err = run_cli("status", "--storage", str(journal), "--verify")
    assert rc == 0, out + err


def test_a_torn_journal_on_a_full_disk_keeps_no_empty_backup(small_disk: Path) -> None:
    from linkadapt.study.storage._journal import repair_torn_tail

    journal = small_disk / "j.log"
    body = b'{"op":1}\n' * 2000 + b'{"op":2,"torn'  # ~18 KB, its last record torn
    journal.write_bytes(body)
    st = os.statvfs(small_disk)
    with open(small_disk / "filler", "wb") as f:  # leave less than the copy would need
        f.write(b"\0" * max(0, st.f_bavail * st.f_frsize - 4096))
    with pytest.raises(OSError):
        repair_torn_tail(journal)
    assert not list(small_disk.glob("j.log.torn-*"))
    assert journal.read_bytes() == body  # nothing cut without its copy
    (small_disk / "filler").unlink()
    backup = repair_torn_tail(journal)
    assert backup is not None and backup.read_bytes() == body
    assert journal.read_bytes() == b'{"op":1}\n' * 2000


# ---- smaller: the tampered-agent refusal gives advice that works -------------------------

def test_a_changed_agent_that_trials_used_is_refused_with_advice_that_works(
        run_cli, tmp_path: Path) -> None:
    import shutil

    db, res = f"sqlite:///{tmp_path / 's.db'}", tmp_path / "res"
    base = ["run", "--storage", db, "--study", "c", "--results", str(res), *COND]
    rc, _, err = run_cli(*base, "--trials", "1", timeout=300)
    assert rc == 0, err
    model = res / "c" / "shared-agent" / "model.zip"
    good = model.read_bytes()
    model.write_bytes(good[:-10] + b"0123456789")  # changed after trials evaluated it
    rc, _, err = run_cli(*base, "--trials", "2", timeout=300)
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "restore its files" in err and "delete the folder" not in err
    # what deleting the folder would do: refused, as the advice says
    shutil.move(res / "c" / "shared-agent", tmp_path / "kept")
    rc, _, err = run_cli(*base, "--trials", "2", timeout=300)
    assert rc == 2 and "evaluated a shared agent" in err, err
    # restoring its files works
    shutil.move(tmp_path / "kept", res / "c" / "shared-agent")
    model.write_bytes(good)
    rc, out, err = run_cli(*base, "--trials", "2", timeout=300)
    assert rc == 0, err


# ---- smaller: a group SIGKILL leaves nothing in /dev/shm --------------------------------

def test_a_killed_two_job_run_leaves_nothing_in_dev_shm(tmp_path: Path, start_cli, run_cli,
                                                       stall, load_trials,
                                                       check_exact) -> None:
    import signal

    db, res = f"sqlite:///{tmp_path / 's.db'}", tmp_path / "res"
    args = ["run", "--storage", db, "--study", "k", "--results", str(res), "--algo", "ql",
            "--trials", "2", "--jobs", "2", "--train-episodes", "1", "--test-episodes", "5",
            "--set", "episode_slots=50", "--no-progress"]
    env, wait = stall()
    p = start_cli(*args, env=env, new_session=True)
    wait(2, p)  # both workers mid-training
    os.killpg(p.pid, signal.SIGKILL)
    p.communicate(timeout=30)
    assert not [x for x in os.listdir("/dev/shm") if x.startswith(
        f"joblib_memmapping_folder_{p.pid}_")]
    scratch = res / "k" / f".joblib-{host_name()}"  # joblib's folder, if it makes one
    rc, out, err = run_cli(*args, timeout=300)
    assert rc == 0, err
    check_exact(load_trials(db, "k"), 2, res / "k", 5,
                files=("episodes.csv", "bursts.csv", "metrics.json", "trial.json"))
    assert not scratch.exists()  # the dead run's folder removed, then the empty scratch one


def test_joblib_folders_of_dead_runs_are_removed_and_live_ones_kept(tmp_path: Path) -> None:
    import subprocess

    from linkadapt.study.run._recovery import clean_joblib_folders, joblib_folder

    dead = subprocess.Popen(["true"])
    dead.wait()
    scratch = joblib_folder(tmp_path)
    for pid in (dead.pid, os.getpid()):
        (scratch / f"joblib_memmapping_folder_{pid}_abc_def").mkdir(parents=True)
    clean_joblib_folders(tmp_path)
    assert [p.name for p in scratch.iterdir()] == \
        [f"joblib_memmapping_folder_{os.getpid()}_abc_def"]


def test_a_storage_moved_with_its_results_is_still_its_study(run_cli, tmp_path: Path) -> None:
    """The study token, not the path, says whose a folder is: move both and resume."""
    import shutil

    old, new = tmp_path / "old", tmp_path / "new"
    old.mkdir()
    rc, _, err = run_cli("run", "--storage", f"sqlite:///{old / 's.db'}", "--study", "m",
                         "--results", str(old / "res"), "--trials", "1", *REF)
    assert rc == 0, err
    shutil.move(old, new)
    rc, out, err = run_cli("run", "--storage", f"sqlite:///{new / 's.db'}", "--study", "m",
                           "--results", str(new / "res"), "--trials", "2", *REF)
    assert rc == 0, err
    assert "2/2 complete" in out


@pytest.mark.parametrize("owner_file", ["none", "tokenless"])
def test_a_study_from_before_tokens_moved_with_its_results_still_resumes(
        run_cli, tmp_path: Path, owner_file: str) -> None:
    """No token on either side: its trial files are matched against the stored trials."""
    import shutil

    import optuna

    from linkadapt.study.storage import set_study_token
    from linkadapt.study.storage._open import open_storage

    old, new = tmp_path / "old", tmp_path / "new"
    old.mkdir()
    rc, _, err = run_cli("run", "--storage", f"sqlite:///{old / 's.db'}", "--study", "m",
                         "--results", str(old / "res"), "--trials", "2", *REF)
    assert rc == 0, err
    # make it look as a study made before tokens and owner files
    study = optuna.load_study(study_name="m", storage=open_storage(f"sqlite:///{old / 's.db'}"))
    set_study_token(study, None)
    owner = old / "res" / "m" / ".owner.json"
    if owner_file == "none":  # before owner files
        owner.unlink()
    else:  # an owner file written while the study had no token
        owner.write_text(json.dumps({**json.loads(owner.read_text()), "token": None}))
    for p in (old / "res" / "m").glob("trial-*/trial.json"):
        d = json.loads(p.read_text())
        d.pop("study_token")
        p.write_text(json.dumps(d))
    shutil.move(old, new)
    rc, out, err = run_cli("run", "--storage", f"sqlite:///{new / 's.db'}", "--study", "m",
                           "--results", str(new / "res"), "--trials", "3", *REF)
    assert rc == 0, err
    # and another storage's study of that name is still refused
    rc, out, err = run_cli("run", "--storage", str(tmp_path / "other.log"), "--study", "m",
                           "--results", str(new / "res"), "--trials", "3", *REF)
    assert rc == 2 and "holds study 'm'" in err, err


def test_one_storage_spelt_two_ways_has_one_identity() -> None:
    from linkadapt.study.storage import storage_identity

    assert storage_identity("postgres://U@DB.example/x") == \
        storage_identity("postgresql+psycopg2://U@db.example:5432/x")
    assert storage_identity("sqlite:///a/../x.db?timeout=5") == storage_identity("sqlite:///x.db")
    assert storage_identity("postgresql://u@h/x") != storage_identity("postgresql://u@h/y")
    from linkadapt.study.storage import check_url

    check_url("sqlite:////tmp/a@b/c@d.db")  # an '@' in a file path holds no password


def test_a_password_with_two_unencoded_ats_is_refused_and_hidden(run_cli,
                                                                 tmp_path: Path) -> None:
    rc, out, err = run_cli("run", "--storage", "postgresql://u:p@ss/x@127.0.0.1:5432/db",
                           "--results", str(tmp_path / "res"), *REF)
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "%40" in err and "ss/x" not in err and "p@ss" not in err

"""Bad input: one line on stderr, a non-zero exit, and the stored study untouched.

Every case runs the real CLI against its own copy of one small study (SQLite database and
artifact folder) and compares a logical dump of the database and every stored file with the
copy's state before the command. The cases run concurrently, three at a time.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sqlite3
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from optuna.trial import TrialState

from linkadapt.study.storage import trial_attrs

STUDY = "base"
SCEN = ["--test-episodes", "20", "--set", "episode_slots=50", "--no-progress"]
RUN = ["run", "--storage", "{db}", "--results", "{res}", "--study", STUDY, *SCEN]
SECRET = "s3cret"
MISSING_DB = f"postgresql://postgres:{SECRET}@127.0.0.1:5432/linkadapt_no_such_db"

#: case id -> (argv template, text the one-line error must contain)
CASES: dict[str, tuple[list[str], str]] = {
    "unknown-algorithm": ([*RUN, "--algo", "nope"], "unknown algorithm 'nope'"),
    "unknown-sampler": ([*RUN, "--algo", "fbl-la", "--sampler", "nope"], "unknown sampler"),
    "unknown-preset": ([*RUN, "--algo", "fbl-la", "--preset", "nope"], "unknown preset"),
    "unknown-scenario-key": ([*RUN, "--algo", "fbl-la", "--set", "nokey=1"],
                             "unknown scenario key 'nokey'"),
    "w1-out-of-range": ([*RUN, "--algo", "sac", "--w1", "1.5"], "--w1 must lie in (0, 1)"),
    "trials-zero": ([*RUN, "--algo", "fbl-la", "--trials", "0"], "--trials must be >= 1"),
    "activation-zero": ([*RUN, "--algo", "fbl-la", "--set", "activation=0"], "activation"),
    "grace-not-above-interval": (
        [*RUN, "--algo", "fbl-la", "--heartbeat-interval", "5", "--grace-period", "5"],
        "--grace-period > --heartbeat-interval"),
    "malformed-url": ([*RUN, "--algo", "fbl-la", "--storage", "notaurl"],
                      "malformed storage URL"),
    "unreachable-db": ([*RUN, "--algo", "fbl-la", "--storage",
                        "postgresql://postgres@127.0.0.1:1/x"], "Connection refused"),
    # A missing database fails at once (no retry can mend it); a refused connection above
    # is retried for seconds first, as a restarting server would be.
    "missing-db-password": ([*RUN, "--algo", "fbl-la", "--storage", MISSING_DB],
                            "postgresql://postgres:***@127.0.0.1:5432/linkadapt_no_such_db"),
    "status-password": (["status", "--storage", MISSING_DB], "postgres:***@"),
    "report-password": (["report", "--storage", MISSING_DB, "--out", "{case}/report"],
                        "postgres:***@"),
    "study-exists-other-algorithm": ([*RUN, "--algo", "mr"], "different algo (fbl-la -> mr)"),
    "study-exists-other-scenario": ([*RUN, "--algo", "fbl-la", "--set", "episode_slots=60"],
                                    "different scenario (episode_slots: 50 -> 60)"),
    "results-under-a-file": ([*RUN, "--algo", "fbl-la", "--results", "{afile}/sub"],
                             "is not writable (Not a directory)"),
    "results-in-proc": ([*RUN, "--algo", "fbl-la", "--results", "/proc/linkadapt-test"],
                        "is not writable"),
    "model-reference-truncated": (["evaluate", "--model", "{case}/ref-trunc/model.json",
                                   "--trust-model"], "corrupt or truncated"),
    "model-ql-truncated": (["evaluate", "--model", "{case}/ql-trunc/model.npz", "--trust-model"],
                           "corrupt or truncated"),
    "model-sb3-truncated-zip": (["evaluate", "--model", "{case}/sac-trunc/model.zip",
                                 "--trust-model"], "corrupt or truncated"),
    "model-sb3-zip-of-junk": (["evaluate", "--model", "{case}/sac-junk/model.zip",
                               "--trust-model"], "corrupt or truncated"),
    # Untrusted, a model is refused before it is loaded unless its trial stored its hash.
    "model-sb3-junk-untrusted": (["evaluate", "--model", "{case}/sac-junk/model.zip"],
                                 "cannot verify"),
    "model-reference-truncated-untrusted": (["evaluate", "--model",
                                             "{case}/ref-trunc/model.json"], "SHA-256 differs"),
}


def snapshot(case: Path) -> dict[str, str]:
    """Logical dump of the database plus a hash of every file under the case folder."""
    out: dict[str, str] = {}
    db = case / "s.db"
    con = sqlite3.connect(db)
    out["db"] = hashlib.sha256("\n".join(con.iterdump()).encode()).hexdigest()
    con.close()
    for p in sorted(case.rglob("*")):
        if p.is_file() and not p.name.startswith("s.db"):
            out[str(p.relative_to(case))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def _model_folders(case: Path, trial0: Path) -> None:
    """Damaged copies of trial folders for the evaluate cases."""
    ref = case / "ref-trunc"
    shutil.copytree(trial0, ref)
    (ref / "model.json").write_text((ref / "model.json").read_text()[:7])
    trial_meta = json.loads((trial0 / "trial.json").read_text())
    for name, algo, model in (("ql-trunc", "ql", "model.npz"), ("sac-trunc", "sac", "model.zip"),
                              ("sac-junk", "sac", "model.zip")):
        d = case / name
        d.mkdir()
        (d / "trial.json").write_text(json.dumps({**trial_meta, "algo": algo, "kind": algo}))
        (d / ".complete").write_text("complete\n")
        if name == "ql-trunc":  # a real npz archive, cut in half
            import numpy as np

            np.savez(d / "model.npz", q=np.zeros((10, 4)), edges=np.linspace(0, 1, 11))
        else:
            with zipfile.ZipFile(d / model, "w") as z:
                z.writestr("data", '{"policy_class": "junk"}' + "x" * 4000)
                z.writestr("policy.pth", os.urandom(4000))
        if name != "sac-junk":
            data = (d / model).read_bytes()
            (d / model).write_bytes(data[: len(data) // 2])


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory, cli_in) -> dict[str, tuple[int, str, str, bool]]:
    """(rc, stdout, stderr, stored state unchanged) of every case, run concurrently."""
    base = tmp_path_factory.mktemp("baseline")
    rc, _, err = cli_in(base, "run", "--storage", f"sqlite:///{base / 's.db'}", "--results",
                         str(base / "res"), "--study", STUDY, "--algo", "fbl-la",
                         "--trials", "2", *SCEN)
    assert rc == 0, err
    afile = base / "afile"
    afile.write_text("a regular file, not a folder\n")
    root = tmp_path_factory.mktemp("cases")

    def one(case_id: str) -> tuple[int, str, str, bool]:
        case = root / case_id
        case.mkdir()
        shutil.copy(base / "s.db", case / "s.db")
        shutil.copytree(base / "res", case / "res")
        _model_folders(case, case / "res" / STUDY / "trial-0")
        before = snapshot(case)
        argv = [a.format(db=f"sqlite:///{case / 's.db'}", res=case / "res", case=case,
                         afile=afile) for a in CASES[case_id][0]]
        rc, out, err = cli_in(case, *argv)
        return rc, out, err, snapshot(case) == before

    with ThreadPoolExecutor(max_workers=3) as pool:
        return dict(zip(CASES, pool.map(one, CASES), strict=True))


def assert_one_line_error(rc: int, out: str, err: str, expected: str) -> None:
    assert rc != 0
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("linkadapt: error: "), err
    assert expected in lines[0], err
    assert "Traceback" not in err + out
    assert SECRET not in err + out


@pytest.mark.parametrize("case_id", list(CASES))
def test_bad_input_one_line_error_and_nothing_touched(outcomes, case_id):
    rc, out, err, unchanged = outcomes[case_id]
    assert_one_line_error(rc, out, err, CASES[case_id][1])
    assert out == ""
    assert unchanged, "the stored study or its artifacts changed"


@pytest.mark.postgres
def test_postgres_bad_inputs(pg_url, study_name, run_cli, tmp_path, load_trials):
    """Unknown database, unknown role (trust auth accepts any password, so a wrong password
    cannot be produced honestly on this server), and a study of another algorithm."""
    host = pg_url.rsplit("/", 1)[0]
    res = tmp_path / "res"
    args = ["run", "--results", str(res), "--study", study_name, *SCEN]
    rc, out, err = run_cli(*args, "--storage", pg_url, "--algo", "fbl-la", "--trials", "2")
    assert rc == 0, err
    before = [(t.number, t.state, t.params) for t in load_trials(pg_url, study_name)]
    files = sorted(p.relative_to(res) for p in res.rglob("*"))

    cases = [
        (f"{host}/linkadapt_no_such_db", ["--algo", "fbl-la"], 'database "linkadapt_no_such_db"'),
        (f"postgresql://linkadapt_no_such_role:{SECRET}@{host.split('@')[1]}/test",
         ["--algo", "fbl-la"], 'role "linkadapt_no_such_role" does not exist'),
        (pg_url, ["--algo", "mr"], "different algo (fbl-la -> mr)"),
        (pg_url, ["--algo", "fbl-la", "--set", "activation=0.5"], "different scenario"),
    ]
    for url, extra, expected in cases:
        rc, out, err = run_cli(*args, "--storage", url, *extra)
        assert_one_line_error(rc, out, err, expected)
    assert [(t.number, t.state, t.params) for t in load_trials(pg_url, study_name)] == before
    assert sorted(p.relative_to(res) for p in res.rglob("*")) == files


@pytest.mark.postgres
def test_password_never_printed_on_success(pg_url, study_name, run_cli, tmp_path):
    """Trust auth accepts the password, so run, status and report all succeed with it."""
    user, _, rest = pg_url.partition("://")[2].partition("@")
    url = f"postgresql://{user}:{SECRET}@{rest}"
    rc, out, err = run_cli("run", "--storage", url, "--study", study_name, "--results",
                           str(tmp_path / "res"), "--algo", "fbl-la", "--trials", "2", *SCEN)
    assert rc == 0, err
    assert f"{user}:***@" in out
    rc2, out2, err2 = run_cli("status", "--storage", url)
    assert rc2 == 0, err2
    assert study_name in out2
    rc3, out3, err3 = run_cli("report", "--storage", url, "--out", str(tmp_path / "report"))
    for text in (out, err, out2, err2, out3, err3):
        assert SECRET not in text


@pytest.fixture
def tiny_fs(tmpfs):
    """A real 256 KiB tmpfs (the ``tmpfs`` fixture)."""
    return tmpfs("256k")


def _fill(mnt: Path, leave: int) -> None:
    st = os.statvfs(mnt)
    free = st.f_bavail * st.f_frsize
    with open(mnt / "filler", "wb") as f:
        f.write(b"\0" * max(0, free - leave))


def test_disk_full_while_saving_artifacts(tiny_fs, tmp_path, run_cli, load_trials, check_exact):
    """A full disk fails the trial with its reason, stops the worker at once, re-queues the
    configuration, leaves no partial folder; after freeing space a resume completes."""
    db = f"sqlite:///{tmp_path / 's.db'}"
    args = ["run", "--storage", db, "--study", STUDY, "--results", str(tiny_fs), "--algo",
            "fbl-la", "--test-episodes", "200", "--set", "episode_slots=50", "--no-progress"]
    rc, out, err = run_cli(*args, "--trials", "2")
    assert rc == 0, err
    folder = tiny_fs / STUDY
    kept = {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    _fill(tiny_fs, leave=8192)  # room for the write probe and small files, not episodes.csv

    rc, out, err = run_cli(*args, "--trials", "4")
    assert_one_line_error(rc, out, err, "No space left on device")
    assert "re-queued" in err
    trials = load_trials(db, STUDY)
    states = [t.state for t in trials]
    assert states.count(TrialState.COMPLETE) == 2 and states.count(TrialState.FAIL) == 1
    (failed,) = [t for t in trials if t.state == TrialState.FAIL]
    assert "No space left on device" in trial_attrs(failed)["fail_reason"]
    (waiting,) = [t for t in trials if t.state == TrialState.WAITING]
    assert waiting.params == failed.params
    assert {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()} == kept
    # no partial folder: only the owner file and the two trials
    assert sorted(p.name for p in folder.iterdir()) == [".owner.json", "trial-0", "trial-1"]

    (tiny_fs / "filler").unlink()
    rc, out, err = run_cli(*args, "--trials", "4")
    assert rc == 0, err
    trials = load_trials(db, STUDY)
    check_exact(trials, 4, folder, 200)
    assert any(trial_attrs(t).get("retry_of") == failed.number and t.state == TrialState.COMPLETE
               for t in trials)

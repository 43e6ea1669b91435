"""Many workers, many (simulated) hosts, one study: exactly N trials, nothing lost.

A "host" is a ``linkadapt run`` process with its own ``LINKADAPT_HOSTNAME``: its worker tags
name that host, so the reaper of dead local PIDs in any other process cannot touch its trials,
which is what workers on real separate machines see.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import optuna
import pytest
from optuna.trial import TrialState

from linkadapt.study.artifacts._folder import PARTIAL_GLOB
from linkadapt.study.storage import trial_attrs
from linkadapt.study.storage._open import open_storage
from linkadapt.study.storage._trials import retry_callback

TEST_EPISODES = 5
REF = ["--algo", "fbl-la", "--test-episodes", str(TEST_EPISODES), "--set", "episode_slots=20",
       "--no-progress"]
REF_FILES = ("episodes.csv", "bursts.csv", "metrics.json", "trial.json", "model.json")

def wait_all(procs, timeout: float = 150) -> list[tuple[int, str, str]]:
    out = []
    for p in procs:
        o, e = p.communicate(timeout=timeout)
        out.append((p.returncode, o, e))
    return out


@pytest.mark.postgres
# (2, 10) repeats (3, 12)'s case, more trials than hosts: kept for make test-slow
@pytest.mark.parametrize(("workers", "n"), [pytest.param(2, 10, marks=pytest.mark.slow),
                                            (3, 12), (3, 2)])
def test_concurrent_hosts_on_postgres_complete_exactly_n(
    pg_url, study_name, start_cli, tmp_path, workers, n, load_trials, check_exact
):
    """Processes started together on an empty database (they race to create its schema too)."""
    res = tmp_path / "shared-results"
    args = ["run", "--storage", pg_url, "--study", study_name, "--trials", str(n),
            "--results", str(res), *REF]
    t0 = time.perf_counter()
    procs = [start_cli(*args, env={"LINKADAPT_HOSTNAME": f"host-{i}"}) for i in range(workers)]
    outs = wait_all(procs)
    elapsed = time.perf_counter() - t0
    for rc, o, e in outs:
        assert rc == 0, e
        assert f"{n}/{n} complete" in o
        assert "Traceback" not in e
    trials = load_trials(pg_url, study_name)
    check_exact(trials, n, res / study_name, TEST_EPISODES)
    hosts = {trial_attrs(t)["worker"].rsplit(":", 1)[0] for t in trials
             if t.state == TrialState.COMPLETE}
    if n >= 10:
        assert len(hosts) >= 2, hosts  # the work was really shared
    surplus = sum(1 for t in trials if trial_attrs(t).get("surplus"))
    print(f"\n{workers} hosts, {n} trials on PostgreSQL: {elapsed:.1f} s, "
          f"{surplus} surplus trial(s) (FAIL, never ran), trials by host: "
          f"{ {h: sum(1 for t in trials if trial_attrs(t).get('worker', '').startswith(h + ':')) for h in sorted(hosts)} }")  # noqa: E501


def test_journal_file_two_processes_one_machine(
    start_cli, tmp_path, study_name, load_trials, check_exact
):
    journal = tmp_path / "studies.log"
    res = tmp_path / "res"
    args = ["run", "--storage", str(journal), "--study", study_name, "--trials", "8",
            "--results", str(res), *REF]
    outs = wait_all([start_cli(*args), start_cli(*args)])
    for rc, _o, e in outs:
        assert rc == 0, e
    check_exact(load_trials(str(journal), study_name), 8, res / study_name, TEST_EPISODES)


def test_sqlite_two_processes_two_jobs_never_locked(
    start_cli, tmp_path, study_name, load_trials, check_exact
):
    """Four workers hammering one SQLite file with short trials: no 'database is locked'."""
    db = f"sqlite:///{tmp_path / 's.db'}"
    res = tmp_path / "res"
    args = ["run", "--storage", db, "--study", study_name, "--trials", "16", "--jobs", "2",
            "--results", str(res), *REF]
    t0 = time.perf_counter()
    outs = wait_all([start_cli(*args), start_cli(*args)])
    elapsed = time.perf_counter() - t0
    for rc, o, e in outs:
        assert rc == 0, e
        assert "locked" not in (o + e)
    check_exact(load_trials(db, study_name), 16, res / study_name, TEST_EPISODES)
    print(f"\nSQLite, 2 processes x --jobs 2, 16 trials: {elapsed:.1f} s")


@pytest.mark.postgres
def test_heartbeat_fails_dead_worker_of_other_host_and_requeues(
    pg_url, study_name, start_cli, run_cli, tmp_path, load_trials, check_exact, stall
):
    """Host A is SIGKILLed mid-training; host B's heartbeat check (not the PID reaper, which
    only trusts tags of its own host) fails the trial after the grace period and re-runs the
    same configuration."""
    interval, grace = 1, 3
    res = tmp_path / "shared-results"
    args = ["run", "--storage", pg_url, "--study", study_name, "--trials", "1",
            "--results", str(res), "--algo", "ql", "--train-episodes", "30",
            "--test-episodes", str(TEST_EPISODES), "--set", "episode_slots=1000",
            "--heartbeat-interval", str(interval), "--grace-period", str(grace), "--no-progress"]
    folder = res / study_name
    hook_env, wait = stall()
    a = start_cli(*args, env={"LINKADAPT_HOSTNAME": "host-a", **hook_env})
    wait(1, a)  # mid-training, at a known point
    a.kill()
    a.wait()
    t_kill = time.monotonic()
    (dead,) = [t for t in load_trials(pg_url, study_name) if t.state == TrialState.RUNNING]
    assert trial_attrs(dead)["worker"] == f"host-a:{a.pid}"

    b = start_cli(*args, env={"LINKADAPT_HOSTNAME": "host-b"})
    detection = None
    while detection is None:
        assert time.monotonic() < t_kill + 90, "dead trial never failed"
        states = {t.number: t.state for t in load_trials(pg_url, study_name)}
        if states[dead.number] == TrialState.FAIL:
            detection = time.monotonic() - t_kill
        time.sleep(0.1)
    o, e = b.communicate(timeout=120)
    assert b.returncode == 0, e

    trials = load_trials(pg_url, study_name)
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    assert len(complete) == 1
    (retry,) = complete
    failed = next(t for t in trials if t.number == dead.number)
    assert failed.state == TrialState.FAIL
    assert retry.params == failed.params and "w1" in retry.params  # same configuration
    assert trial_attrs(retry)["retry_of"] == dead.number
    assert retry.system_attrs["failed_trial"] == dead.number
    assert trial_attrs(retry)["worker"].startswith("host-b:")
    assert "fail_reason" not in trial_attrs(retry)  # the dead attempt's attrs are not inherited
    # the heartbeat did it: not before the grace period, and within it plus polling slack
    assert grace - interval - 0.5 <= detection <= grace + interval + 6, detection
    print(f"\nheartbeat detection of a SIGKILLed worker on another host: {detection:.1f} s "
          f"(interval {interval} s, grace {grace} s)")

    # host A's orphaned partial folder goes at the latest with the next run, whichever host
    # runs it (host B removes it itself when its start already found the trial stale)
    rc, o, e = run_cli(*args, env={"LINKADAPT_HOSTNAME": "host-c"})
    assert rc == 0, e
    assert not list(folder.glob(PARTIAL_GLOB))
    check_exact(load_trials(pg_url, study_name), 1, folder, TEST_EPISODES,
                files=(*REF_FILES[:4], "model.npz", "train_curve.csv"))


class _OtherHostActsAfterRead:
    """A study whose first ``get_trials`` returns, then lets ``act`` run: another host acting
    just after this process read the storage, the interleaving that once cost a trial files."""

    def __init__(self, study: optuna.Study, act) -> None:  # noqa: ANN001
        self._study, self._act = study, act

    def get_trials(self, *args, **kwargs):  # noqa: ANN002, ANN003, ANN201
        trials = self._study.get_trials(*args, **kwargs)
        act, self._act = self._act, None
        if act is not None:
            act()
        return trials

    def __getattr__(self, name: str):  # noqa: ANN204
        return getattr(self._study, name)


def test_recovery_sweep_spares_what_another_host_starts_after_it_reads_the_storage(tmp_path):
    """A run's start-up sweep read the storage, then listed the folder: a trial another host
    started in between had its partial folder removed while that host wrote into it (the
    placed trial then lacked ``episodes.csv``), and a trial placed in between was set aside
    as unknown. Each sweep must list the folder first."""
    from linkadapt.study.run._recovery import clean_partials, recover, seal_folders

    storage = open_storage(f"sqlite:///{tmp_path / 's.db'}")
    study = optuna.create_study(storage=storage, directions=["minimize", "minimize"])
    folder = tmp_path / "res"
    folder.mkdir()
    study.ask()  # a trial of a live worker, so each sweep has something to read
    (folder / f".trial-0.partial-{os.getpid()}-89abcdef@other-host").mkdir()
    seen: dict[str, Path] = {}

    def starts_a_trial() -> None:  # RUNNING in the storage before its folder exists
        t = study.ask()
        part = folder / f".trial-{t.number}.partial-{os.getpid()}-0123abcd@other-host"
        part.mkdir()
        (part / "episodes.csv").write_text("written by the other host\n")
        seen["partial"] = part

    def places_a_trial() -> None:  # placed before it is told COMPLETE, as run_trial does
        t = study.ask()
        placed = folder / f"trial-{t.number}"
        placed.mkdir()
        (placed / "trial.json").write_text("{}")
        seen["placed"] = placed

    (folder / "trial-0").mkdir()
    clean_partials(folder, _OtherHostActsAfterRead(study, starts_a_trial))
    seal_folders(_OtherHostActsAfterRead(study, places_a_trial), folder)
    assert set(seen) == {"partial", "placed"}, "a sweep never read the storage"
    assert (seen["partial"] / "episodes.csv").is_file(), "a live trial's partial was removed"
    assert seen["placed"].is_dir(), "a RUNNING trial's placed folder was set aside"
    recover(study, folder, grace_period=60)  # the whole sweep, run again: both still kept
    assert (seen["partial"] / "episodes.csv").is_file() and seen["placed"].is_dir()


@pytest.mark.filterwarnings("ignore:Heartbeat of storage")
def test_requeued_trial_does_not_inherit_attempt_attrs(tmp_path):
    """A retry popped by a live worker must not carry the dead worker's tag (the reaper would
    fail it under the live worker) nor its failure or metrics."""
    storage = open_storage(f"sqlite:///{tmp_path / 's.db'}")
    study = optuna.create_study(storage=storage, directions=["minimize", "minimize"])
    t = study.ask()
    t.suggest_float("w1", 0.1, 0.9)
    for k, v in {"worker": "gone:1", "fail_reason": "worker gone:1 died", "f1": 0.5}.items():
        t.set_user_attr(k, v)
    study.tell(t, state=TrialState.FAIL)
    failed = study.trials[0]
    cb = retry_callback()
    cb(study, failed)
    waiting = study.get_trials(states=(TrialState.WAITING,))
    assert len(waiting) == 1
    assert waiting[0].params == failed.params
    assert trial_attrs(waiting[0]) == {"retry_of": 0} and waiting[0].user_attrs == {}
    assert waiting[0].system_attrs["retry_history"] == [0]
    while waiting := study.get_trials(states=(TrialState.WAITING,)):  # it fails again, and again
        tid = waiting[0]._trial_id
        study._storage.set_trial_state_values(tid, TrialState.RUNNING)
        study._storage.set_trial_state_values(tid, TrialState.FAIL)
        cb(study, study._storage.get_trial(tid))
        assert len(study.trials) <= 4  # at most 3 retries per original trial
    assert len(study.trials) == 4
    assert study.trials[-1].system_attrs["retry_history"] == [0, 1, 2]


@pytest.mark.postgres
def test_dropped_connections_are_retried(
    pg_url, study_name, start_cli, tmp_path, load_trials, check_exact
):
    """``pg_terminate_backend`` on every connection of the workers, in a loop while two of
    them run: both finish, with exactly N trials (a dropped connection is transient)."""
    import psycopg2

    res = tmp_path / "shared-results"
    n = 12
    args = ["run", "--storage", pg_url, "--study", study_name, "--trials", str(n),
            "--results", str(res), *REF]
    procs = [start_cli(*args, env={"LINKADAPT_HOSTNAME": f"host-{i}"}) for i in range(2)]
    db = pg_url.rsplit("/", 1)[1]
    con = psycopg2.connect(pg_url.rsplit("/", 1)[0] + "/postgres")
    con.autocommit = True
    killed = 0
    def started() -> bool:  # both workers are in: the schema and the study exist
        try:
            return any(t.state == TrialState.COMPLETE for t in load_trials(pg_url, study_name))
        except Exception:
            return False

    while not started() and any(p.poll() is None for p in procs):
        time.sleep(0.1)
    with con.cursor() as cur:
        while any(p.poll() is None for p in procs):
            cur.execute("SELECT pg_terminate_backend(pid) FROM pg_stat_activity "
                        "WHERE datname = %s AND pid <> pg_backend_pid()", (db,))
            killed += sum(1 for (ok,) in cur.fetchall() if ok)
            time.sleep(0.3)
    con.close()
    outs = wait_all(procs)
    for rc, o, e in outs:
        assert rc == 0, e
        assert f"{n}/{n} complete" in o
    assert killed > 0, "no connection was dropped: the test proved nothing"
    check_exact(load_trials(pg_url, study_name), n, res / study_name, TEST_EPISODES)
    print(f"\n{killed} connections terminated while 2 workers ran {n} trials")


def test_journal_trial_killed_on_another_host_is_reaped(
    start_cli, run_cli, tmp_path, study_name, load_trials, check_exact, stall
):
    """Journals have no heartbeats of Optuna's: ours fail the dead trial of host A after the
    grace period, and host B completes the study instead of waiting for ever."""
    journal = tmp_path / "studies.log"
    res = tmp_path / "res"
    args = ["run", "--storage", str(journal), "--study", study_name, "--trials", "2",
            "--results", str(res), "--algo", "ql", "--train-episodes", "20",
            "--test-episodes", str(TEST_EPISODES), "--set", "episode_slots=50",
            "--heartbeat-interval", "1", "--grace-period", "3", "--no-progress"]
    hook_env, wait = stall()
    a = start_cli(*args, env={"LINKADAPT_HOSTNAME": "host-a", **hook_env})
    wait(1, a)
    a.kill()
    a.communicate(timeout=30)
    (dead,) = load_trials(str(journal), study_name)
    assert dead.state == TrialState.RUNNING and "heartbeat" in trial_attrs(dead)
    rc, out, err = run_cli(*args, env={"LINKADAPT_HOSTNAME": "host-b"}, timeout=120)
    assert rc == 0, err
    trials = load_trials(str(journal), study_name)
    check_exact(trials, 2, res / study_name, TEST_EPISODES,
                files=(*REF_FILES[:4], "model.npz", "train_curve.csv"))
    (failed,) = [t for t in trials if t.number == dead.number]
    assert failed.state == TrialState.FAIL and "heartbeat" in trial_attrs(failed)["fail_reason"]

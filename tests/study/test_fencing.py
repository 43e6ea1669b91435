"""One shared agent per study: its builder's lock and its publication belong to the study, in
its storage, and a builder that lost the lock can no longer publish (the lock's token is
checked inside the storage transaction that publishes). Real storages of each kind, real
processes, started and stopped at known points, never after a sleep."""

from __future__ import annotations

import json
import os
import signal
import sys
from pathlib import Path

import optuna
from conftest import KILLER

from linkadapt.study.agents._conditioned import AGENT_FILE, SHARED_DIR
from linkadapt.study.agents._lock import Lease, read_holder
from linkadapt.study.artifacts._hashes import sha256_file
from linkadapt.study.storage import (
    AGENT_HOME_KEY,
    AGENT_LOCK_KEY,
    Writes,
    open_storage,
    set_shared_hashes,
    shared_hashes,
    study_system_attrs,
    trial_attrs,
    update_study,
)


def _args(url: str, res: Path, name: str, trials: int, *extra: str) -> list[str]:
    return ["run", "--algo", "a2c", "--agent", "conditioned", "--formulation", "aligned",
            "--space", "aligned", "--storage", url, "--study", name, "--results", str(res),
            "--trials", str(trials), "--train-episodes", "1", "--shared-episodes", "3",
            "--test-episodes", "10", "--set", "episode_slots=100", "--no-progress", *extra]


def _new_study(url: str, name: str) -> optuna.Study:
    return optuna.create_study(study_name=name, storage=open_storage(url),
                               directions=["minimize", "minimize"])


def _one_agent(url: str, name: str, folder: Path, n: int) -> None:
    """n complete trials, every one evaluated the agent in ``folder``, whose files are the
    ones the study stores."""
    study = optuna.load_study(study_name=name, storage=open_storage(url))
    stored = shared_hashes(study)
    agent = folder / SHARED_DIR
    assert stored == {AGENT_FILE: sha256_file(agent / AGENT_FILE),
                      "model.zip": sha256_file(agent / "model.zip")}
    complete = [t for t in study.get_trials(deepcopy=False) if t.state.name == "COMPLETE"]
    assert len(complete) == n
    assert {trial_attrs(t)["shared_agent_sha256"] for t in complete} == {stored["model.zip"]}
    assert not list(folder.glob(f".{SHARED_DIR}.partial-*"))


def test_of_racing_processes_exactly_one_takes_the_lock(any_storage, study_name, tmp_path,
                                                         race):
    study = _new_study(any_storage, study_name)
    outs = race(3, any_storage, study_name, "take", tmp_path / "res")
    assert sorted(o["mine"] for o in outs) == [False, False, True], outs
    assert read_holder(study_system_attrs(study)[AGENT_LOCK_KEY]) is not None


def test_a_builder_whose_lock_was_taken_over_stores_nothing(any_storage, study_name,
                                                             tmp_path, monkeypatch):
    """The fence itself: A's lock is taken over (its host silent for longer than the grace
    period); A's publication and renewal are refused, inside the storage's transaction."""
    study = _new_study(any_storage, study_name)
    monkeypatch.setenv("LINKADAPT_HOSTNAME", "host-a")
    a = Lease(study, tmp_path / "res", 1, 3600)
    assert a.take() is None
    monkeypatch.delenv("LINKADAPT_HOSTNAME")
    # B's clock runs a minute ahead: A's last beat is older than B's grace whatever the speed
    # of the storage (on a tmpfs both takes can fall in the same millisecond)
    import time as real
    import types

    from linkadapt.study.agents import _lock

    monkeypatch.setattr(_lock, "time", types.SimpleNamespace(
        time=lambda: real.time() + 60.0, monotonic=real.monotonic))
    b = Lease(study, tmp_path / "res", 1, 0.001)
    assert b.take() is None
    assert not a.publish({"model.zip": "a"}) and not a.holds()
    assert shared_hashes(study) is None
    assert b.publish({"model.zip": "b"}) and b.holds()
    a.release()  # not A's to release
    assert shared_hashes(study) == {"model.zip": "b"}
    assert read_holder(study_system_attrs(study)[AGENT_LOCK_KEY]).token == b.me.token
    b.release()
    assert study_system_attrs(study)[AGENT_LOCK_KEY] is None


def test_two_results_folders_never_make_two_agents(any_storage, study_name, tmp_path,
                                                   start_cli, run_cli, stall):
    """SEP: A builds the study's agent into RA (stalled mid-training: it holds the lock); B,
    the same study with --results RB, is refused in one line instead of building a second
    agent that would overwrite A's hashes; A then completes the study with one agent."""
    ra, rb = tmp_path / "RA", tmp_path / "RB"
    env, wait = stall()
    a = start_cli(*_args(any_storage, ra, study_name, 2), env=env)
    wait(1, a)
    rc, out, err = run_cli(*_args(any_storage, rb, study_name, 2))
    assert rc == 2 and f"--results {ra}" in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    (tmp_path / "_release").touch()
    _, err_a = a.communicate(timeout=300)
    assert a.returncode == 0, err_a
    assert not (rb / study_name / SHARED_DIR).exists()
    _one_agent(any_storage, study_name, ra / study_name, 2)
    rc, out, err = run_cli(*_args(any_storage, rb, study_name, 3))  # published: still refused
    assert rc == 2 and f"--results {ra}" in err, err
    rc, out, err = run_cli("status", "--storage", any_storage, "--study", study_name,
                           "--verify")
    assert rc == 0, out + err


def test_a_stopped_builder_never_overwrites_its_successor(any_storage, study_name, tmp_path,
                                                          start_cli, run_cli):
    """TOCTOU: A (host-a) is stopped with its agent trained and hashed, just before it
    stores the hashes. B, on this host, waits out the grace period, takes the lock over,
    builds and publishes its agent and completes the study. A, continued, stores nothing and
    says why in one line; the study keeps B's agent, verifies, and resumes."""
    res = tmp_path / "res"
    folder = res / study_name
    args = _args(any_storage, res, study_name, 2, "--heartbeat-interval", "1",
                 "--grace-period", "4")
    a = start_cli(argv=[sys.executable, KILLER, *args],
                  env={"KILL_AT": "shared-before-store", "KILL_NTH": "1",
                       "KILL_SIGNAL": "STOP", "LINKADAPT_HOSTNAME": "host-a"})
    _, status = os.waitpid(a.pid, os.WUNTRACED)
    assert os.WIFSTOPPED(status), a.communicate()
    rc, out, err = run_cli(*args)
    assert rc == 0, err
    assert f"waiting for the shared agent that host-a:{a.pid}" in err, err
    os.kill(a.pid, signal.SIGCONT)
    _, err_a = a.communicate(timeout=120)
    assert a.returncode == 2 and "lost the shared agent's lock" in err_a, err_a
    notice, _ = err_a.strip().splitlines()  # A made the storage, then stopped in one line
    assert "creating new storage" in notice, err_a
    _one_agent(any_storage, study_name, folder, 2)
    built_by = json.loads((folder / SHARED_DIR / AGENT_FILE).read_text())["built_by"]
    assert not built_by.endswith(f":{a.pid}")
    rc, out, err = run_cli("status", "--storage", any_storage, "--study", study_name,
                           "--verify")
    assert rc == 0, out + err
    rc, out, err = run_cli(*_args(any_storage, res, study_name, 3))
    assert rc == 0, err
    _one_agent(any_storage, study_name, folder, 3)


def test_an_agent_published_before_the_storage_lock_resumes_and_verifies(
        tmp_path, study_name, run_cli):
    """A study whose agent was published under the old scheme (hashes alone, no home or lock
    record) resumes with that agent; ``status --verify`` passes, and fails, naming the trials,
    once its hashes are overwritten (as a version without the fence could)."""
    db, res = f"sqlite:///{tmp_path / 's.db'}", tmp_path / "res"
    rc, _, err = run_cli(*_args(db, res, study_name, 1))
    assert rc == 0, err
    study = optuna.load_study(study_name=study_name, storage=open_storage(db))
    old = Writes(system={AGENT_HOME_KEY: None, AGENT_LOCK_KEY: None})  # as if never written
    assert update_study(study, lambda _: old)
    rc, _, err = run_cli(*_args(db, res, study_name, 2))
    assert rc == 0, err
    _one_agent(db, study_name, res / study_name, 2)
    rc, out, err = run_cli("status", "--storage", db, "--verify")
    assert rc == 0, out + err
    set_shared_hashes(study, {AGENT_FILE: "0" * 64, "model.zip": "1" * 64})
    rc, out, err = run_cli("status", "--storage", db, "--verify")
    assert rc != 0 and f"{study_name} trial 0: evaluated shared agent" in out, out + err
    assert "two agents in one study" in out, out

"""The suite's fork server (tests/_forkcli.py) runs a CLI call as a fresh interpreter does."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import optuna
import pytest
from conftest import _fork_server, cli_command, cli_env

from linkadapt.study.storage import WORKER_ATTR, trial_attrs


def _both(tmp_path: Path, *args: str, env: dict[str, str] | None = None
          ) -> list[tuple[int, str, str, list[str]]]:
    """(rc, stdout, stderr, files left) of ``args`` forked and fresh, each in its own folder
    (``{d}`` in an argument is that folder)."""
    out = []
    for how in ("fork", "fresh"):
        d = tmp_path / how
        d.mkdir(exist_ok=True)
        argv = [a.replace("{d}", str(d)) for a in args]
        if how == "fork":
            rc, o, e = _fork_server().run(str(d), argv, cli_env(env), 300)
        else:
            p = subprocess.run(cli_command(*argv), cwd=d, env=cli_env(env),
                               capture_output=True, text=True, timeout=300)
            rc, o, e = p.returncode, p.stdout, p.stderr
        files = sorted(str(f.relative_to(d)) for f in d.rglob("*")
                       if f.is_file() and f.parent.name != ".artifacts")  # (uuid names)
        out.append((rc, o.replace(str(d), "{d}"), e.replace(str(d), "{d}"), files))
    return out


def test_a_forked_call_leaves_what_a_fresh_one_leaves(tmp_path):
    run = ["run", "--storage", "sqlite:///{d}/s.db", "--results", "{d}/res", "--study", "s",
           "--algo", "fbl-la", "--trials", "2", "--test-episodes", "10", "--set",
           "episode_slots=50", "--no-progress"]
    forked, fresh = _both(tmp_path, *run)
    assert forked[0] == fresh[0] == 0, (forked[2], fresh[2])
    assert forked[1:3] == fresh[1:3]
    # the same files: no SQLite -wal or -shm left behind by a child that skipped its shutdown
    assert forked[3] == fresh[3] and "s.db-wal" not in forked[3]
    forked, fresh = _both(tmp_path, "evaluate", "--model", "{d}/res/s/trial-0", "--json",
                          "--episodes", "5", "--steps", "50")
    assert ({k: v for k, v in json.loads(forked[1]).items() if k != "seconds"}
            == {k: v for k, v in json.loads(fresh[1]).items() if k != "seconds"})


def test_an_error_and_its_exit_code_are_the_fresh_ones(tmp_path):
    forked, fresh = _both(tmp_path, "run", "--algo", "nope", "--storage", "sqlite:///{d}/s.db")
    assert forked[:3] == fresh[:3] and forked[0] == 2
    assert forked[2].startswith("linkadapt: error: unknown algorithm 'nope'")


def test_a_forked_call_runs_in_its_folder_with_its_environment(tmp_path):
    """Relative paths resolve in the caller's folder; a variable the caller sets is seen."""
    run = ["run", "--storage", "sqlite:///s.db", "--results", "res", "--study", "s", "--algo",
           "mr", "--trials", "1", "--test-episodes", "5", "--set", "episode_slots=20",
           "--no-progress"]
    forked, fresh = _both(tmp_path, *run, env={"LINKADAPT_HOSTNAME": "forkhost"})
    assert forked[0] == fresh[0] == 0 and forked[3] == fresh[3]
    assert "s.db" in forked[3]
    (trial,) = optuna.load_study(study_name="s",
                                 storage=f"sqlite:///{tmp_path / 'fork' / 's.db'}").trials
    assert trial_attrs(trial)[WORKER_ATTR].startswith("forkhost:")


def test_the_server_outlives_a_timeout_and_a_caller_that_hangs_up(tmp_path):
    server = _fork_server()
    with pytest.raises(subprocess.TimeoutExpired):  # a study far longer than the timeout
        server.run(str(tmp_path), ["evaluate", "--policy", "genie", "--episodes", "100000"],
                   cli_env(), 2)
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:  # connects, sends nothing
        s.connect(server.path)
    rc, out, err = server.run(str(tmp_path), ["--version"], cli_env(), 60)
    assert rc == 0 and out.startswith("linkadapt") and server.alive(), err


def test_a_started_kill_point_run_dies_and_leaves_what_a_fresh_one_does(tmp_path, start_cli):
    """``start_cli(argv=[python, KILLER, ...])`` forks: the same death (-9), the same trials
    and files as the script in a fresh interpreter, and its pid is the CLI's own."""
    from conftest import KILLER, _forks

    assert _forks({"KILL_AT": "x", "KILL_NTH": "1"})
    run = ["run", "--storage", "sqlite:///{d}/s.db", "--results", "{d}/res", "--study", "s",
           "--algo", "fbl-la", "--trials", "2", "--test-episodes", "5", "--set",
           "episode_slots=20", "--no-progress"]
    env = {"KILL_AT": "after-rename", "KILL_NTH": "2"}
    seen = []
    for how in ("fork", "fresh"):
        d = tmp_path / how
        d.mkdir()
        argv = [a.replace("{d}", str(d)) for a in run]
        if how == "fork":
            p = start_cli(argv=[sys.executable, KILLER, *argv], env=env)
            assert type(p).__name__ == "ForkedProcess"
        else:
            p = subprocess.Popen([sys.executable, KILLER, *argv], cwd=d, env=cli_env(env),
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        out, err = p.communicate(timeout=120)
        trials = optuna.load_study(study_name="s", storage=f"sqlite:///{d / 's.db'}").trials
        assert all(trial_attrs(t)[WORKER_ATTR].endswith(f":{p.pid}") for t in trials)
        files = sorted(str(f.relative_to(d)) for f in d.rglob("*")
                       if f.is_file() and f.parent.name != ".artifacts")
        seen.append((p.returncode, out, err.replace(str(d), "{d}"),
                     [t.state.name for t in trials], files))
    assert seen[0] == seen[1] and seen[0][0] == -9 and seen[0][3] == ["COMPLETE", "RUNNING"]


def test_a_started_process_runs_the_stall_hook_and_takes_signals(tmp_path, start_cli, stall):
    """The ``stall`` hook's ``PYTHONPATH`` reaches a forked child as start-up would give it
    (its ``sitecustomize`` runs), and ``poll``, ``kill`` and ``wait`` act as ``Popen``'s."""
    env, wait = stall()
    p = start_cli("run", "--storage", f"sqlite:///{tmp_path / 's.db'}", "--algo", "ql",
                  "--trials", "1", "--train-episodes", "1", "--test-episodes", "2", "--set",
                  "episode_slots=20", "--no-progress", env=env, new_session=True)
    assert type(p).__name__ == "ForkedProcess" and os.getpgid(p.pid) == p.pid
    wait(1, p)
    (mark,) = (tmp_path / "_stalled").iterdir()
    assert mark.name == f"train-ql-{p.pid}" and p.poll() is None
    p.kill()
    assert p.wait(timeout=30) == -9 and p.poll() == -9
    out, err = p.communicate(timeout=30)
    # run announces the storage it creates, and nothing else reaches the terminal
    assert out == "" and err == f"linkadapt: creating new storage {tmp_path / 's.db'}\n"

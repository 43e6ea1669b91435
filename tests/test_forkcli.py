"""The suite's fork server (tests/_forkcli.py) runs a CLI call as a fresh interpreter does."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

from conftest import _fork_server, cli_command, cli_env


def _both(tmp_path: Path, *args: str) -> list[tuple[int, str, str, list[str]]]:
    """(rc, stdout, stderr, files left) of ``args`` forked and fresh, each in its own folder
    (``{d}`` in an argument is that folder)."""
    out = []
    for how in ("fork", "fresh"):
        d = tmp_path / how
        d.mkdir(exist_ok=True)
        argv = [a.replace("{d}", str(d)) for a in args]
        if how == "fork":
            rc, o, e = _fork_server().run(str(d), argv, cli_env(), 300)
        else:
            p = subprocess.run(cli_command(*argv), cwd=d, env=cli_env(), capture_output=True,
                               text=True, timeout=300)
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

"""A storage that cannot open claims nothing: no results folder, no ``.owner.json`` to refuse
the corrected command afterwards."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.mark.parametrize("bad", ["typo.log", "sqlite:///typo.db"])
def test_a_storage_that_cannot_open_leaves_no_claim(run_cli, tmp_path: Path, bad: str) -> None:
    (tmp_path / bad.removeprefix("sqlite:///")).mkdir()  # a directory where a file belongs
    storage = bad if bad.startswith("sqlite") else str(tmp_path / bad)
    if bad.startswith("sqlite"):
        storage = f"sqlite:///{tmp_path / 'typo.db'}"
    rc, _, err = run_cli("run", "--algo", "fbl-la", "--storage", storage, "--study", "s",
                         "--results", str(tmp_path / "r"), "--trials", "1")
    assert rc != 0 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "r").exists()  # nothing claimed, nothing created
    rc, out, err = run_cli("run", "--algo", "fbl-la", "--storage", str(tmp_path / "good.log"),
                           "--study", "s", "--results", str(tmp_path / "r"), "--trials", "1",
                           "--preset", "quick")
    assert rc == 0, err  # the corrected command is not refused
    assert (tmp_path / "r" / "s" / ".owner.json").is_file()


def test_a_results_path_under_a_file_is_refused_before_anything(run_cli, tmp_path: Path):
    (tmp_path / "afile").write_text("x")
    rc, _, err = run_cli("run", "--algo", "fbl-la", "--storage", str(tmp_path / "s.log"),
                         "--study", "s", "--results", str(tmp_path / "afile" / "r"))
    assert rc != 0 and "not writable" in err and not (tmp_path / "s.log").exists()


@pytest.mark.parametrize(("args", "said"), [
    (["--seed", "-1"], "--seed must lie in [0, 2**63), got -1"),
    (["--max-failures", "0"], "--max-failures must be >= 1"),
    (["--study", ""], "a study needs a name"),
    (["--study", "   "], "a study needs a name"),
])
def test_values_that_cannot_work_are_refused_before_any_study(run_cli, tmp_path, args, said):
    rc, _, err = run_cli("run", "--algo", "fbl-la", "--storage", str(tmp_path / "s.log"),
                         "--results", str(tmp_path / "r"), "--trials", "1", *args)
    assert rc != 0 and said in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "s.log").exists() and not (tmp_path / "r").exists()


def test_evaluate_refuses_a_negative_seed(run_cli):
    rc, _, err = run_cli("evaluate", "--policy", "fbl-la", "--seed", "-1", "--episodes", "2")
    assert rc != 0 and "--seed must lie in [0, 2**63), got -1" in err

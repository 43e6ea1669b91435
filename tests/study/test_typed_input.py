"""What a user types is checked before anything is stored: a storage that does not exist is
announced by ``run`` and never made by a command that reads (no file, no Optuna schema in an
empty PostgreSQL database); a refusal writes nothing; a mistyped name is offered the closest
one, by edit distance, in one line."""

from __future__ import annotations

from pathlib import Path

import pytest

SMALL = ["--algo", "fbl-la", "--trials", "1", "--test-episodes", "5", "--set",
         "episode_slots=50", "--no-progress"]
#: Every command that only reads a storage.
READS = [["status"], ["status", "--verify"], ["trials"], ["judge"], ["report", "--out", "rep"],
         ["delete", "--study", "s", "--yes"], ["rejudge", "--out", "rej"]]


def _one_line_error(rc: int, err: str, said: str) -> None:
    lines = err.strip().splitlines()
    assert rc != 0 and len(lines) == 1 and lines[0].startswith("linkadapt: error: "), err
    assert said in lines[0] and "Traceback" not in err, err


@pytest.mark.parametrize("kind", ["sqlite", "journal"])
def test_run_announces_the_storage_it_creates(run_cli, tmp_path: Path, kind: str) -> None:
    path = tmp_path / ("rigth.db" if kind == "sqlite" else "rigth.log")
    storage = f"sqlite:///{path}" if kind == "sqlite" else str(path)
    run = ["run", "--storage", storage, "--results", str(tmp_path / "r"), *SMALL]
    rc, out, err = run_cli(*run)
    assert rc == 0 and err.strip() == f"linkadapt: creating new storage {path}", err
    rc, out, err = run_cli(*run)  # there now: nothing to tell
    assert rc == 0 and err == "", err


@pytest.mark.parametrize("read", READS, ids=lambda r: "-".join(r))
@pytest.mark.parametrize("missing", ["sqlite:///rigth.db", "rigth.log"])
def test_a_read_never_creates_a_storage(run_cli, tmp_path: Path, read: list[str],
                                        missing: str) -> None:
    rc, out, err = run_cli(read[0], "--storage", missing, *read[1:])
    _one_line_error(rc, err, "rigth")
    assert sorted(p.name for p in tmp_path.iterdir()) == []


@pytest.mark.postgres
def test_a_read_of_an_empty_postgresql_database_creates_no_schema(pg_url: str, run_cli,
                                                                  tmp_path: Path) -> None:
    import psycopg2

    def tables() -> list[str]:
        with psycopg2.connect(pg_url, connect_timeout=3) as con, con.cursor() as cur:
            cur.execute("SELECT tablename FROM pg_tables WHERE schemaname = 'public'")
            return [r[0] for r in cur.fetchall()]

    if tables():
        pytest.skip("no scratch database here (the role may not create one)")
    for read in READS:
        rc, out, err = run_cli(read[0], "--storage", pg_url, *read[1:])
        _one_line_error(rc, err, "no Optuna storage in")
        assert tables() == [], read  # was: Optuna's whole schema, from a read
    rc, out, err = run_cli("run", "--storage", pg_url, "--results", str(tmp_path / "r"), *SMALL)
    assert rc == 0 and "linkadapt: creating new storage postgresql://" in err, err
    assert "studies" in tables()


@pytest.mark.parametrize("kind", ["sqlite", "journal"])
def test_a_refused_study_writes_nothing_into_a_fresh_results_folder(run_cli, tmp_path: Path,
                                                                    kind: str) -> None:
    storage = f"sqlite:///{tmp_path / 's.db'}" if kind == "sqlite" else str(tmp_path / "s.log")
    rc, _, err = run_cli("run", "--storage", storage, "--study", "s", "--results",
                         str(tmp_path / "ra"), *SMALL)
    assert rc == 0, err
    rc, _, err = run_cli("run", "--storage", storage, "--study", "s", "--results",
                         str(tmp_path / "rb"), *SMALL, "--set", "episode_slots=60")
    _one_line_error(rc, err, "exists with a different scenario (episode_slots: 50 -> 60)")
    assert not (tmp_path / "rb").exists()  # no .owner.json, no folder


@pytest.mark.parametrize("storage", ["sqlite://b.db", "sqlite:///:memory:", "notaurl"])
def test_a_malformed_storage_url_creates_nothing(run_cli, tmp_path: Path, storage: str) -> None:
    rc, _, err = run_cli("run", "--storage", storage, *SMALL)
    _one_line_error(rc, err, "")
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no ./results/, no b.db


@pytest.mark.parametrize(("args", "said"), [
    (["--scenario", "rayleigh"], "unknown scenario 'rayleigh' (choose from block, ar1-100, "
     "ar1-500, block-5, half-busy, strong-inr)"),
    (["--scenario", "blok"], "; did you mean 'block'?"),
    (["--scenario", "strong_inr"], "; did you mean 'strong-inr'?"),
    (["--set", "n_interferer=1"], "unknown scenario key 'n_interferer'; did you mean "
     "'n_interferers'?"),
    (["--set", "nokey=1"], "unknown scenario key 'nokey' (`linkadapt scenario` lists every"),
    (["--algo", "ddgp"], "; did you mean 'ddpg'?"),
    (["--algo", "sac", "--hyperparams", "learnin_rate=1"], "did you mean 'learning_rate'?"),
])
def test_a_mistyped_name_is_offered_the_closest_by_edit_distance(run_cli, tmp_path: Path,
                                                                 args: list[str], said: str):
    rc, _, err = run_cli("run", "--algo", "fbl-la", "--storage", str(tmp_path / "s.log"),
                         "--results", str(tmp_path / "r"), *args)
    _one_line_error(rc, err, said)
    assert len(err.strip()) <= 200, err  # a line a terminal shows whole (was 591 characters)
    if "rayleigh" in args:
        assert "did you mean" not in err  # was: 'strong-inr', which shares letters, not sense
    assert sorted(p.name for p in tmp_path.iterdir()) == []

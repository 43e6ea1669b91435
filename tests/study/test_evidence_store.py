"""The compact evidence store end to end, on real tiny studies (a conditioned SAC and a
per-trial A2C, torch, real SQLite): actor files written and recorded, study tables, the full
models packed and unpacked with their hashes checked, and trial folders rebuilt by replay
from actors, seeds and tables alone, byte for byte."""

from __future__ import annotations

import json
import shutil
import tarfile
from pathlib import Path

import optuna
import pandas as pd
import pytest

from linkadapt.study.storage import open_storage, shared_hashes, study_attr

REBUILT = ("episodes.csv", "bursts.csv", "metrics.json", "train_curve.csv", ".complete")
PACKED = ("model.zip", "monitor.csv", "progress.csv")


def _run(db: str, res: Path, name: str, *extra: str) -> list[str]:
    return ["run", "--formulation", "aligned", "--space", "aligned", "--storage", db,
            "--study", name, "--results", str(res), "--train-episodes", "1",
            "--test-episodes", "6", "--set", "episode_slots=60", "--no-progress", *extra]


@pytest.fixture(scope="module")
def studies(tmp_path_factory, request):
    """A conditioned SAC study (3 trials) and a per-trial A2C one (2 trials), trained once."""
    from conftest import run_cli_in

    tmp = tmp_path_factory.mktemp("store")
    db, res = f"sqlite:///{tmp / 's.db'}", tmp / "res"
    for args in (_run(db, res, "cond", "--algo", "sac", "--agent", "conditioned",
                      "--shared-episodes", "3", "--trials", "3"),
                 _run(db, res, "a2c", "--algo", "a2c", "--trials", "2")):
        rc, out, err = run_cli_in(tmp, *args)
        assert rc == 0, err
    return db, res


def _study(db: str, name: str) -> optuna.Study:
    return optuna.load_study(study_name=name, storage=open_storage(db))


def _compact(res: Path, keep: Path) -> None:
    """Take out of ``res`` what git would not keep (copied under ``keep``)."""
    shutil.copytree(res, keep)
    for p in [*res.glob("*/trial-*/*"), *res.glob("*/shared-agent/*")]:  # dotfiles too
        if p.name in REBUILT + PACKED and not (p.parent.name == "shared-agent"
                                               and p.name == ".complete"):
            p.unlink()


def test_actors_tables_pack_unpack_replay(studies, run_cli, tmp_path):
    db, src = studies
    res = tmp_path / "res"
    shutil.copytree(src, res)
    db2 = f"sqlite:///{tmp_path / 's.db'}"
    shutil.copyfile(src.parent / "s.db", tmp_path / "s.db")
    sel = ("--storage", db2, "--results", str(res))
    rc, out, err = run_cli("evidence", "actors", *sel)
    assert rc == 0 and "3 actor file(s) written" in out, err  # 1 shared agent + 2 trials
    rc, out, _ = run_cli("evidence", "actors", *sel)
    assert rc == 0 and "0 actor file(s) written" in out and "3 kept" in out
    assert "actor.pt" in shared_hashes(_study(db2, "cond"))
    assert set(study_attr(_study(db2, "a2c"), "trial_actors")) == {"0", "1"}
    rc, out, err = run_cli("evidence", "tables", *sel)
    assert rc == 0 and "6 study table(s) written" in out, err
    rc, out, err = run_cli("evidence", "pack", *sel, "--out", str(tmp_path / "m.tar.xz"))
    assert rc == 0, err
    sha = (tmp_path / "m.tar.xz.sha256").read_text().split()[0]
    assert out.startswith(sha)
    _compact(res, tmp_path / "orig")
    assert not list(res.glob("*/*/model.zip")) and not list(res.glob("*/*/episodes.csv"))
    # the shared agent is read from its actor, its curve from the curves table
    from linkadapt.study.agents import find_shared_agent

    agent = find_shared_agent(res / "cond", optuna.load_study(study_name="cond",
                                                              storage=open_storage(db2)))
    curve = pd.read_csv(tmp_path / "orig" / "cond" / "shared-agent" / "train_curve.csv")
    assert agent.actor_sha256 and agent.curve() == curve["mean_reward"].tolist()
    # the compact tree replays: every file back, byte for byte, from actors, seeds and tables
    rc, out, err = run_cli("evidence", "replay", *sel)
    assert rc == 0 and "5 trial(s) replayed: 20 file(s) placed" in out, err
    for p in (tmp_path / "orig").glob("*/trial-*/*"):
        if p.name in REBUILT:
            assert (res / p.relative_to(tmp_path / "orig")).read_bytes() == p.read_bytes(), p
    # a trial evaluates from its actor as from its model
    m = json.loads((res / "cond" / "trial-1" / "metrics.json").read_text())
    rc, out, err = run_cli("evaluate", "--model", str(res / "cond" / "trial-1"), "--storage",
                           db2, "--episodes", "6", "--steps", "60", "--json")
    assert rc == 0 and json.loads(out)["energy_fraction"] == m["energy_fraction"], err
    rc, out, err = run_cli("evidence", "unpack", str(tmp_path / "m.tar.xz"), *sel[2:],
                           "--storage", db2)
    assert rc == 0 and "10 file(s) placed" in out and "7 checked against the storage" in out, err
    for p in (tmp_path / "orig").glob("*/*/*"):
        if p.name in PACKED or p.parent.name == "shared-agent" and p.name != ".complete":
            assert (res / p.relative_to(tmp_path / "orig")).read_bytes() == p.read_bytes(), p
    rc, out, _ = run_cli("evidence", "unpack", str(tmp_path / "m.tar.xz"), *sel[2:])
    assert rc == 0 and "0 file(s) placed" in out and "10 there already" in out
    # the dry run: the actors and tables stay, the models and CSVs leave; nothing changes
    before = sorted(p for p in res.rglob("*"))
    rc, out, err = run_cli("evidence", "size", "--results", str(res))
    assert rc == 0, err
    kept, _, gone = out.partition("leaving git:")
    assert "actor.pt (shared agent)" in kept and "episodes.csv.xz" in kept
    assert "model.zip (shared agent)" in gone and "episodes.csv (trials)" in gone
    assert "not complete" not in out and sorted(p for p in res.rglob("*")) == before


def test_a_changed_actor_or_archive_is_refused_in_one_line(studies, run_cli, tmp_path):
    db, src = studies
    res = tmp_path / "res"
    shutil.copytree(src, res)
    shutil.copyfile(src.parent / "s.db", tmp_path / "s.db")
    db2 = f"sqlite:///{tmp_path / 's.db'}"
    sel = ("--storage", db2, "--results", str(res))
    assert run_cli("evidence", "actors", *sel)[0] == 0
    assert run_cli("evidence", "pack", *sel, "--out", str(tmp_path / "m.tar.xz"))[0] == 0
    for p in res.glob("*/*/model.zip"):
        p.unlink()
    actor = res / "a2c" / "trial-0" / "actor.pt"
    good = actor.read_bytes()
    actor.write_bytes(good[:-40] + bytes(40))
    rc, out, err = run_cli("evaluate", "--model", str(actor.parent), "--storage", db2,
                           "--episodes", "2", "--steps", "60")
    assert rc == 2 and "SHA-256 is not the one the study stored" in err, err
    assert "Traceback" not in err
    rc, out, err = run_cli("evidence", "replay", *sel, "--study", "a2c")
    assert rc == 2 and "refusing" in err and "Traceback" not in err, err
    actor.write_bytes(good)
    # an archive whose model is not the one the storage recorded (a consistent manifest)
    bad = tmp_path / "bad.tar.xz"
    with tarfile.open(tmp_path / "m.tar.xz", "r:xz") as tin, tarfile.open(bad, "w:xz") as tout:
        manifest = json.loads(tin.extractfile("MANIFEST.json").read())
        name = "a2c/trial-0/model.zip"
        from linkadapt.study.artifacts import sha256_bytes
        from linkadapt.study.evidence._store_pack import _add

        manifest["files"][name] = sha256_bytes(b"not a model")
        _add(tout, "MANIFEST.json", json.dumps(manifest).encode())
        for m in tin.getmembers()[1:]:
            data = b"not a model" if m.name == name else tin.extractfile(m).read()
            _add(tout, m.name, data)
    rc, out, err = run_cli("evidence", "unpack", str(bad), "--results", str(res))
    assert rc == 2 and "give --sha256" in err, err
    rc, out, err = run_cli("evidence", "unpack", str(bad), "--results", str(res), "--storage",
                           db2, "--sha256", sha256_bytes(bad.read_bytes()))
    assert rc == 2 and "not the file its study stored" in err, err
    assert not (res / name).exists()  # nothing was placed
    rc, out, err = run_cli("evidence", "unpack", str(tmp_path / "m.tar.xz"), "--results",
                           str(res), "--sha256", "0" * 64)
    assert rc == 2 and "its SHA-256 is not" in err, err
    rc, out, err = run_cli("evidence", "replay", *sel, "--study", "nothing-*")
    assert rc == 2 and "matches no study" in err, err

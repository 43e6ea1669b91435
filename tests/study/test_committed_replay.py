"""A committed trial of results/scenarios, reduced to what the compact store keeps (its
trial.json and agent pointer, the shared agent's agent.json and actor file, the study tables,
QL's model.npz) and rebuilt by ``linkadapt evidence replay``: every file comes back byte for
byte. metrics.json's timings (train_seconds, train_ms_per_step, test_seconds, write_seconds)
are the stored ones, not measured again; every other number is recomputed by the replay."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
COMMITTED = ROOT / "results" / "scenarios"
REBUILT = ("episodes.csv", "bursts.csv", "metrics.json", "train_curve.csv", ".complete")
#: What git keeps of a seed study in the compact store.
KEPT = {".owner.json", "agent.json", "trial.json", "model.npz", "actor.pt", "actor.msgpack",
        "episodes.csv.xz", "bursts.csv.xz", "curves.csv.xz"}


def _compact(folder: Path) -> None:
    for p in list(folder.rglob("*")):
        if p.is_file() and p.name not in KEPT and not (p.parent.name == "shared-agent"
                                                       and p.name == ".complete"):
            p.unlink()


@pytest.mark.parametrize("study, trial", [("ddpg-sbx-cond-block-s0", 4),
                                          ("ql-trial-block-s0", 0)])
def test_a_committed_trial_replays_byte_for_byte(study, trial, run_cli, tmp_path):
    if not (COMMITTED / study).is_dir():
        pytest.skip(f"{COMMITTED / study} is not in this checkout")
    if study.startswith("ddpg-sbx"):
        pytest.importorskip("sbx", reason="SBX is not installed (the jax extra)")
    shutil.copyfile(COMMITTED / "scenarios.db", tmp_path / "scenarios.db")
    res = tmp_path / "scenarios"
    shutil.copytree(COMMITTED / study, res / study)
    sel = ("--storage", f"sqlite:///{tmp_path / 'scenarios.db'}", "--results", str(res),
           "--study", study)
    for cmd in ("actors", "tables"):
        rc, out, err = run_cli("evidence", cmd, *sel)
        assert rc == 0, err
    _compact(res / study)
    folder = res / study / f"trial-{trial}"
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        {"trial.json", "agent.json", "model.npz"} & {p.name for p in
                                                    (COMMITTED / study / folder.name).iterdir()})
    rc, out, err = run_cli("evidence", "replay", *sel, "--trial", str(trial))
    assert rc == 0 and "1 trial(s) replayed: 4 file(s) placed" in out, err
    original = COMMITTED / study / folder.name
    for name in REBUILT:
        assert (folder / name).read_bytes() == (original / name).read_bytes(), name

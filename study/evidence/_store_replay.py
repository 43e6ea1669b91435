"""``linkadapt evidence replay``: a trial folder rewritten from its actor and its seeds.

Each COMPLETE trial of the selected studies is tested again as its worker tested it: its
policy (the shared agent at the trial's ω1, from ``model.zip`` or its actor file; or the
trial's own model), checked against the hashes its study stored, runs on the study's test
seeds (``episode_seeds(study seed, test episodes, TEST_STREAM)``) through the same simulator,
diagnostics and writer. The folder's ``episodes.csv``, ``bursts.csv``, ``metrics.json``,
``train_curve.csv`` and ``.complete`` marker come back, and each file is placed only when its
SHA-256 is the one the trial stored: the folder then holds its trial's own files, byte for byte.

Timings are not measured again: ``metrics.json``'s ``train_seconds``, ``train_ms_per_step``
and ``test_seconds`` are the trial's stored ones, and its ``write_seconds`` is 0.0, as every
trial writes it (it is measured after the file is written). The training curve cannot be
replayed (it would need the training): it comes from the study's curves table, or from the
shared agent's ``train_curve.csv``.
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from linkadapt.analysis import trial_file
from linkadapt.study.artifacts import seal_complete, sha256_bytes, write_artifacts
from linkadapt.study.core import LinkadaptError
from linkadapt.study.storage import LinkadaptStudy, trial_attrs

from ._store import (
    Progress,
    check_trial_json,
    complete_trials,
    store_studies,
    trial_folder,
    trial_hashes,
)

#: The files a replay writes back (trial.json and agent.json are kept, never rewritten).
REPLAYED = ("episodes.csv", "bursts.csv", "metrics.json", "train_curve.csv")
#: metrics.json's fields that are timings: the stored values are written back, not new ones.
TIMINGS = ("train_seconds", "train_ms_per_step", "test_seconds", "write_seconds")


@dataclass
class ReplayDone:
    """Trials replayed, files placed (equal to the stored ones), and files that differ or
    cannot be rebuilt, as ``study/trial-N/file: why`` lines."""

    trials: int = 0
    placed: int = 0
    problems: list[str] = field(default_factory=list)


def _policy(folder: Path, meta: dict[str, Any], storage: str) -> tuple[Any, Any]:
    """The trial's policy, checked against its study's hashes, and its algorithm."""
    from linkadapt.study.agents import get_algo, trial_policy

    policy, _, _ = trial_policy(folder, meta, None, storage)
    return policy, get_algo(str(meta["algo"]))


def _outcome(ls: LinkadaptStudy, t: Any, meta: dict[str, Any], policy: Any, spec: Any) -> Any:
    """The trial's outcome as its worker built it, from a new test run and its stored
    timings and validation runs."""
    from linkadapt.envs import TEST_STREAM, ScenarioConfig, SimResult, episode_seeds, simulate
    from linkadapt.study.run import TrialOutcome, TrialSpec
    from linkadapt.study.run._pruning import VALIDATION_ATTR
    from linkadapt.study.run._trial import trial_diagnostics

    scenario = ScenarioConfig.from_dict(meta["scenario"])
    seeds = tuple(episode_seeds(int(ls.meta["seed"]), int(ls.meta["preset"]["test_episodes"]),
                                TEST_STREAM))
    res = simulate(policy, scenario, seeds=list(seeds), record=True)
    spec_ = TrialSpec(spec, scenario, 0, seeds, int(meta.get("train_seed", 0)))
    diag = trial_diagnostics(spec_, res)
    a = trial_attrs(t)
    return TrialOutcome(SimResult(res.summary, res.episodes, res.bursts), [],
                        int(a.get("train_steps", 0)), float(a.get("train_seconds", 0.0)),
                        float(a.get("test_seconds", 0.0)), diagnostics=diag,
                        validation=list(a.get(VALIDATION_ATTR) or []))


def _curve(folder: Path, meta: dict[str, Any]) -> bytes | None:
    """The trial's train_curve.csv: its rows in the study's curves table, else (a trial of
    a conditioned study) its shared agent's curve file."""
    data = trial_file(folder, "train_curve.csv")
    shared = folder.parent / "shared-agent" / "train_curve.csv"
    if data is None and (folder / "agent.json").is_file() and shared.is_file():
        data = shared.read_bytes()
    return data


def replay_trial(ls: LinkadaptStudy, t: Any, results: str, storage: str) -> tuple[int, list]:
    """Replay trial ``t`` of study ``ls`` into its folder; (files placed, problem lines)."""
    folder = trial_folder(results, ls.name, t.number)
    meta = check_trial_json(folder, ls.name, t.number)
    policy, spec = _policy(folder, meta, storage)
    out = _outcome(ls, t, meta, policy, spec)
    want = trial_hashes(t)
    where = f"{ls.name}/{folder.name}"
    placed, problems = 0, []
    with tempfile.TemporaryDirectory(dir=folder.parent, prefix=".replay-") as tmp:
        write_artifacts(Path(tmp), out.result, [], out.attrs(), meta)
        for name in REPLAYED:
            path = Path(tmp) / name
            if name == "train_curve.csv" and meta.get("kind") != "reference":
                curve = _curve(folder, meta)
                if curve is None:
                    problems.append(f"{where}/{name}: no curves table, no shared curve")
                    continue
                path.write_bytes(curve)
            if not path.is_file() or name not in want:
                continue
            if sha256_bytes(path.read_bytes()) != want[name]:
                problems.append(f"{where}/{name}: differs from the stored file (not placed)")
                continue
            shutil.copyfile(path, folder / name)
            placed += 1
    seal_complete(folder)  # the storage holds it as COMPLETE
    return placed, problems


def replay_trials(storage: str, results: str, plan: str | None = None,
                  patterns: tuple[str, ...] = (), progress: Progress = None,
                  numbers: tuple[int, ...] = ()) -> ReplayDone:
    """Replay every COMPLETE trial of the selected studies (those numbered ``numbers``, when
    given) into its folder under ``results``."""
    done = ReplayDone()
    jobs = [(ls, t) for ls in store_studies(storage, results, plan, patterns)
            for t in complete_trials(ls) if not numbers or t.number in numbers]
    if not jobs:
        raise LinkadaptError("no complete trial to replay in the selected studies")
    for i, (ls, t) in enumerate(jobs):
        if progress is not None:
            progress(i, len(jobs), f"{ls.name}: replaying trial {t.number}")
        placed, problems = replay_trial(ls, t, results, storage)
        done.trials += 1
        done.placed += placed
        done.problems += problems
    return done

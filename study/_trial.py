"""One trial of Algorithm 1: train from scratch, test on unseen seeds, write the artifacts.

Artifacts are written into a hidden temporary folder ``.trial-N.partial-PID-XXXXXXXX@HOST``
next to their final place; every file in it is fsynced, then the folder is renamed into place
with ``os.replace`` (atomic on one filesystem) and the parent directory is fsynced. A worker
killed at any point therefore never leaves a half-written folder that looks finished: either
``trial-N/`` holds every artifact, or it does not exist (the partial folder is removed by the
next run on the same host, see :func:`parse_partial`).
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from envs import ScenarioConfig, SimResult, make_reference, policy_diagnostics, simulate

from ._adapters import MODEL_FILES, TrialError  # noqa: F401  (MODEL_FILES re-exported)
from ._algos import AlgoSpec
from ._storage import host_name


@dataclass(frozen=True)
class TrialSpec:
    """Everything one trial needs; picklable, so it can go to a worker process."""

    algo: AlgoSpec
    scenario: ScenarioConfig  # with this trial's ω1
    train_episodes: int
    test_seeds: tuple[int, ...]
    train_seed: int
    hyperparameters: dict[str, Any] = field(default_factory=dict)
    params: dict[str, float] = field(default_factory=dict)  # reference sweep parameter
    tensorboard: str | None = None  # SB3's tensorboard_log folder (run name: trial-N)
    shared: Any = None  # the study's SharedAgent under --agent conditioned: evaluated, not trained


@dataclass
class TrialOutcome:
    result: SimResult
    curve: list[float]
    train_steps: int
    train_seconds: float
    test_seconds: float
    write_seconds: float = 0.0
    diagnostics: dict[str, Any] = field(default_factory=dict)
    sha256: dict[str, str] = field(default_factory=dict)  # artifact file → its SHA-256

    def user_attrs(self) -> dict[str, Any]:
        s = self.result.summary
        attrs = {k: v for k, v in s.items() if k not in ("seed", "episodes", "steps")}
        attrs.update(self.diagnostics)
        attrs.update(
            test_episodes=s["episodes"],
            test_slots_per_episode=s["steps"],
            train_steps=self.train_steps,
            train_seconds=self.train_seconds,
            train_ms_per_step=1e3 * self.train_seconds / self.train_steps
            if self.train_steps else None,
            test_seconds=self.test_seconds,
            write_seconds=self.write_seconds,
        )
        return attrs


def _train(
    spec: TrialSpec, tmp: Path, progress: Callable[[int], None] | None = None
) -> tuple[Any, list[float], int, float]:
    """Train the agent through its kind's adapter; save its model into ``tmp``; return
    (policy, curve, steps, seconds). ``progress(steps_done)`` is called as training goes."""
    cfg = spec.scenario
    if spec.shared is not None:  # evaluate the study's conditioned agent at this trial's ω1
        from ._shared import AGENT_FILE

        (tmp / AGENT_FILE).write_text(json.dumps(spec.shared.pointer(cfg.w1), indent=1))
        return spec.shared.policy(cfg.w1), spec.shared.curve(), 0, 0.0
    hp = dict(spec.hyperparameters)
    if spec.tensorboard and spec.algo.kind == "sb3":
        hp["tensorboard_log"] = spec.tensorboard
    t = spec.algo.adapter.train(spec.algo.name, cfg, spec.train_episodes * cfg.episode_slots,
                                spec.train_seed, hp, spec.params, tmp, progress)
    return t.policy, t.curve, t.steps, t.seconds


PARTIAL_GLOB = ".trial-*.partial-*"
#: Written into ``trial-N/`` once the storage holds the trial as COMPLETE. The folder is
#: renamed into place before the ~20 storage writes that finish a trial, so a worker dying in
#: between leaves a full-looking folder of a trial that never completed: without the marker,
#: ``evaluate --model`` refuses it, and the next run sets it aside (``.trial-N.failed-…``).
COMPLETE_MARKER = ".complete"
FAILED_GLOB = ".trial-*.failed-*"


def seal_complete(folder: Path) -> None:
    """Mark ``folder`` as the artifacts of a COMPLETE trial (idempotent)."""
    if folder.is_dir() and not (folder / COMPLETE_MARKER).exists():
        (folder / COMPLETE_MARKER).write_text("complete\n")
        _fsync_path(folder)


def set_aside(folder: Path) -> Path | None:
    """Rename the folder of a trial that did not complete out of the way (kept for a look)."""
    if not folder.is_dir():
        return None
    dest = folder.parent / f".{folder.name}.failed-{uuid.uuid4().hex[:8]}"
    os.replace(folder, dest)
    _fsync_path(folder.parent)
    return dest


def partial_name(final_name: str) -> str:
    """Hidden name of the temporary folder of ``final_name``, tagged with this PID and host."""
    return f".{final_name}.partial-{os.getpid()}-{uuid.uuid4().hex[:8]}@{host_name()}"


def parse_partial(name: str) -> tuple[str | None, int | None]:
    """(host, pid) of a partial folder name; host is None for names without one (old runs)."""
    tail = name.partition(".partial-")[2]
    tail, _, host = tail.partition("@")
    pid = tail.split("-")[0]
    return (host or None), (int(pid) if pid.isdigit() else None)


def _fsync_path(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_tree(folder: Path) -> None:
    """Flush every file of ``folder`` (and the folder itself) to stable storage."""
    for p in folder.rglob("*"):
        if p.is_file():
            _fsync_path(p)
    _fsync_path(folder)


def run_trial(spec: TrialSpec, artifact_dir: Path, meta: dict[str, Any]) -> TrialOutcome:
    """Run one trial and place its artifacts atomically in ``artifact_dir``."""
    artifact_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = artifact_dir.parent / partial_name(artifact_dir.name)
    tmp.mkdir()
    reporter = None
    if spec.algo.kind != "reference" and spec.shared is None:
        from ._progress import StepReporter

        reporter = StepReporter(artifact_dir.parent, int(meta.get("number", -1)),
                                spec.train_episodes * spec.scenario.episode_slots)
    try:
        policy, curve, steps, train_s = _train(spec, tmp,
                                               reporter.update if reporter else None)
        t0 = time.perf_counter()
        res = simulate(policy, spec.scenario, seeds=list(spec.test_seeds), record=True)
        test_s = time.perf_counter() - t0
        if not np.isfinite(res.summary["energy_fraction"]):
            raise TrialError("test phase produced non-finite energy")
        diag = trial_diagnostics(spec, res)
        res = SimResult(res.summary, res.episodes, res.bursts)  # drop the slot arrays
        out = TrialOutcome(res, curve, steps, train_s, test_s, diagnostics=diag)
        t1 = time.perf_counter()
        write_artifacts(tmp, out, meta)
        out.sha256 = artifact_hashes(tmp)
        _fsync_tree(tmp)  # data on disk before the rename makes it visible
        if artifact_dir.exists():  # left by an attempt killed between rename and tell
            _check_owner(artifact_dir, meta)
            shutil.rmtree(artifact_dir)
        os.replace(tmp, artifact_dir)
        _fsync_path(artifact_dir.parent)  # the rename itself survives a power cut
        out.write_seconds = time.perf_counter() - t1
        return out
    finally:
        if reporter is not None:
            reporter.close()
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


@functools.lru_cache(maxsize=8)
def _genie_energy(scenario_json: str, seeds: tuple[int, ...]) -> float:
    cfg = ScenarioConfig.from_dict(json.loads(scenario_json))
    return simulate(make_reference("genie", cfg), cfg, seeds=list(seeds)).summary[
        "energy_fraction"]


def genie_energy(cfg: ScenarioConfig, seeds: tuple[int, ...]) -> float:
    """The genie's energy fraction on ``seeds``: computed once per worker and scenario.

    Every trial of a study shares its test seeds and physics; only ω1 (and the reward, which
    the energy does not depend on) differs between them, so it is left out of the key.
    """
    return _genie_energy(cfg.replace(w1=0.5).to_json(), tuple(seeds))


def trial_diagnostics(spec: TrialSpec, res: SimResult) -> dict[str, Any]:
    """Action-dependence and fake-learning flags of a recorded test run (envs._diagnostics).

    The genie runs on the same seeds (a quarter of a second for 1000 × 500 slots), so the
    outage-farming flag compares with the limit of this very channel.
    """
    genie = None if spec.algo.name == "genie" else genie_energy(spec.scenario,
                                                                   spec.test_seeds)
    sl = res.slots
    return policy_diagnostics(sl.obs, sl.zeta, sl.blocklength, res.summary, genie)


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def artifact_hashes(folder: Path) -> dict[str, str]:
    """SHA-256 of every artifact file of a trial folder (stored with the trial: a model file
    is code to SB3's loader, so one that differs from its trial's is refused)."""
    return {p.name: sha256_file(p) for p in sorted(folder.iterdir())
            if p.is_file() and p.name != COMPLETE_MARKER}


def _check_owner(folder: Path, meta: dict[str, Any]) -> None:
    """Refuse to replace a trial folder that another study (or nobody) wrote."""
    try:
        old = json.loads((folder / "trial.json").read_text())
    except (OSError, ValueError):
        old = {}
    if old.get("study") != meta.get("study") or old.get("number") != meta.get("number"):
        raise TrialError(
            f"refusing to replace {folder}: it holds trial {old.get('number')} of study "
            f"{old.get('study')!r}, not trial {meta.get('number')} of {meta.get('study')!r}"
        )


def write_artifacts(folder: Path, out: TrialOutcome, meta: dict[str, Any]) -> None:
    """Per-episode metrics, burst histogram, training curve, metrics and trial metadata."""
    pd.DataFrame(out.result.episodes).to_csv(folder / "episodes.csv", index=False)
    hist = out.result.bursts
    lengths = np.nonzero(hist)[0]
    pd.DataFrame({"length": lengths, "count": hist[lengths]}).to_csv(
        folder / "bursts.csv", index=False
    )
    if meta.get("kind") != "reference":
        write_curve(folder, out.curve)
    metrics = out.user_attrs()
    with open(folder / "metrics.json", "w") as f:
        json.dump(metrics, f, indent=1, default=float)
    with open(folder / "trial.json", "w") as f:
        json.dump(meta, f, indent=1, default=str)


def write_curve(folder: Path, curve: list[float]) -> None:
    """``train_curve.csv``: mean reward per training episode."""
    pd.DataFrame({"episode": np.arange(1, len(curve) + 1), "mean_reward": curve}).to_csv(
        folder / "train_curve.csv", index=False)

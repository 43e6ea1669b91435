"""One trial of Algorithm 1 as a pipeline, each step in its own room: the agent trains
(``agents``: its adapter, or the study's conditioned agent at this trial's ω1), the batched
simulator tests it on unseen seeds (``envs``), the artifacts are written into a partial folder
and placed atomically (``artifacts.write_artifacts``, ``artifacts.place``). The worker then
records the result (``storage.record_result``) and seals the folder (``artifacts.seal``)."""

from __future__ import annotations

import functools
import json
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from linkadapt.envs import ScenarioConfig, SimResult, make_reference, policy_diagnostics, simulate
from linkadapt.study.agents import AlgoSpec, Trained
from linkadapt.study.artifacts import artifact_hashes, partial_name, place, write_artifacts
from linkadapt.study.core import PrunedTraining, TrialError

from ._pruning import VALIDATION_ATTR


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
    tensorboard: str | None = None  # the trial's TensorBoard run: TENSORBOARD/STUDY/trial-N
    shared: Any = None  # the study's SharedAgent under --agent conditioned: evaluated, not trained
    device: str = "cpu"  # torch device SB3 trains on (the test phase runs on the CPU)
    validation: tuple[int, tuple[int, ...]] | None = None  # (every, seeds): --eval-freq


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
    #: --eval-freq's validation runs, [timesteps, f1, energy, feasible fraction] each
    validation: list[list[float]] = field(default_factory=list)

    def attrs(self) -> dict[str, Any]:
        """What the trial stores of itself (``storage.record_result``), metrics.json too."""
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
        if self.validation:  # what --pruner compares later trials with
            attrs[VALIDATION_ATTR] = self.validation
        return attrs


def _train(
    spec: TrialSpec, tmp: Path, progress: Callable[[int], None] | None = None,
    prune: Callable[[int, list[float]], bool] | None = None,
) -> Trained:
    """Train the agent through its kind's adapter; save its model into ``tmp``; return what
    it gives (``Trained``). ``progress(steps_done)`` is called as training goes;
    ``prune`` is asked at each validation run (``--pruner``)."""
    cfg = spec.scenario
    if spec.shared is not None:  # evaluate the study's conditioned agent at this trial's ω1
        from linkadapt.study.agents import AGENT_FILE

        (tmp / AGENT_FILE).write_text(json.dumps(spec.shared.pointer(cfg.w1), indent=1))
        return Trained(spec.shared.policy(cfg.w1), spec.shared.curve(), 0, 0.0)
    hp = dict(spec.hyperparameters)
    if spec.tensorboard and spec.algo.kind == "sb3":
        hp["tensorboard_log"] = spec.tensorboard
    if spec.device != "cpu" and spec.algo.kind == "sb3":  # not a hyperparameter: not stored
        hp["device"] = spec.device
    val = (spec.validation[0], list(spec.validation[1]), prune) if spec.validation else None
    return spec.algo.adapter.train(spec.algo.name, cfg, spec.train_episodes * cfg.episode_slots,
                                   spec.train_seed, hp, spec.params, tmp, progress,
                                   validation=val)


def run_trial(spec: TrialSpec, artifact_dir: Path, meta: dict[str, Any],
              before_place: Callable[[], None] | None = None,
              prune: Callable[[int, list[float]], bool] | None = None) -> TrialOutcome:
    """Run one trial and place its artifacts atomically in ``artifact_dir``.

    ``before_place`` runs just before the folder is placed (the worker checks there that its
    study is still in the storage, so a deleted study's run never writes into a new one's).
    ``prune`` (``--pruner``) may stop training at a validation run: ``PrunedTraining`` is
    raised then, and nothing is placed.
    """
    artifact_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = artifact_dir.parent / partial_name(artifact_dir.name)
    tmp.mkdir()
    run = start_run(spec.tensorboard) if spec.algo.kind == "sb3" else None
    ended = "failed"
    reporter = None
    if spec.algo.kind != "reference" and spec.shared is None:
        from ._progress import StepReporter

        reporter = StepReporter(artifact_dir.parent, int(meta.get("number", -1)),
                                spec.train_episodes * spec.scenario.episode_slots)
    try:
        t = _train(spec, tmp, reporter.update if reporter else None, prune)
        policy, curve, steps, train_s = t.policy, t.curve, t.steps, t.seconds
        t0 = time.perf_counter()
        res = simulate(policy, spec.scenario, seeds=list(spec.test_seeds), record=True)
        test_s = time.perf_counter() - t0
        if not np.isfinite(res.summary["energy_fraction"]):
            raise TrialError("test phase produced non-finite energy")
        diag = trial_diagnostics(spec, res)
        res = SimResult(res.summary, res.episodes, res.bursts)  # drop the slot arrays
        out = TrialOutcome(res, curve, steps, train_s, test_s, diagnostics=diag,
                           validation=t.validation)
        t1 = time.perf_counter()
        write_artifacts(tmp, out.result, out.curve, out.attrs(), meta)
        out.sha256 = artifact_hashes(tmp)
        if before_place is not None:
            before_place()
        place(tmp, artifact_dir, meta)
        out.write_seconds = time.perf_counter() - t1
        ended = ""
        return out
    except PrunedTraining:
        ended = "pruned"
        raise
    finally:
        end_run(run, ended)
        if reporter is not None:
            reporter.close()
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def start_run(folder: str | None) -> Path | None:
    """The trial's TensorBoard run folder, emptied: what it holds is a dead attempt's under
    the same trial number (a study deleted and made again), never this trial's."""
    if folder is None:
        return None
    run = Path(folder)
    if run.exists():
        shutil.rmtree(run, ignore_errors=True)
    return run


def end_run(run: Path | None, ended: str) -> None:
    """Mark a TensorBoard run whose trial did not complete (``trial-N-pruned``, ``-failed``),
    so that TensorBoard tells them from the runs that count; one that logged nothing is
    removed."""
    if run is None or not run.is_dir():
        return
    if not any(run.iterdir()):
        run.rmdir()
    elif ended:
        marked = run.with_name(f"{run.name}-{ended}")
        shutil.rmtree(marked, ignore_errors=True)
        run.rename(marked)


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



"""``--agent conditioned``: one ω1-conditioned agent per study, built once, shared by trials.

The agent is trained once (``shared_episodes`` episodes, ω1 drawn per episode and observed,
envs.OmegaConditioned); each trial then only evaluates it at its own ω1 on the study's test
seeds. Safety across workers and hosts that share the results folder:

- **Built once.** The builder holds the study's lock, in the storage (``_lock``): one per
  study, whatever results folder or host a run uses. Others wait; the lock of a dead builder
  (same host) or one silent for ``grace_period`` s (any host) is taken over.
- **One results folder.** The agent lives in the results folder of the run that built it,
  recorded with its hashes (``AGENT_HOME_KEY``). A run of the study with another
  ``--results`` is refused while that agent is being built or once it is published: its trials
  would evaluate another agent.
- **Never half-written.** The model is written into a hidden partial folder; its SHA-256 goes
  to the study's attribute ``shared_agent``, only while the lock is still the builder's
  (checked in the same storage transaction: a builder stopped past the grace period, whose lock
  was taken over, stores nothing); the ``.complete`` marker is added; the folder is fsynced and
  renamed into place as ``shared-agent/`` — so it appears complete in one step. A trial loads
  the model only if the marker is there and the bytes it loads have the stored SHA-256.
- **Not retrained on resume.** A complete agent is found and reused.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import optuna

from linkadapt.envs import ConditionedPolicy, ScenarioConfig, check_w1_scale, train_seed
from linkadapt.study.artifacts import (
    COMPLETE_MARKER,
    fsync_path,
    fsync_tree,
    partial_name,
    set_aside,
    sha256_bytes,
    sha256_file,
)
from linkadapt.study.core import LinkadaptError, host_name
from linkadapt.study.storage import (
    AGENT_HOME_KEY,
    recorded_url,
    shared_hashes,
    study_system_attrs,
    trial_attrs,
)

from ._lock import Holder, Lease, same_folder
from ._registry import get_algo, hyperparameters

SHARED_DIR = "shared-agent"
#: The agent's description, in the shared folder and (as a pointer) in each trial's folder.
AGENT_FILE = "agent.json"
#: Spawn key of the shared agent's training seed; trial n uses (TRAIN_STREAM, n), n < 2**31.
_SHARED_KEY = 2**31


def shared_train_seed(study_seed: int, agent_seed: int = 0) -> int:
    return train_seed(study_seed, _SHARED_KEY, agent_seed)


@dataclass(frozen=True)
class SharedAgent:
    """A complete shared agent: where it is, its hash, its ω1 range and what it cost."""

    folder: Path
    algo: str
    model_sha256: str
    low: float
    high: float
    steps: int
    seconds: float
    scale: str = "linear"  # how it trained over ω1 and sees it (envs.W1_SCALES)
    #: The checked hash of its actor file when the agent is read from that file alone (its
    #: model.zip packed away: the compact evidence store); "" when model.zip is read.
    actor_sha256: str = ""

    @property
    def model_file(self) -> Path:
        from ._adapters import MODEL_FILES

        return self.folder / MODEL_FILES["sb3"]

    def pointer(self, w1: float) -> dict[str, Any]:
        """What a trial's ``agent.json`` says: which agent it evaluated, at which ω1."""
        return {"shared_agent": f"../{SHARED_DIR}", "model_sha256": self.model_sha256,
                "w1_range": [self.low, self.high], "w1_scale": self.scale, "w1": w1,
                "steps": self.steps}

    def policy(self, w1: float) -> ConditionedPolicy:
        """The agent's batched policy at ``w1`` (the model is loaded once per process)."""
        if self.actor_sha256:
            return ConditionedPolicy(self._actor(), w1, self.low, self.high, self.scale)
        model = load_agent_model(self.algo, str(self.model_file), self.model_sha256)
        return ConditionedPolicy(model, w1, self.low, self.high, self.scale)

    def _actor(self) -> Any:
        from ._actor import actor_file_name
        from ._actors import actor_policy

        d = json.loads((self.folder / AGENT_FILE).read_text())
        hp = dict(d["hyperparameters"])
        return actor_policy(self.folder / actor_file_name(hp), self.actor_sha256, self.algo,
                            hp, ScenarioConfig.from_dict(d["scenario"]),
                            (self.low, self.high, self.scale))

    def curve(self) -> list[float]:
        """Its training curve: its ``train_curve.csv``, else its rows in the study's curves
        table (the compact store), else none."""
        import pandas as pd

        from linkadapt.analysis import shared_file_bytes

        path = self.folder / "train_curve.csv"
        data = path.read_bytes() if path.is_file() else \
            shared_file_bytes(self.folder.parent, "train_curve.csv")
        if data is None:
            return []
        return pd.read_csv(io.BytesIO(data))["mean_reward"].tolist()


@lru_cache(maxsize=4)
def load_agent_model(algo: str, path: str, sha: str) -> Any:
    """Load a model file, after checking it is the one whose hash was stored. The bytes are
    read once: the ones hashed are the ones loaded."""
    from ._sb3 import SB3Policy, load_model

    data = Path(path).read_bytes()
    if sha256_bytes(data) != sha:
        raise LinkadaptError(f"refusing {path}: its SHA-256 is not the one the study stored")
    try:
        return SB3Policy(load_model(algo, io.BytesIO(data)))
    except LinkadaptError:  # a readable file this install cannot load (SBX missing)
        raise
    except Exception as e:  # any decoding failure of a damaged file
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise LinkadaptError(f"model file {path} is corrupt or truncated ({msg})") from None


def read_agent(folder: Path, stored: dict[str, str] | None, used: bool = False) -> SharedAgent:
    """The agent in ``folder``, checked against the hashes ``stored`` with its study.

    ``used``: complete trials of the study evaluated it (then a new agent cannot replace it,
    and the refusal says so instead of advising a rebuild).
    """
    try:
        d = json.loads((folder / AGENT_FILE).read_text())
        low, high = (float(x) for x in d["w1_range"])
        algo, steps, seconds = str(d["algo"]), int(d["steps"]), float(d["seconds"])
        scale = check_w1_scale(d.get("w1_scale", "linear"))  # agents from before scales: linear
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise LinkadaptError(f"{folder / AGENT_FILE} is unreadable or incomplete ({e})") from None
    agent = SharedAgent(folder, algo, "", low, high, steps, seconds, scale)
    sha = sha256_file(agent.model_file) if agent.model_file.is_file() else None
    actor = _stored_actor(folder, d, stored) if sha is None else ""
    if actor and stored:  # model.zip packed away: the agent is still named by its hash
        sha = stored.get(agent.model_file.name)
    if not stored or sha is None or stored.get(agent.model_file.name) != sha \
            or stored.get(AGENT_FILE) != sha256_file(folder / AGENT_FILE):
        fix = ("restore its files, or start a new --study (its complete trials evaluated this "
               "agent, so a new one cannot take its place)") if used else \
            "delete the folder and run the study again (no complete trial evaluated it)"
        raise LinkadaptError(
            f"refusing the shared agent in {folder}: its files are not the ones its study "
            f"stored (changed or half-written); {fix}")
    return SharedAgent(folder, algo, sha, low, high, steps, seconds, scale, actor)


def _stored_actor(folder: Path, d: dict[str, Any], stored: dict[str, str] | None) -> str:
    """The hash of the agent's actor file when the file is there with the hash ``stored``
    records for it, else ""."""
    from ._actor import actor_file_name

    name = actor_file_name(dict(d.get("hyperparameters") or {}))
    want = (stored or {}).get(name)
    path = folder / name
    return want if want and path.is_file() and sha256_file(path) == want else ""


def find_shared_agent(folder: Path, study: optuna.Study) -> SharedAgent | None:
    """The complete shared agent of ``study`` in ``folder`` (RESULTS/STUDY), or None.

    The agent appears in one step (renamed into place with its marker, after its hashes are
    in the study), so a folder without the marker is never one to use: None (not ready).
    """
    path = folder / SHARED_DIR
    if not (path / COMPLETE_MARKER).is_file():
        return None
    stored = shared_hashes(study)
    try:
        return read_agent(path, stored)
    except LinkadaptError:
        if not _evaluated_hashes(study):
            raise
        return read_agent(path, stored, used=True)


def _evaluated_hashes(study: optuna.Study) -> set[str]:
    """SHA-256 of the shared agents that complete trials of ``study`` evaluated."""
    from optuna.trial import TrialState

    trials = (study.get_trials(deepcopy=False,
                                                   states=(TrialState.COMPLETE,)))
    return {str(a["shared_agent_sha256"]) for a in map(trial_attrs, trials)
            if "shared_agent_sha256" in a}


def ensure_shared_agent(cfg: Any, study: optuna.Study,
                        progress: Callable[[int, int], None] | None = None,
                        on_wait: Callable[[str], None] | None = None) -> SharedAgent:
    """The study's shared agent: found, or trained here under the study's lock, or awaited.

    Refused (one line) when complete trials evaluated an agent that is no longer there (a new
    one would mix two agents in one study), and when the study's agent is built or published
    in another results folder.
    """
    folder = Path(cfg.results) / cfg.study_name
    folder.mkdir(parents=True, exist_ok=True)
    lease = Lease(study, folder, cfg.heartbeat_interval, cfg.grace_period)
    told = False
    while True:
        agent = find_shared_agent(folder, study)
        if agent is not None:
            return agent
        _check_home(cfg.study_name, study_system_attrs(study), folder)
        holder = lease.take()
        if holder is None:
            with lease.held():
                return _build_once(cfg, study, folder, progress, lease)
        _check_builder(cfg.study_name, holder, folder)
        if on_wait is not None and not told:
            on_wait(holder.tag)
            told = True
        time.sleep(1.0)


def _elsewhere(name: str, where: str, what: str, folder: Path) -> LinkadaptError:
    return LinkadaptError(
        f"study '{name}' {what} in {where}, not in {folder.absolute()}: a study keeps one "
        "results folder "
        f"(its trials would evaluate another agent); run it with --results {Path(where).parent}")


def _check_home(name: str, attrs: dict[str, Any], folder: Path) -> None:
    """Refuse a results folder other than the one the study's agent was published in."""
    home = attrs.get(AGENT_HOME_KEY)
    if isinstance(home, dict) and isinstance(home.get("folder"), str) \
            and not same_folder(home["folder"], folder):
        raise _elsewhere(name, home["folder"], f"has its shared agent (built by {home.get('by')})",
                         folder)


def _check_builder(name: str, holder: Holder, folder: Path) -> None:
    """Refuse to wait for an agent that is being built into another results folder."""
    if not same_folder(holder.folder, folder):
        raise _elsewhere(name, holder.folder, f"is building its shared agent ({holder.tag})",
                         folder)


def _build_once(cfg: Any, study: optuna.Study, folder: Path,
                progress: Callable[[int, int], None] | None, lease: Lease) -> SharedAgent:
    """Under the lock: the agent built while we waited for it, or a new one."""
    agent = find_shared_agent(folder, study)
    if agent is not None:
        return agent
    if _evaluated_hashes(study):
        raise LinkadaptError(
            f"complete trials of study '{cfg.study_name}' evaluated a shared agent "
            f"that is missing or changed in {folder / SHARED_DIR}; restore it, or "
            "start a new --study (a second agent would mix two in one study)")
    return _build(cfg, study, folder, progress, lease)


def _build(cfg: Any, study: optuna.Study, folder: Path,
           progress: Callable[[int, int], None] | None, lease: Lease) -> SharedAgent:
    from linkadapt.study.artifacts import write_curve

    from ._adapters import MODEL_FILES

    spec = get_algo(cfg.algo)
    scenario = cfg.scenario
    steps = cfg.shared_train_episodes * scenario.episode_slots
    hp = {**hyperparameters(spec, cfg.space, None, cfg.hp_overrides()), **cfg.backend_hp()}
    train_hp = {**hp, "device": cfg.resolved_device()}  # the device is no hyperparameter
    low, high = spec.sweep.low, spec.sweep.high
    seed = shared_train_seed(cfg.seed, cfg.agent_seed)
    for p in folder.glob(f".{SHARED_DIR}.partial-*"):  # a dead builder's: we hold the lock
        shutil.rmtree(p, ignore_errors=True)
    final = folder / SHARED_DIR
    if final.exists():  # no marker (find_shared_agent said so): not a finished agent
        set_aside(final)
    tmp = folder / partial_name(SHARED_DIR)
    tmp.mkdir()
    try:
        report = (lambda n: progress(n, steps)) if progress is not None else None
        t = spec.adapter.train(spec.name, scenario, steps, seed, train_hp, {}, tmp, report,
                               condition=(low, high, cfg.w1_scale))
        if progress is not None:
            progress(t.steps, steps)
        write_curve(tmp, t.curve)
        (tmp / AGENT_FILE).write_text(json.dumps({
            "algo": spec.name, "study": cfg.study_name, "storage": recorded_url(cfg.storage),
            "w1_range": [low, high], "w1_scale": cfg.w1_scale, "steps": t.steps,
            "seconds": t.seconds,
            "train_seed": seed, "hyperparameters": hp, "scenario": scenario.to_dict(),
            "built_by": f"{host_name()}:{os.getpid()}", "built_at": time.time()},
            indent=1, default=str))
        hashes = {n: sha256_file(tmp / n) for n in (AGENT_FILE, MODEL_FILES["sb3"])}
        # Hashes first (fenced), then the marker, then one rename: the folder appears complete.
        store_hashes(lease, hashes)
        (tmp / COMPLETE_MARKER).write_text("complete\n")
        fsync_tree(tmp)
        publish(tmp, final, lease)
        return read_agent(final, hashes)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _lost() -> LinkadaptError:
    return LinkadaptError("lost the shared agent's lock while building it (stopped for longer "
                          "than --grace-period?): another process took it over and stored "
                          "nothing of this one; run again to use the study's agent")


def store_hashes(lease: Lease, hashes: dict[str, str]) -> None:
    """Store the agent's hashes in the study, only if its lock is still this process's."""
    if not lease.publish(hashes):
        raise _lost()


def publish(tmp: Path, final: Path, lease: Lease) -> None:
    """Rename the finished agent into place, durably, while the lock is still ours (a
    successor's agent is never replaced, and a stopped builder places no agent whose hashes
    its study no longer holds)."""
    if not lease.holds():
        raise _lost()
    try:
        os.replace(tmp, final)
    except OSError as e:  # a successor's agent already in place
        raise LinkadaptError(f"cannot place the shared agent at {final} ({e.strerror})") from None
    fsync_path(final.parent)



"""``--agent conditioned``: one ω1-conditioned agent per study, built once, shared by trials.

The agent is trained once (``shared_episodes`` episodes, ω1 drawn per episode and observed,
envs.OmegaConditioned); each trial then only evaluates it at its own ω1 on the study's test
seeds. Safety across workers and hosts that share the results folder:

- **Built once.** The builder holds ``RESULTS/STUDY/.shared-agent.lock``, created with
  ``O_EXCL`` and touched every few seconds. Others wait; a lock whose process is dead (same
  host) or untouched for ``grace_period`` s (any host) is taken over.
- **Never half-written.** The model is written into a hidden partial folder, fsynced and
  renamed into place as ``shared-agent/``; then its SHA-256 goes to the study's user
  attribute ``shared_agent``; then the ``.complete`` marker is written. A trial loads the model
  only if the marker is there and the file's SHA-256 is the stored one.
- **Not retrained on resume.** A complete agent is found and reused.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import optuna

from envs import TRAIN_STREAM, ConditionedPolicy

from ._algos import get_algo, hyperparameters
from ._errors import LinkadaptError
from ._reaper import _pid_alive
from ._schema import SHARED_AGENT_ATTR
from ._storage import host_name, recorded_url, with_retries
from ._trial import (
    COMPLETE_MARKER,
    _fsync_path,
    _fsync_tree,
    partial_name,
    seal_complete,
    set_aside,
    sha256_file,
)

SHARED_DIR = "shared-agent"
#: The agent's description, in the shared folder and (as a pointer) in each trial's folder.
AGENT_FILE = "agent.json"
_LOCK = ".shared-agent.lock"
#: Spawn key of the shared agent's training seed; trial n uses (TRAIN_STREAM, n), n < 2**31.
_SHARED_KEY = 2**31


def shared_train_seed(study_seed: int) -> int:
    return int(np.random.SeedSequence(study_seed, spawn_key=(TRAIN_STREAM, _SHARED_KEY))
               .generate_state(1)[0])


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

    @property
    def model_file(self) -> Path:
        from ._adapters import MODEL_FILES

        return self.folder / MODEL_FILES["sb3"]

    def pointer(self, w1: float) -> dict[str, Any]:
        """What a trial's ``agent.json`` says: which agent it evaluated, at which ω1."""
        return {"shared_agent": f"../{SHARED_DIR}", "model_sha256": self.model_sha256,
                "w1_range": [self.low, self.high], "w1": w1, "steps": self.steps}

    def policy(self, w1: float) -> ConditionedPolicy:
        """The agent's batched policy at ``w1`` (the model is loaded once per process)."""
        return ConditionedPolicy(_load(self.algo, str(self.model_file), self.model_sha256),
                                 w1, self.low, self.high)

    def curve(self) -> list[float]:
        path = self.folder / "train_curve.csv"
        if not path.is_file():
            return []
        import pandas as pd

        return pd.read_csv(path)["mean_reward"].tolist()


@lru_cache(maxsize=4)
def _load(algo: str, path: str, sha: str) -> Any:
    """Load a model file, after checking it is the one whose hash was stored."""
    from ._adapters import ADAPTERS

    if sha256_file(Path(path)) != sha:
        raise LinkadaptError(f"refusing {path}: its SHA-256 is not the one the study stored")
    return ADAPTERS["sb3"].load(algo, Path(path), None, 0)


def read_agent(folder: Path, stored: dict[str, str] | None) -> SharedAgent:
    """The agent in ``folder``, checked against the hashes ``stored`` with its study."""
    try:
        d = json.loads((folder / AGENT_FILE).read_text())
        low, high = (float(x) for x in d["w1_range"])
        algo, steps, seconds = str(d["algo"]), int(d["steps"]), float(d["seconds"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise LinkadaptError(f"{folder / AGENT_FILE} is unreadable or incomplete ({e})") from None
    agent = SharedAgent(folder, algo, "", low, high, steps, seconds)
    sha = sha256_file(agent.model_file) if agent.model_file.is_file() else None
    if not stored or sha is None or stored.get(agent.model_file.name) != sha \
            or stored.get(AGENT_FILE) != sha256_file(folder / AGENT_FILE):
        raise LinkadaptError(
            f"refusing the shared agent in {folder}: its files are not the ones its study "
            "stored (changed or half-written); delete the folder and run the study again")
    return SharedAgent(folder, algo, sha, low, high, steps, seconds)


def find_shared_agent(folder: Path, study: optuna.Study) -> SharedAgent | None:
    """The complete shared agent of ``study`` in ``folder`` (RESULTS/STUDY), or None.

    A folder renamed into place by a builder that died before its marker is sealed when the
    study holds its hashes, and set aside otherwise (it is then rebuilt).
    """
    path = folder / SHARED_DIR
    if not path.is_dir():
        return None
    stored = with_retries(lambda: study.user_attrs).get(SHARED_AGENT_ATTR)
    if not (path / COMPLETE_MARKER).is_file():
        try:
            read_agent(path, stored)
        except LinkadaptError:
            set_aside(path)
            return None
        seal_complete(path)
    return read_agent(path, stored)


def ensure_shared_agent(cfg: Any, study: optuna.Study,
                        progress: Callable[[int, int], None] | None = None,
                        on_wait: Callable[[str], None] | None = None) -> SharedAgent:
    """The study's shared agent: found, or trained here under the lock, or awaited."""
    folder = Path(cfg.results) / cfg.study_name
    folder.mkdir(parents=True, exist_ok=True)
    told = False
    while True:
        agent = find_shared_agent(folder, study)
        if agent is not None:
            _break_if_stale(folder / _LOCK, cfg.grace_period)  # a builder that died sealing
            return agent
        with _lock(folder / _LOCK, cfg.heartbeat_interval, cfg.grace_period) as owner:
            if owner is None:  # we hold the lock
                agent = find_shared_agent(folder, study)  # built while we waited for it
                return agent if agent is not None else _build(cfg, study, folder, progress)
            if on_wait is not None and not told:
                on_wait(owner)
                told = True
        time.sleep(1.0)


def _build(cfg: Any, study: optuna.Study, folder: Path,
           progress: Callable[[int, int], None] | None) -> SharedAgent:
    spec = get_algo(cfg.algo)
    scenario = cfg.scenario
    steps = cfg.shared_train_episodes * scenario.episode_slots
    hp = hyperparameters(spec, cfg.space, None)
    low, high = spec.sweep.low, spec.sweep.high
    seed = shared_train_seed(cfg.seed)
    for p in folder.glob(f".{SHARED_DIR}.partial-*"):  # a dead builder's: we hold the lock
        shutil.rmtree(p, ignore_errors=True)
    tmp = folder / partial_name(SHARED_DIR)
    tmp.mkdir()
    try:
        report = (lambda n: progress(n, steps)) if progress is not None else None
        t = spec.adapter.train(spec.name, scenario, steps, seed, hp, {}, tmp, report,
                               condition=(low, high))
        if progress is not None:
            progress(t.steps, steps)
        import pandas as pd

        pd.DataFrame({"episode": np.arange(1, len(t.curve) + 1), "mean_reward": t.curve}
                     ).to_csv(tmp / "train_curve.csv", index=False)
        (tmp / AGENT_FILE).write_text(json.dumps({
            "algo": spec.name, "study": cfg.study_name, "storage": recorded_url(cfg.storage),
            "w1_range": [low, high], "steps": t.steps, "seconds": t.seconds,
            "train_seed": seed, "hyperparameters": hp, "scenario": scenario.to_dict(),
            "built_by": f"{host_name()}:{os.getpid()}", "built_at": time.time()},
            indent=1, default=str))
        _fsync_tree(tmp)
        final = folder / SHARED_DIR
        if final.exists():  # an earlier builder's folder that failed its check
            set_aside(final)
        os.replace(tmp, final)
        _fsync_path(folder)
        hashes = {n: sha256_file(final / n) for n in (AGENT_FILE, "model.zip")}
        with_retries(lambda: study.set_user_attr(SHARED_AGENT_ATTR, hashes))
        seal_complete(final)
        return read_agent(final, hashes)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def _lock(path: Path, interval: float, grace: float) -> Iterator[str | None]:
    """Try to take the builder's lock: yields None if this process holds it (a thread
    touches it every ``interval`` s until the block ends), else the holder's ``HOST:PID``."""
    token = uuid.uuid4().hex
    me = {"host": host_name(), "pid": os.getpid(), "token": token}
    try:
        fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        _break_if_stale(path, grace)
        try:
            held = json.loads(path.read_text())
            yield f"{held.get('host')}:{held.get('pid')}"
        except (OSError, ValueError):
            yield "another worker"
        return
    with os.fdopen(fd, "w") as f:
        json.dump(me, f)
    stop = threading.Event()

    def touch() -> None:
        while not stop.wait(max(1.0, min(interval, grace / 3))):
            with contextlib.suppress(OSError):
                os.utime(path)

    beat = threading.Thread(target=touch, name="linkadapt-shared-lock", daemon=True)
    beat.start()
    try:
        yield None
    finally:
        stop.set()
        beat.join(timeout=5)
        with contextlib.suppress(OSError, ValueError):
            if json.loads(path.read_text()).get("token") == token:
                path.unlink()


def _break_if_stale(path: Path, grace: float) -> None:
    """Remove the lock of a dead builder: its process is gone (this host), or it has not
    been touched for ``grace`` s (any host). The lock is moved aside first, and moved back
    if what was moved is not the lock judged stale (another waiter took over meanwhile)."""
    try:
        held = json.loads(path.read_text())
        age = time.time() - path.stat().st_mtime
    except (OSError, ValueError):
        return
    here = held.get("host") == host_name() and isinstance(held.get("pid"), int)
    if not ((here and not _pid_alive(held["pid"])) or age > grace):
        return
    aside = path.with_name(f"{path.name}.stale-{uuid.uuid4().hex[:8]}")
    try:
        os.rename(path, aside)
    except OSError:
        return
    try:
        moved = json.loads(aside.read_text())
    except (OSError, ValueError):
        moved = {}
    if moved.get("token") != held.get("token"):  # not the one judged stale: put it back
        with contextlib.suppress(OSError):
            os.link(aside, path)
    with contextlib.suppress(OSError):
        aside.unlink()

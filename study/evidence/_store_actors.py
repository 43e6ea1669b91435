"""``linkadapt evidence actors``: the actor file beside each model of the selected studies.

A conditioned study gets one, beside its shared agent's ``model.zip``; a per-trial study of an
SB3/SBX learner one per complete trial. Each file's SHA-256 is recorded in the study where the
loader checks it (``agents._actors``). The command is idempotent (a file already there with
its recorded hash is kept) and resumable (a file written but not yet recorded is rewritten).
QL's ``model.npz`` and the references' ``model.json`` are small already: nothing is written.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from linkadapt.study.agents import SHARED_DIR
from linkadapt.study.artifacts import COMPLETE_MARKER
from linkadapt.study.core import LinkadaptError

from ._store import (
    Progress,
    complete_trials,
    is_conditioned,
    store_studies,
    trial_folder,
    trial_hashes,
)


@dataclass
class ActorsDone:
    """What ``write_actors`` did: files written, files kept, and the studies with nothing to
    write (QL, references, agents not complete)."""

    written: list[Path] = field(default_factory=list)
    kept: list[Path] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)

    def bytes_written(self) -> int:
        return sum(p.stat().st_size for p in self.written)


def _actor_path(folder: Path, meta_file: Path) -> Path:
    import json

    from linkadapt.study.agents._actor import actor_file_name

    return folder / actor_file_name(dict(json.loads(meta_file.read_text())["hyperparameters"]))


def write_actors(storage: str, results: str, plan: str | None = None,
                 patterns: tuple[str, ...] = (), progress: Progress = None) -> ActorsDone:
    """Write (or keep) the actor file of every model of the selected studies."""
    from linkadapt.study.agents._actors import write_shared_actor, write_trial_actor

    done = ActorsDone()
    studies = store_studies(storage, results, plan, patterns)
    for i, ls in enumerate(studies):
        if progress is not None:
            progress(i, len(studies), f"{ls.name}: actor files")
        folder = Path(results) / ls.name
        if is_conditioned(ls):
            shared = folder / SHARED_DIR
            if not (shared / COMPLETE_MARKER).is_file():
                done.skipped.append(f"{ls.name} (no complete shared agent in {shared})")
                continue
            wrote = write_shared_actor(shared, ls.study)
            (done.written if wrote else done.kept).append(_actor_path(shared,
                                                                      shared / "agent.json"))
            continue
        if ls.meta.get("kind") != "sb3":
            done.skipped.append(f"{ls.name} ({ls.meta.get('algo')}: its model is small)")
            continue
        for t in complete_trials(ls):
            tf = trial_folder(results, ls.name, t.number)
            if not tf.is_dir():
                raise LinkadaptError(f"trial {t.number} of study '{ls.name}': its folder {tf} "
                                     "is missing")
            wrote = write_trial_actor(tf, ls.study, t.number, trial_hashes(t))
            (done.written if wrote else done.kept).append(_actor_path(tf, tf / "trial.json"))
    return done

"""The names a study stores (constraint, study and trial attributes) and the one definition
of feasibility. The trials table that analysis reads is built from them in one place
(``linkadapt.study.evidence._table``)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, TypedDict

#: Name of the availability constraint (≤ 0: feasible), as stored by ``set_constraint``.
AVAILABILITY = "availability"
#: The objectives' names, as Optuna's dashboard and ``optuna.visualization`` show them.
METRIC_NAMES = ["f1", "energy_fraction"]
# Study attributes. Read and written through ``_attrs`` only: these are the user attribute
# names of layout 1 (``_attrs.SCHEMA``), where older studies keep them.
#: The :class:`StudyMeta`.
META_KEY = "linkadapt"
#: A random token drawn when the study is created. A study deleted and created again under the
#: same name (SQLite even reuses its id) has another token, so a run of the old one can tell,
#: and its trial folders are never taken for the new one's.
TOKEN_KEY = "linkadapt_token"

# Trial attributes (``_attrs.trial_attrs``).
WORKER_ATTR = "worker"  # HOST:PID of the process running it
FAIL_REASON_ATTR = "fail_reason"
RETRY_OF_ATTR = "retry_of"  # number of the failed trial whose configuration this one re-runs
SURPLUS_ATTR = "surplus"
#: Study attribute: SHA-256 of the files of the ``--agent conditioned`` shared agent.
SHARED_AGENT_ATTR = "shared_agent"
#: Study system attribute: the lock of the shared agent's builder (``agents._lock``): its
#: token, process, results folder and last beat; None once released.
AGENT_LOCK_KEY = "linkadapt:shared_agent_lock"
#: Study system attribute: the results folder, builder and lock token the hashes in
#: SHARED_AGENT_ATTR were published with, in the same transaction (absent for agents
#: published before it).
AGENT_HOME_KEY = "linkadapt:shared_agent_home"
#: Study user attribute: trial number -> SHA-256 of its actor file (a finished trial's own
#: attributes can no longer be written, so the per-trial actors' hashes are kept here).
TRIAL_ACTORS_ATTR = "trial_actors"
#: A journal trial's heartbeat (seconds since the epoch, by its host's clock).
HEARTBEAT_ATTR = "heartbeat"


class StudyMeta(TypedDict):
    """What is stored with a study (``_attrs.study_meta``)."""

    algo: str
    kind: str  # "sb3" | "ql" | "reference"
    preset: dict[str, Any]
    space: str | None
    hyperparams: dict[str, Any]  # --hyperparams overrides on top of the space ({}: none)
    scenario: dict[str, Any]
    scenario_name: str | None  # its name in the suite (envs.SCENARIOS), None for none of them
    fixed_w1: float | None
    seed: int
    agent_seed: int  # training-seed index: same test slots, independent training seeds
    sweep_param: str | None
    sampler: str
    agent: str  # "per-trial" | "conditioned" (absent in studies made before: per-trial)
    shared_episodes: int | None  # training episodes of the conditioned agent
    formulation: str | None  # the named formulation its scenario is in (envs.FORMULATIONS)
    version: str  # of the linkadapt that created it (absent in studies made before)


def is_feasible(constraints: Mapping[str, float] | None) -> bool:
    """Feasible: the trial stored its constraints, and every one is ≤ 0 (Optuna's rule)."""
    return bool(constraints) and all(v <= 0 for v in constraints.values())


def availability_constraint(feasible_fraction: float, feasible_episode_fraction: float) -> float:
    """The stored constraint: feasible_fraction − feasible_episode_fraction (≤ 0: feasible)."""
    return feasible_fraction - feasible_episode_fraction

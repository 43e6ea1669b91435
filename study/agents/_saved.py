"""Reload a trial's saved model as a batched policy (``linkadapt evaluate --model``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from linkadapt.envs import ConfigError, ScenarioConfig
from linkadapt.study.artifacts import COMPLETE_MARKER
from linkadapt.study.core import LinkadaptError
from linkadapt.study.storage import trial_attrs

from ._adapters import MODEL_FILES
from ._conditioned import AGENT_FILE, SHARED_DIR
from ._registry import get_algo


def _trial_meta(folder: Path) -> dict[str, Any]:
    meta_path = folder / "trial.json"
    if not meta_path.is_file():
        raise LinkadaptError(f"{folder} holds no trial.json: not a linkadapt trial folder")
    try:
        return json.loads(meta_path.read_text())
    except (OSError, ValueError) as e:
        raise LinkadaptError(f"{meta_path} is unreadable or corrupt ({e})") from None


_HINT = "give --storage URL of its study, or --trust-model if the file is from a trusted source"


def _trial_study(meta: dict[str, Any], file: Path, storage: str | None) -> Any:
    """The study of the trial whose ``trial.json`` is ``meta``, to check ``file`` against."""
    import optuna

    from linkadapt.study.storage import open_storage

    url = storage or meta.get("storage")
    if not url:
        raise LinkadaptError(f"cannot verify {file}: its trial.json names no storage; {_HINT}")
    try:
        return optuna.load_study(study_name=str(meta["study"]),
                                 storage=open_storage(url, create=False))
    except (LinkadaptError, KeyError) as e:
        raise LinkadaptError(f"cannot verify {file} ({e}); {_HINT}") from None


def verify_model(folder: Path, meta: dict[str, Any], model_file: Path,
                 storage: str | None = None) -> None:
    """Refuse a model file whose SHA-256 is not the one its trial stored when it completed.

    SB3's ``.zip`` unpickles its contents, so loading a model runs code: a model must come
    from the storage that trained it. The trial is looked up in ``storage`` (default: the one
    its ``trial.json`` names).
    """
    from linkadapt.study.artifacts import sha256_file

    st = _trial_study(meta, model_file, storage)
    mine = [t for t in st.get_trials(deepcopy=False) if t.number == meta.get("number")]
    stored = trial_attrs(mine[0]).get("artifact_sha256", {}) if mine else {}
    want = stored.get(model_file.name) if isinstance(stored, dict) else None
    if want is None:
        raise LinkadaptError(
            f"cannot verify {model_file}: trial {meta.get('number')} of study "
            f"'{meta.get('study')}' has no stored hash for it; {_HINT}")
    if sha256_file(model_file) != want:
        raise LinkadaptError(
            f"refusing {model_file}: its SHA-256 differs from the one trial "
            f"{meta.get('number')} stored (the file was changed; a model file is code); {_HINT}")


def load_trial_policy(
    path: Path, overrides: dict[str, Any] | None = None, storage: str | None = None,
    trust: bool = False,
) -> tuple[Any, ScenarioConfig, str]:
    """Policy, scenario and label of the trial whose model is ``path`` (file or folder).

    The trial's own scenario (with its ω1, its formulation and its observation) is used, and
    every setting in ``overrides`` (the ``--set`` items given, parsed) replaces the trial's,
    whether or not it equals the default.
    """
    if not path.exists():
        raise LinkadaptError(f"model path {path} does not exist")
    folder = path if path.is_dir() else path.parent
    if folder.name == SHARED_DIR and not (folder / "trial.json").exists():
        return _load_shared_folder(folder, overrides or {}, storage, trust)
    meta = _trial_meta(folder)
    if not (folder / COMPLETE_MARKER).is_file():
        raise LinkadaptError(
            f"{folder} is not the folder of a complete trial (no {COMPLETE_MARKER} marker: its "
            "trial failed or never finished); run the study again to complete it"
        )
    return trial_policy(folder, meta, overrides, storage, trust)


def trial_policy(folder: Path, meta: dict[str, Any], overrides: dict[str, Any] | None = None,
                 storage: str | None = None, trust: bool = False
                 ) -> tuple[Any, ScenarioConfig, str]:
    """Policy, scenario and label of the trial in ``folder`` whose ``trial.json`` is ``meta``,
    its model checked against its stored hash. The caller knows the trial is complete (its
    marker, or its storage: ``evidence replay``)."""
    try:
        spec = get_algo(str(meta["algo"]))
        scenario = ScenarioConfig.from_dict(meta["scenario"])
    except (KeyError, ConfigError) as e:
        raise LinkadaptError(f"{folder}/trial.json is incomplete or invalid ({e})") from None
    if overrides:
        try:
            scenario = scenario.replace(**overrides)
        except ConfigError as e:
            raise LinkadaptError(str(e)) from None
    label = f"{spec.name}:{folder.name}"
    if (folder / AGENT_FILE).is_file():  # a trial of --agent conditioned: the study's agent
        pointer = folder / AGENT_FILE
        if not trust:
            verify_model(folder, meta, pointer, storage)  # the pointer is the trial's artifact
        return _conditioned(spec.name, pointer, scenario, label, storage, trust)
    model_file = folder / MODEL_FILES[spec.kind]
    if spec.kind == "sb3" and not model_file.is_file():  # packed away: the actor alone
        return _trial_actor(folder, meta, spec.name, scenario, label, storage, trust), \
            scenario, label
    if not model_file.is_file():
        raise LinkadaptError(f"model file {model_file} is missing")
    if not trust:
        verify_model(folder, meta, model_file, storage)
    try:
        policy = spec.adapter.load(spec.name, model_file, scenario,
                                   int(meta.get("train_seed", 0)))
        return policy, scenario, label
    except LinkadaptError:
        raise
    except Exception as e:  # any decoding failure of a damaged file
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise LinkadaptError(f"model file {model_file} is corrupt or truncated ({msg})") from None


def _trial_actor(folder: Path, meta: dict[str, Any], algo: str, scenario: ScenarioConfig,
                 label: str, storage: str | None, trust: bool) -> Any:
    """A per-trial model's policy from its actor file, checked against the hash its study
    recorded for it (``TRIAL_ACTORS_ATTR``)."""
    from linkadapt.study.storage import study_attr

    from ._actor import actor_file_name
    from ._actors import actor_policy

    try:
        hp = dict(meta["hyperparameters"])
        trained_on = ScenarioConfig.from_dict(meta["scenario"])  # the spaces it learned on
    except (KeyError, TypeError, ConfigError) as e:
        raise LinkadaptError(f"{folder}/trial.json is incomplete or invalid ({e})") from None
    path = folder / actor_file_name(hp)
    if not path.is_file():
        raise LinkadaptError(f"model file {folder / MODEL_FILES['sb3']} is missing, and so is "
                             f"its actor {path.name}")
    want = None
    if not trust:
        st = _trial_study(meta, path, storage)
        want = (study_attr(st, "trial_actors") or {}).get(str(meta.get("number")))
        if want is None:
            raise LinkadaptError(f"cannot verify {path}: study '{meta.get('study')}' has no "
                                 f"stored hash for it; {_HINT}")
    return actor_policy(path, want, algo, hp, trained_on)


def _conditioned(algo: str, pointer: Path, scenario: ScenarioConfig, label: str,
                 storage: str | None = None, trust: bool = False
                 ) -> tuple[Any, ScenarioConfig, str]:
    """A conditioned trial's policy: the shared agent its ``agent.json`` names, checked
    against the hash recorded there, at the scenario's ω1 (the trial's, or ``--set w1=``).
    When its ``model.zip`` is packed away, the agent's actor file, checked against the hash
    its study stored (``storage``; ``trust``: against itself)."""
    from linkadapt.envs import ConditionedPolicy, check_w1_scale

    from ._conditioned import load_agent_model

    try:
        p = json.loads(pointer.read_text())
        model_file = (pointer.parent / p["shared_agent"] / MODEL_FILES["sb3"]).resolve()
        low, high = (float(x) for x in p["w1_range"])
        scale = check_w1_scale(p.get("w1_scale", "linear"))  # pointers from before scales: linear
        want = str(p["model_sha256"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise LinkadaptError(f"{pointer} is unreadable or incomplete ({e})") from None
    if not model_file.is_file():
        from ._conditioned import read_agent

        agent = read_agent(model_file.parent, _agent_hashes(model_file.parent, storage, trust))
        if agent.model_sha256 != want:
            raise LinkadaptError(f"the shared agent in {model_file.parent} is not the one "
                                 f"{pointer} names")
        return agent.policy(scenario.w1), scenario, label
    model = load_agent_model(algo, str(model_file), want)
    policy = ConditionedPolicy(model, scenario.w1, low, high, scale)
    return policy, scenario, label


def _load_shared_folder(folder: Path, overrides: dict[str, Any], storage: str | None,
                        trust: bool) -> tuple[Any, ScenarioConfig, str]:
    """``evaluate --model RESULTS/STUDY/shared-agent --set w1=X``: the agent at ω1 = X."""
    from ._conditioned import read_agent

    if "w1" not in overrides:
        raise LinkadaptError("a shared agent is evaluated at a given ω1: add --set w1=VALUE")
    if not (folder / COMPLETE_MARKER).is_file():
        raise LinkadaptError(f"{folder} is not a complete shared agent (no {COMPLETE_MARKER})")
    try:
        d = json.loads((folder / AGENT_FILE).read_text())
        scenario = ScenarioConfig.from_dict(d["scenario"]).replace(**overrides)
    except (OSError, ValueError, KeyError, TypeError, ConfigError) as e:
        raise LinkadaptError(f"{folder / AGENT_FILE} is unreadable or invalid ({e})") from None
    agent = read_agent(folder, _agent_hashes(folder, storage, trust))
    return agent.policy(scenario.w1), scenario, f"{agent.algo}:{folder.parent.name}/{folder.name}"


def _agent_hashes(folder: Path, storage: str | None, trust: bool) -> dict[str, str] | None:
    """The hashes a shared agent's files are checked against: its study's (in ``storage``,
    default the one its agent.json names), or under ``trust`` the files' own (an actor file
    alone then names the model it came from)."""
    import optuna

    from linkadapt.study.artifacts import sha256_file
    from linkadapt.study.storage import open_storage, shared_hashes

    from ._actor import ACTOR_FILES
    from ._actors import actor_source

    if trust:  # checked against itself: only the files' own consistency
        stored = {p.name: sha256_file(p) for p in folder.iterdir() if p.is_file()}
        actors = [folder / n for n in ACTOR_FILES.values() if n in stored]
        if MODEL_FILES["sb3"] not in stored and actors:
            stored[MODEL_FILES["sb3"]] = actor_source(actors[0])
        return stored
    try:
        d = json.loads((folder / AGENT_FILE).read_text())
        st = optuna.load_study(study_name=str(d["study"]),
                               storage=open_storage(str(storage or d.get("storage")),
                                                    create=False))
        return shared_hashes(st)
    except (OSError, ValueError, LinkadaptError, KeyError) as e:
        raise LinkadaptError(f"cannot verify {folder} ({e}); give --storage URL of its "
                             "study, or --trust-model") from None

"""Evaluate a reference policy or a saved model on the batched simulator (library API)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from linkadapt.envs import (
    ConfigError,
    ScenarioConfig,
    SimResult,
    formulation,
    make_reference,
    parse_overrides,
    reference_params,
    scenario_config,
    scenario_of,
    simulate,
)
from linkadapt.envs._scenarios import SCENARIO_FIELDS
from linkadapt.study.core import LinkadaptError


@dataclass(frozen=True)
class EvalRequest:
    """One evaluation: a reference ``policy`` (with ``params``) or a saved ``model`` path."""

    policy: str | None = None
    params: dict[str, float] = field(default_factory=dict)
    model: str | None = None
    episodes: int = 1000
    seed: int = 0
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    overrides: tuple[str, ...] = ()  # the ``--set`` items given, applied to a model's scenario
    #: a named scenario (``--scenario``) a model is moved to (its own when None): trained on
    #: one channel, tested on another, with everything else of its trial kept
    scenario_name: str | None = None
    storage: str | None = None  # where a model's trial is looked up (default: its trial.json's)
    trust_model: bool = False  # load a model whose hash cannot be checked (trusted source)


#: Reference parameters that are names, not numbers (causal-ctx's ``setting``).
NAME_PARAMS = frozenset({"setting"})


def parse_params(items: list[str]) -> dict[str, Any]:
    """``--param key=value`` strings → floats (names for ``NAME_PARAMS``), with a one-line
    error on a bad item; the policy checks a name against its choices."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise LinkadaptError(f"--param expects key=value, got '{item}'")
        if key.strip() in NAME_PARAMS:
            out[key.strip()] = text.strip()
            continue
        try:
            value = float(text)
        except ValueError:
            raise LinkadaptError(f"--param {key.strip()}: '{text}' is not a number") from None
        if not math.isfinite(value):
            raise LinkadaptError(f"--param {key.strip()}: '{text}' is not a finite number")
        out[key.strip()] = value
    return out


def evaluate(req: EvalRequest) -> tuple[SimResult, dict[str, Any]]:
    """Run the request; return the simulation result and the JSON summary it prints."""
    if req.episodes < 1:
        raise LinkadaptError("--episodes must be >= 1")
    if not 0 <= req.seed < 2**63:  # numpy's SeedSequence takes no negative entropy
        raise LinkadaptError(f"--seed must lie in [0, 2**63), got {req.seed}")
    t0 = time.perf_counter()
    params: dict[str, Any] = dict(req.params)
    if req.model is not None:
        from linkadapt.study.agents import load_trial_policy

        try:
            changes = scenario_changes(req.scenario_name)
            changes.update(parse_overrides(list(req.overrides)))
        except ConfigError as e:
            raise LinkadaptError(str(e)) from None
        policy, scenario, label = load_trial_policy(Path(req.model), changes, req.storage,
                                                    req.trust_model)
    elif req.policy is not None:
        try:
            policy = make_reference(req.policy, req.scenario, **req.params)
        except (ValueError, TypeError) as e:
            raise LinkadaptError(str(e)) from None
        scenario, label = req.scenario, req.policy
        params = reference_params(req.policy, **req.params)  # the defaults it ran with too
    else:
        raise LinkadaptError("give --policy NAME or --model PATH")
    res = simulate(policy, scenario, req.episodes, req.seed)
    out = dict(res.summary)
    out.update(policy=label, params=params, scenario=scenario_of(scenario),
               seconds=round(time.perf_counter() - t0, 4))
    return res, out


def scenario_changes(name: str | None) -> dict[str, Any]:
    """The settings that put any config in scenario ``name`` (every field a scenario may set,
    at that scenario's value); none for None."""
    if name is None:
        return {}
    cfg = scenario_config(name)
    return {k: getattr(cfg, k) for k in SCENARIO_FIELDS}


def scenario_from_cli(
    sets: list[str], steps: int | None, name: str = "paper", scenario: str | None = None
) -> ScenarioConfig:
    """The scenario of a command line: formulation ``name`` in the named ``scenario`` (the
    paper's block fading when None), then the ``--set`` overrides, then ``--steps``."""
    if steps is not None and steps < 1:  # named as the user wrote it, not as the field
        raise LinkadaptError(f"--steps must be >= 1, got {steps}")
    try:
        cfg = scenario_config(scenario or "block", formulation(name)).with_overrides(sets)
        return cfg.replace(episode_slots=steps) if steps is not None else cfg
    except ConfigError as e:
        raise LinkadaptError(str(e)) from None

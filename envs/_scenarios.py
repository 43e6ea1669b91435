"""The scenario suite (docs/model.md §7): named, frozen override sets of the channel physics.

A learned result is stated per scenario (SPEC §6). Each scenario changes only channel/physics
fields of :class:`ScenarioConfig` (:data:`PHYSICS_FIELDS`), never what a formulation sets
(reward, observation, action mapping: ``FORMULATIONS``), so ``formulation(f)`` and a scenario
compose in either order::

    scenario_config("ar1-500", formulation("aligned"))
    == scenario_config("ar1-500").replace(**FORMULATIONS["aligned"])
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from ._config import FORMULATIONS, ConfigError, ScenarioConfig, field_names
from ._suggest import did_you_mean

#: Fields that define the exogenous channel, the link's physics and its targets: what a
#: scenario may change. Every other field belongs to the formulation or the agent (reward,
#: observation, action mapping, ω1, λ, discrete grid, the genie's hopeless-slot rule).
PHYSICS_FIELDS: frozenset[str] = frozenset({
    "slot_s", "episode_slots", "n_interferers", "activation", "message_slots", "inr_low_db",
    "inr_high_db", "inr_mode", "fading", "coherence_slots", "doppler_hz", "zeta_min_db",
    "zeta_max_db", "m_min", "m_max", "packet_bits", "eps_th", "availability_th", "burst_th",
    "feasible_fraction", "fbl",
})


@dataclass(frozen=True)
class Scenario:
    """A named override set of :class:`ScenarioConfig` with its one-line meaning."""

    name: str
    meaning: str
    overrides: Mapping[str, Any] = field(hash=False)  # read-only (a MappingProxyType)

    def __post_init__(self) -> None:
        object.__setattr__(self, "overrides", MappingProxyType(dict(self.overrides)))
        bad = set(self.overrides) - PHYSICS_FIELDS
        if bad:
            raise ConfigError(f"scenario '{self.name}' may only change physics fields, "
                              f"not {', '.join(sorted(bad))}")


def _suite(*items: tuple[str, str, dict[str, Any]]) -> Mapping[str, Scenario]:
    return MappingProxyType({name: Scenario(name, meaning, over) for name, meaning, over in items})


#: The suite. ``half-busy`` is a 50 % duty cycle: an idle gap is Geometric(μ) − 1 slots, so the
#: duty cycle is l·μ/(l·μ + 1 − μ) and μ = 1/(l + 1) = 1/11 halves it at l = 10 (μ = 0.5 would
#: keep interferers busy 91 % of the time).
SCENARIOS: Mapping[str, Scenario] = _suite(
    ("block", "the paper's Rayleigh block fading, 10-slot (1 ms) blocks, busy interferers", {}),
    ("ar1-100", "Gauss-Markov fading at 100 Hz Doppler (J0 = 0.9990 per slot, slow)",
     {"fading": "ar1", "doppler_hz": 100.0}),
    ("ar1-500", "Gauss-Markov fading at 500 Hz Doppler (J0 = 0.9755 per slot, fast)",
     {"fading": "ar1", "doppler_hz": 500.0}),
    ("block-5", "faster block fading: 5-slot (0.5 ms) blocks, the pilot ages twice as fast",
     {"coherence_slots": 5}),
    ("half-busy", "interferers busy half the time (μ = 1/11 at l = 10): on-off interference",
     {"activation": 1.0 / 11.0}),
    ("strong-inr", "stronger interference: aggregate mean INR U[-10, 10] dB",
     {"inr_high_db": 10.0}),
)

#: The default scenario's name (no overrides: the paper's).
DEFAULT_SCENARIO = "block"

#: Every field some scenario sets: :func:`scenario_config` resets them all before applying one.
SCENARIO_FIELDS: frozenset[str] = frozenset(k for s in SCENARIOS.values() for k in s.overrides)


def formulation_fields() -> frozenset[str]:
    """Every field some named formulation sets (``FORMULATIONS``' keys)."""
    return frozenset(k for over in FORMULATIONS.values() for k in over)


def get_scenario(name: str) -> Scenario:
    """The scenario called ``name``; unknown names raise :class:`ConfigError` (one line)."""
    if name in SCENARIOS:
        return SCENARIOS[name]
    raise ConfigError(f"unknown scenario '{name}' (choose from {', '.join(SCENARIOS)})"
                      f"{did_you_mean(name, SCENARIOS)}")


def scenario_config(name: str, base: ScenarioConfig | None = None) -> ScenarioConfig:
    """``base`` (default: the paper's config) in scenario ``name``.

    Every field any scenario sets (:data:`SCENARIO_FIELDS`) is first reset to its default, so
    the result is scenario ``name`` whatever scenario ``base`` was in; every other field of
    ``base`` (its formulation, ω1, ...) is kept.
    """
    scen = get_scenario(name)
    cfg = base if base is not None else ScenarioConfig()
    defaults = {f.name: f.default for f in dataclasses.fields(ScenarioConfig)}
    reset = {k: defaults[k] for k in SCENARIO_FIELDS}
    return cfg.replace(**{**reset, **scen.overrides})


def scenario_of(cfg: ScenarioConfig) -> str | None:
    """The named scenario ``cfg`` is in, whatever its formulation; None if it is in none.

    ``cfg`` is in scenario X when every physics field (:data:`PHYSICS_FIELDS`) but the episode
    length equals that of ``scenario_config(X)``; formulation and agent fields (reward,
    observation, action mapping, ω1, λ, ...) do not matter, and neither does ``episode_slots``
    (a test budget: the channel is the same). A config with any other physics change (say
    ``n_interferers=3``) is in no named scenario.
    """
    fields = PHYSICS_FIELDS - {"episode_slots"}
    for name in SCENARIOS:
        ref = scenario_config(name)
        if all(getattr(cfg, k) == getattr(ref, k) for k in fields):
            return name
    return None


def formulation_of(cfg: ScenarioConfig) -> str | None:
    """The named formulation (``FORMULATIONS``) ``cfg`` is in, None if in none: each field
    some formulation sets has that formulation's value (its default where it sets none)."""
    fields = formulation_fields()
    for name, over in FORMULATIONS.items():
        ref = ScenarioConfig(**over)
        if all(getattr(cfg, k) == getattr(ref, k) for k in fields):
            return name
    return None


def _check_fields() -> None:
    """Import-time guard: the physics fields exist and no formulation sets one of them."""
    unknown = PHYSICS_FIELDS - set(field_names())
    clash = PHYSICS_FIELDS & formulation_fields()
    if unknown or clash:
        raise ConfigError(f"physics fields: unknown {sorted(unknown)}, set by a formulation "
                          f"{sorted(clash)}")


_check_fields()

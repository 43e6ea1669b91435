"""The scenario suite (docs/model.md §7): frozen physics-only override sets that compose with any
formulation, looked up by name, recognised back from a config, and meaning what they say."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from linkadapt.envs import (
    FORMULATIONS,
    PHYSICS_FIELDS,
    SCENARIOS,
    ConfigError,
    Scenario,
    ScenarioConfig,
    ar1_correlation,
    draw_episodes,
    episode_rng,
    episode_seeds,
    field_names,
    formulation,
    scenario_config,
    scenario_of,
)
from linkadapt.envs._scenarios import SCENARIO_FIELDS, formulation_fields

REQUIRED = {"block", "ar1-100", "ar1-500", "block-5", "half-busy", "strong-inr"}


def test_suite_holds_the_required_scenarios_frozen():
    assert REQUIRED <= set(SCENARIOS)
    assert SCENARIOS["block"].overrides == {}
    for name, s in SCENARIOS.items():
        assert s.name == name and s.meaning and "\n" not in s.meaning
        with pytest.raises(TypeError):
            s.overrides["slot_s"] = 1.0  # read-only mapping
        with pytest.raises(dataclasses.FrozenInstanceError):
            s.name = "other"  # type: ignore[misc]
        hash(s)  # usable as a key
    with pytest.raises(TypeError):
        SCENARIOS["new"] = SCENARIOS["block"]  # type: ignore[index]
    assert dict(SCENARIOS["ar1-500"].overrides) == {"fading": "ar1", "doppler_hz": 500.0}
    assert dict(SCENARIOS["block-5"].overrides) == {"coherence_slots": 5}
    assert dict(SCENARIOS["strong-inr"].overrides) == {"inr_high_db": 10.0}


def test_scenarios_touch_only_physics_disjoint_from_formulations():
    assert PHYSICS_FIELDS <= set(field_names())
    form = formulation_fields()
    assert form == {k for over in FORMULATIONS.values() for k in over} and form
    assert not PHYSICS_FIELDS & form
    for s in SCENARIOS.values():
        assert set(s.overrides) <= PHYSICS_FIELDS, s.name
        assert not set(s.overrides) & form, s.name
    with pytest.raises(ConfigError, match="only change physics fields, not reward"):
        Scenario("bad", "changes the reward", {"reward": "aligned"})


@pytest.mark.parametrize("form", list(FORMULATIONS))
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_formulation_and_scenario_compose_in_either_order(form, name):
    a = scenario_config(name, formulation(form))
    b = scenario_config(name).replace(**FORMULATIONS[form])
    assert a == b
    for key, value in SCENARIOS[name].overrides.items():
        assert getattr(a, key) == value
    for key, value in FORMULATIONS[form].items():
        assert getattr(a, key) == value
    assert scenario_of(a) == name and scenario_of(b) == name
    assert scenario_of(a.replace(w1=0.123, outage_price=3.0)) == name  # not physics


def test_scenario_config_resets_the_previous_scenario():
    for name in SCENARIOS:
        for other in SCENARIOS:
            assert scenario_config(name, scenario_config(other)) == scenario_config(name)
    keep = ScenarioConfig(n_interferers=3, w1=0.7)
    cfg = scenario_config("ar1-100", keep)
    assert (cfg.n_interferers, cfg.w1, cfg.fading) == (3, 0.7, "ar1")  # other fields kept
    assert scenario_of(cfg) is None  # n_interferers = 3 is no named scenario
    assert SCENARIO_FIELDS == {k for s in SCENARIOS.values() for k in s.overrides}


def test_named_configs_are_distinct_and_default_is_block():
    configs = [scenario_config(n) for n in SCENARIOS]
    assert len(set(configs)) == len(configs)
    assert scenario_config("block") == ScenarioConfig()
    assert scenario_of(ScenarioConfig()) == "block"
    assert scenario_of(ScenarioConfig(episode_slots=100)) == "block"  # a budget, not a channel
    assert scenario_of(formulation("aligned")) == "block"
    assert scenario_of(ScenarioConfig(doppler_hz=500.0)) is None  # ar1 Doppler, block fading


@pytest.mark.parametrize(("typo", "closest"), [
    ("blok", "block"), ("ar1-50", "ar1-500"), ("halfbusy", "half-busy"), ("strong", "strong-inr"),
])
def test_unknown_scenario_is_one_line_with_choices_and_a_suggestion(typo, closest):
    with pytest.raises(ConfigError) as err:
        scenario_config(typo)
    msg = str(err.value)
    assert "\n" not in msg and f"unknown scenario '{typo}'" in msg
    assert all(n in msg for n in SCENARIOS)
    assert msg.endswith(f"did you mean '{closest}'?")


def _channel(name: str, episodes: int = 60, slots: int = 400):
    cfg = scenario_config(name).replace(episode_slots=slots)
    rngs = [episode_rng(s) for s in episode_seeds(4, episodes)]
    return cfg, draw_episodes(cfg, rngs)


def test_the_meanings_hold():
    # half-busy: interferers active about half the time (after the start-up message).
    _, ch = _channel("half-busy")
    assert ch.active[:, :, 50:].mean() == pytest.approx(0.5, abs=0.03)
    _, busy = _channel("block")
    assert busy.active.all()
    # block-5: |h|² changes every 5 slots; block: every 10.
    for name, coherence in (("block-5", 5), ("block", 10)):
        _, c = _channel(name)
        changes = np.count_nonzero(np.diff(c.h2, axis=1), axis=1)
        assert np.all(np.abs(changes - 400 / coherence) <= 1)
    # ar1: slot-to-slot correlation J0(2π f_d T) of the complex gain, slow then fast.
    assert ar1_correlation(100.0, 1e-4) == pytest.approx(0.9990, abs=1e-4)
    assert ar1_correlation(500.0, 1e-4) == pytest.approx(0.9755, abs=1e-4)
    for name in ("ar1-100", "ar1-500"):
        cfg, c = _channel(name)
        assert cfg.fading == "ar1" and np.count_nonzero(np.diff(c.h2, axis=1)) > 0.99 * 60 * 399
    # strong-inr: the aggregate mean INR reaches 10 dB (I / fade at its most).
    _, strong = _channel("strong-inr", episodes=200, slots=20)
    _, paper = _channel("block", episodes=200, slots=20)
    assert np.median(strong.interference) > 1.5 * np.median(paper.interference)

"""causal-ctx (docs/model.md §3.3): with its contexts off it is causal and causal-h exactly;
its streaming features by hand; its information sets; bad settings; the fit-size rule."""

from __future__ import annotations

import numpy as np
import pytest

from linkadapt.envs import (
    ConfigError,
    draw_gains,
    episode_seeds,
    feasibility_edge,
    formulation,
    make_reference,
    scenario_config,
    simulate,
)
from linkadapt.envs._batch import VALIDATION_STREAM
from linkadapt.envs._causal import fit_causal, observed_db, rounding_db
from linkadapt.envs._context import (
    CTX_SETTINGS,
    FIT_EPISODES,
    Contexts,
    ContextTracker,
    context_setting,
    fit_context,
)
from linkadapt.envs._information import (
    config_information,
    covers,
    describe,
    information,
    reference_information,
)
from linkadapt.envs._link import changed

ALIGNED = formulation("aligned")
OFF = {"phase_periods": 0, "jump_bins": 0, "level_bins": 0, "level_window": 0}


@pytest.mark.parametrize("scenario", ["block", "half-busy", "ar1-500"])
@pytest.mark.parametrize(("ref", "phase"), [("causal", 0), ("causal-h", 1)])
def test_contexts_off_reproduce_causal_and_causal_h_exactly(scenario, ref, phase):
    cfg = scenario_config(scenario, ALIGNED).replace(episode_slots=120)
    seeds = episode_seeds(3, 40)
    for price in (-3.0, 6.0):
        a = simulate(make_reference(ref, cfg, price_db=price, episodes=60), cfg, seeds=seeds,
                     record=True)
        b = simulate(make_reference("causal-ctx", cfg, price_db=price, episodes=60,
                                    **{**OFF, "phase_periods": phase}),
                     cfg, seeds=seeds, record=True)
        assert np.array_equal(a.slots.action, b.slots.action)
        assert a.summary == b.summary
    t_ref = fit_causal(cfg, 60, period=10 * phase)
    t_ctx = fit_context(cfg, Contexts(phase_periods=phase), 60).table
    for f in ("edges_db", "energy", "outage", "counts"):
        assert np.array_equal(getattr(t_ref, f), getattr(t_ctx, f))


def test_the_tracker_streams_the_features_by_hand():
    cfg = scenario_config("block", ALIGNED).replace(episode_slots=60)
    x = observed_db(cfg, draw_gains(cfg, episode_seeds(1, 5)))  # (E, S + 1)
    tol = rounding_db(cfg)
    ctx = Contexts(phase_periods=3, jump_bins=2, level_bins=2, level_window=0)
    win = Contexts(level_bins=2, level_window=10)
    tr, tw = ContextTracker(ctx, 10, tol, 5), ContextTracker(win, 10, tol, 5)
    for j in range(x.shape[1] - 1):  # slot j + 1 observes x_j
        phase, jump, level = tr.push(x[:, j])
        want = np.zeros(5)
        for q in (1, 2, 3):
            i = j - q * 10  # x_{j+1−qP} against x_{j−qP}
            want += 1.0 if i < 0 else changed(x[:, i + 1], x[:, i], tol)
        assert np.array_equal(phase, want)
        if j >= 10:
            d = np.abs(x[:, j - 9] - x[:, j - 10])
            assert np.allclose(jump, np.where(d > tol, d, np.nan), equal_nan=True)
        else:
            assert np.isnan(jump).all()  # nothing a period ago yet
        assert np.allclose(level, x[:, : j + 1].mean(axis=1))
        padded = np.concatenate([np.repeat(x[:, :1], 10, axis=1), x[:, : j + 1]], axis=1)
        assert np.allclose(tw.push(x[:, j])[2], padded[:, -11:].mean(axis=1))


def test_contexts_pay_on_block_fading():
    """The phase, jump and level contexts pick cheaper actions at the same outage price."""
    cfg = scenario_config("block", ALIGNED).replace(episode_slots=200)
    seeds = episode_seeds(4, 60)
    h = simulate(make_reference("causal-h", cfg, price_db=0.0, episodes=300), cfg, seeds=seeds)
    c = simulate(make_reference("causal-ctx", cfg, price_db=0.0, episodes=300), cfg,
                 seeds=seeds)
    assert c.summary["energy_fraction"] < h.summary["energy_fraction"]
    assert c.summary["mean_unavailability"] <= 1.2 * h.summary["mean_unavailability"]


@pytest.mark.parametrize(("params", "match"), [
    ({"setting": "h11"}, "unknown setting 'h11' \\(choose from past, h10f\\)"),
    ({"phase_periods": -1}, "phase_periods must be an integer >= 0"),
    ({"level_window": 600}, "more than an episode's 500"),
])
def test_bad_settings_get_one_line_errors(params, match):
    cfg = scenario_config("block", ALIGNED)
    with pytest.raises(ConfigError, match=match):
        make_reference("causal-ctx", cfg, episodes=5, **params)


def test_settings_and_their_information():
    assert context_setting({}) == CTX_SETTINGS["past"]
    assert context_setting({"setting": "h10f", "jump_bins": 0}).jump_bins == 0
    h10f = config_information(ALIGNED.replace(obs_history=10, obs_change_flag=True))
    ctx = config_information(ALIGNED.replace(obs_history=10, obs_change_flag=True,
                                             obs_change_periods=3, obs_level=True))
    plain = config_information(ALIGNED)
    assert describe(h10f) == "last 11 pilots, change flag, outage run"
    assert describe(ctx) == ("last 11 pilots, change phase (3 periods), episode level, "
                             "outage run")
    w10 = reference_information("causal-ctx", {"setting": "h10f"})
    past = reference_information("causal-ctx", {})
    # 11 pilots hold the flag, the size of the change a period ago and their own mean
    assert covers(h10f, w10, 10) and not covers(h10f, past, 10)
    assert covers(ctx, past, 10) and covers(ctx, w10, 10)
    assert covers(plain, reference_information("causal"), 10)
    assert not covers(plain, reference_information("causal-h"), 10)
    assert not covers(plain, reference_information("olla"), 10)  # every past ACK
    assert covers(information(("past",)), past, 10)
    assert not covers(information(("past",)), reference_information("genie"), 10)
    with pytest.raises(ValueError, match="unknown information atom"):
        information(("pilot", 1))


_SHORT = pytest.mark.xfail(strict=True, reason="measured 2.9 % (0.0353 -> 0.0343): 8000 "
                           "training episodes are not yet enough for causal-ctx on strong-inr")


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["block", "block-5", "half-busy", "strong-inr"])
@pytest.mark.parametrize("ref", ["causal", "causal-h", "causal-ctx"])
def test_doubling_the_fit_moves_the_edge_energy_by_less_than_2_percent(scenario, ref, request):
    """The fit size of docs/model.md §3.3: the edge energy on 2000 validation episodes at
    FIT_EPISODES and at twice as many training episodes, bisected to 0.05 dB. (On 500
    episodes the edge itself jumps by 2–3 % when one episode crosses the 0.9 line, even for
    causal's 16 rows, whose table no longer moves: the measure, not the fit, would decide.)"""
    if (ref, scenario) == ("causal-ctx", "strong-inr"):
        request.applymarker(_SHORT)
    cfg = scenario_config(scenario, ALIGNED)
    seeds = episode_seeds(0, 2000, VALIDATION_STREAM)
    e = [feasibility_edge(ref, cfg, seeds, tol=0.05, params={"episodes": n}).result
         .summary["energy_fraction"] for n in (FIT_EPISODES, 2 * FIT_EPISODES)]
    assert abs(e[1] - e[0]) / e[0] < 0.02, e

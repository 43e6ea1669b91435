"""The verdicts of docs/scenarios.md, computed from the judged files (``_protocol``): one info
object per scenario, which the Markdown and the CSV only read.

Per learner the score on a test set is the mean over its judged training seeds of each seed's
mean energy over the test episodes; its interval and every difference's interval cover seeds
and episodes (``analysis._twolevel``), paired on the same episodes. A learner is set against:

- **the bar of its information**: of the classical rules whose information its own covers
  (``envs._information.covers``), the one of least energy *on validation* — chosen before
  any test result is read;
- the fixed bars: const, fbl-la, causal, causal-h and causal-ctx, each marked where it sees
  what the learner does not;
- the genie, the limit.

A verdict needs every planned seed judged, each feasible on validation; otherwise the row
says what is missing. It is stated on the first test set, and checked on the second.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from linkadapt.analysis import REFERENCE_ROLES
from linkadapt.analysis._twolevel import (
    METHOD,
    TwoLevelInterval,
    coverage,
    difference_interval,
    mean_interval,
)
from linkadapt.envs import SCENARIOS, formulation, scenario_config
from linkadapt.envs._information import covers, describe, information
from linkadapt.envs._link import change_period

from ._protocol import REFERENCES, TESTS, Judged

#: Classical rules a learner may be barred by (the genie is the limit, not a rule).
RULES = tuple(r for r in REFERENCES if r != "genie")
#: The fixed bars every learner row shows beside the bar of its information.
FIXED_BARS = REFERENCE_ROLES["verdict-bars"]
FIRST_TEST, SECOND_TEST = tuple(TESTS)


def info_of(j: Judged) -> frozenset:
    return information(*(tuple(a) for a in j.information))


@dataclass
class RefScore:
    judged: Judged
    interval: dict[str, TwoLevelInterval] = field(default_factory=dict)  # test -> over episodes

    @property
    def label(self) -> str:
        return self.judged.label


@dataclass
class Comparison:
    bar: str
    sees_more: bool  # the bar reads something the learner does not see
    diff: dict[str, TwoLevelInterval] = field(default_factory=dict)  # test -> learner − bar

    def verdict(self, test: str = FIRST_TEST) -> str:
        return self.diff[test].verdict if test in self.diff else "—"


@dataclass
class LearnerScore:
    label: str
    information: frozenset
    seeds: list[Judged]
    planned: int
    interval: dict[str, TwoLevelInterval] = field(default_factory=dict)
    same_info_bar: str | None = None
    comparisons: dict[str, Comparison] = field(default_factory=dict)

    @property
    def infeasible_on_validation(self) -> list[int]:
        return [int(j.agent_seed or 0) for j in self.seeds if not j.selected]

    @property
    def settled(self) -> bool:
        """Every planned seed judged and feasible on validation: a verdict can be stated."""
        return len(self.seeds) >= self.planned and not self.infeasible_on_validation

    def test_feasible(self, test: str = FIRST_TEST) -> int:
        return sum(bool(j.tests.get(test, {}).get("feasible")) for j in self.seeds)

    def energies(self, test: str) -> np.ndarray:
        return np.stack([j.energy[test] for j in self.seeds if j.selected])


@dataclass
class ScenarioVerdicts:
    name: str
    meaning: str
    refs: dict[str, RefScore]
    learners: list[LearnerScore]

    @property
    def best(self) -> LearnerScore | None:
        """The settled learner of least mean energy on the first test set."""
        done = [lr for lr in self.learners if lr.settled and FIRST_TEST in lr.interval]
        return min(done, key=lambda lr: lr.interval[FIRST_TEST].point, default=None)


def _ref_score(j: Judged) -> RefScore:
    r = RefScore(j)
    for t, e in j.energy.items():
        r.interval[t] = mean_interval(e[None, :])
    return r


def same_info_bar(info: frozenset, refs: dict[str, RefScore], period: int) -> str | None:
    """Of the rules whose information ``info`` covers, the one of least validation energy
    (feasible on validation)."""
    ok = [r for name, r in refs.items() if name in RULES and r.judged.selected
          and r.judged.validation.get("feasible") and covers(info, info_of(r.judged), period)]
    best = min(ok, key=lambda r: r.judged.validation["energy_fraction"], default=None)
    return best.label if best else None


def _learner_score(label: str, seeds: list[Judged], planned: int,
                   refs: dict[str, RefScore], period: int) -> LearnerScore:
    info = info_of(seeds[0])
    lr = LearnerScore(label, info, sorted(seeds, key=lambda j: j.agent_seed or 0), planned)
    if not any(j.selected for j in seeds) or lr.infeasible_on_validation:
        return lr
    lr.same_info_bar = same_info_bar(info, refs, period)
    bars = ([lr.same_info_bar] if lr.same_info_bar else []) + [
        b for b in FIXED_BARS if b != lr.same_info_bar]
    for t in TESTS:
        x = lr.energies(t)
        if x.shape[0] < 2:
            continue
        lr.interval[t] = mean_interval(x)
        for b in bars:
            if b not in refs or t not in refs[b].judged.energy:
                continue
            c = lr.comparisons.setdefault(
                b, Comparison(b, not covers(info, info_of(refs[b].judged), period)))
            c.diff[t] = difference_interval(x, refs[b].judged.energy[t])
    return lr


def scenario_verdicts(judged: list[Judged], planned: dict[tuple[str, str], int],
                      scenario: str) -> ScenarioVerdicts:
    """One scenario's verdicts from its judged files; ``planned`` (scenario, label) -> seeds
    the plan trains."""
    period = change_period(scenario_config(scenario, formulation("aligned")))
    mine = [j for j in judged if j.scenario == scenario]
    refs = {j.label: _ref_score(j) for j in mine if j.kind == "reference"}
    refs = {k: refs[k] for k in REFERENCES if k in refs}
    by: dict[str, list[Judged]] = {}
    for j in mine:
        if j.kind == "learner":
            by.setdefault(j.label, []).append(j)
    learners = [_learner_score(lab, s, planned.get((scenario, lab), len(s)), refs, period)
                for lab, s in by.items()]
    return ScenarioVerdicts(scenario, SCENARIOS[scenario].meaning, refs, learners)


@dataclass(frozen=True)
class CoverageCheck:
    """The interval method's simulated coverage at the plan's seed count, with seed spreads
    as wide as the widest judged learner's."""

    seeds: int
    seed_sigma: float
    coverage: float
    method: str = METHOD

    @property
    def passes(self) -> bool:
        return self.coverage >= 0.94


def coverage_check(results: list[ScenarioVerdicts], seeds: int = 5,
                   reps: int = 2000) -> CoverageCheck:
    """Coverage of the paired difference interval at ``seeds`` seeds, the seed distribution
    log-normal with the largest log-spread of any settled learner's seed energies (at least
    0.3, the widest committed before this protocol)."""
    spreads = [float(np.log(lr.energies(FIRST_TEST).mean(axis=1)).std(ddof=1))
               for r in results for lr in r.learners if lr.settled and len(lr.seeds) >= 2]
    sigma = max([0.3, *spreads])
    return CoverageCheck(seeds, sigma, coverage(seeds, 1000, sigma, 0.5, reps=reps))


def verdict_rows(results: list[ScenarioVerdicts]) -> list[dict[str, Any]]:
    """One CSV row per judged policy (each seed of a learner): what it saw, what was chosen
    on validation, and its test results on each test set."""
    rows = []
    for r in results:
        items = [(s.judged, None) for s in r.refs.values()] + [
            (j, lr) for lr in r.learners for j in lr.seeds]
        for j, _ in items:
            row: dict[str, Any] = {
                "scenario": r.name, "policy": j.label, "kind": j.kind,
                "agent_seed": j.agent_seed, "study": j.study,
                "information": describe(info_of(j)), "parameter": j.param,
                "chosen_on_validation": j.value,
                "validation_energy": j.validation.get("energy_fraction"),
                "validation_feasible_share": j.validation.get("feasible_episode_fraction")}
            for t in TESTS:
                s = j.tests.get(t, {})
                row[f"{t}_energy"] = s.get("energy_fraction")
                row[f"{t}_feasible_share"] = s.get("feasible_episode_fraction")
                row[f"{t}_f1"] = s.get("f1")
            rows.append(row)
    return rows


#: The columns of docs/scenarios-comparisons.csv (written even when no learner has two seeds).
COMPARISON_COLUMNS = ("scenario", "learner", "learner_information", "seeds", "planned_seeds",
                      "settled", "bar", "its_bar", "bar_sees_more", "test", "difference", "low",
                      "high", "relative", "relative_low", "relative_high", "verdict")


def comparison_rows(results: list[ScenarioVerdicts]) -> list[dict[str, Any]]:
    """One CSV row per (learner, rule, test set): the paired difference learner − rule with
    its interval, absolute and as a share of the rule's energy, and its verdict."""
    rows = []
    for r in results:
        for lr in r.learners:
            for c in lr.comparisons.values():
                for t, d in c.diff.items():
                    base = r.refs[c.bar].interval[t].point
                    rows.append({
                        "scenario": r.name, "learner": lr.label,
                        "learner_information": describe(lr.information),
                        "seeds": len(lr.seeds), "planned_seeds": lr.planned,
                        "settled": lr.settled, "bar": c.bar, "its_bar": c.bar == lr.same_info_bar,
                        "bar_sees_more": c.sees_more, "test": t, "difference": d.point,
                        "low": d.low, "high": d.high, "relative": d.point / base,
                        "relative_low": d.low / base, "relative_high": d.high / base,
                        "verdict": d.verdict if lr.settled else "no verdict yet"})
    return rows


def figure_rows(results: list[ScenarioVerdicts]) -> dict[str, list[Any]]:
    """Per scenario the figure's rows: the genie, the rules, then each learner with an
    interval (mean over its judged seeds), all on the first test set."""
    from linkadapt.analysis._interval_plot import IntervalRow

    out: dict[str, list[Any]] = {}
    for r in results:
        rows = []
        for name, s in r.refs.items():
            iv = s.interval.get(FIRST_TEST)
            if iv is not None:
                rows.append(IntervalRow(name, iv.point, iv.low, iv.high,
                                        "limit" if name == "genie" else "rule"))
        for lr in sorted(r.learners, key=lambda x: x.label):
            iv = lr.interval.get(FIRST_TEST)
            if iv is not None:
                more = "" if lr.settled else f", {len(lr.seeds)}/{lr.planned} seeds"
                rows.append(IntervalRow(f"{lr.label}{more}", iv.point, iv.low, iv.high,
                                        "learner"))
        out[r.name] = rows
    return out

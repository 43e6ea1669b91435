"""The scenario plan's evidence, computed: per scenario its references on the common test
slots and each learner's training seeds, scored and compared (nothing drawn or written).

``scenarios_info`` gives one :class:`ScenarioResult` per scenario; ``_scenarios_doc`` formats
it as docs/scenarios.md and ``analysis.scenario_figure`` draws it, from the same object.

Per (learner, scenario) the score of one training seed is the energy of its judged trial: the
least energy of a feasible trial of that seed's front (its ω1-conditioned agent evaluated at
``SCENARIO_TRIALS`` ω1 points), i.e. the seed's feasibility edge. A seed with no feasible
trial has no edge; its learner then gets no interval (a flattering interval over the feasible
seeds alone would hide it), and the table says how many seeds reached feasibility.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from optuna.trial import TrialState

from linkadapt.analysis import (
    REFERENCE_ROLES,
    SeedComparison,
    compare_seeds,
    hypervolume_seeds,
    poi_interval,
    reference_verdict,
    seed_interval,
)
from linkadapt.envs import SCENARIOS, ScenarioConfig, episode_seeds, formulation, scenario_config
from linkadapt.study.core import LinkadaptError
from linkadapt.study.storage import open_studies

from ._agent_edge import conditioned_edge
from ._judge import RefRow, judged_trial, reference_rows, trial_row, verdict
from ._plan import (
    CHEAPER_TWINS,
    MEMORYLESS_VERSIONS,
    SCENARIO_ORDER,
    SCENARIO_SEEDS,
    has_plan_setup,
    seed_plans,
)

#: The references shown on each scenario: the limit, the two classical bars, the history bar
#: (causal-h: causal with one bit of its own pilot history, the bar of a learner with memory)
#: and const.
REFS = REFERENCE_ROLES["judged"]
#: Bootstrap settings (one seed: the same evidence gives the same intervals).
N_RESAMPLES = 10_000
BOOT_SEED = 0


@dataclass
class SeedScore:
    study: str
    agent_seed: int
    trials: int
    feasible_trials: int
    judged: dict[str, Any] | None  # its judged trial (None: the study has no complete trial)
    cpu_seconds: float = 0.0  # its agent's training plus every trial's evaluation (wall, 1 core)
    bisected: dict[str, Any] | None = None  # a conditioned agent's ω1-bisected edge point

    @property
    def edge(self) -> float | None:
        """The seed's edge energy: the least of its feasible trials and of its agent's
        ω1-bisected edge (``_agent_edge``); None when nothing of it is feasible."""
        j = self.judged
        e = [float(j["energy_fraction"])] if j and j["feasible"] else []
        if self.bisected is not None:
            e.append(float(self.bisected["energy_fraction"]))
        return min(e) if e else None


@dataclass
class LearnerResult:
    algo: str
    seeds: list[SeedScore]
    iqm: Any = None  # SeedInterval when every seed has an edge (≥ 2 seeds), else None
    mean: Any = None
    poi: dict[str, Any] = field(default_factory=dict)  # bar -> PoiInterval
    verdicts: dict[str, str] = field(default_factory=dict)  # bar -> better/tie/worse (IQM)
    fails: list[str] = field(default_factory=list)  # the four rules the best seed fails
    hv: Any = None  # HypervolumeSeeds in the box bounded by const's edge (≥ 2 seeds)
    planned: int = SCENARIO_SEEDS  # seeds the plan trains (verdicts wait for all of them)

    @property
    def edges(self) -> np.ndarray:
        return np.array([s.edge for s in self.seeds if s.edge is not None], dtype=float)

    @property
    def all_feasible(self) -> bool:
        return bool(self.seeds) and all(s.edge is not None for s in self.seeds)

    @property
    def preliminary(self) -> bool:
        """Fewer seeds than planned: intervals are shown, verdicts withheld (with two seeds a
        percentile interval lies inside their range, so it says little)."""
        return len(self.seeds) < self.planned


@dataclass
class ScenarioResult:
    name: str
    meaning: str
    test_episodes: int
    episode_slots: int
    refs: dict[str, RefRow]
    learners: list[LearnerResult]
    pairs: list[tuple[str, str, Any]] = field(default_factory=list)  # (a, b, SeedComparison)
    points: list[dict[str, Any]] = field(default_factory=list)  # every trial, for the figure
    unstarted: dict[str, int] = field(default_factory=dict)  # planned, no seed landed: seeds

    def bar(self, name: str) -> float | None:
        r = self.refs.get(name)
        return float(r.summary["energy_fraction"]) if r else None

    @property
    def winners(self) -> list[str]:
        """Learners whose whole IQM interval lies below both fbl-la and causal, and whose best
        seed counts by the four rules."""
        return [lr.algo for lr in self.learners
                if lr.verdicts.get("fbl-la") == "better" and lr.verdicts.get("causal") == "better"
                and not lr.fails and not lr.preliminary]


    @property
    def best_settled(self) -> LearnerResult | None:
        """The learner of least IQM among those whose planned seeds have all landed, each
        feasible (None when none has an interval yet): the scenario's answer so far."""
        done = [lr for lr in self.learners if not lr.preliminary and lr.iqm is not None]
        return min(done, key=lambda lr: lr.iqm.point, default=None)


def hv_box(refs: dict[str, RefRow]) -> tuple[float, float] | None:
    """The hypervolume box: bounded by const's edge (f1, energy), the trade-offs better than
    the best constant action in both objectives; None when const is feasible nowhere."""
    c = refs.get("const")
    return (float(c.summary["f1"]), float(c.summary["energy_fraction"])) if c else None


def _learner(algo: str, scores: list[SeedScore], refs: dict[str, RefRow],
             planned: int = SCENARIO_SEEDS) -> LearnerResult:
    lr = LearnerResult(algo, scores, planned=planned)
    best = judged_trial([s.judged for s in scores if s.judged])
    if best is not None:
        lr.fails = verdict(best, refs)
    e = lr.edges
    if not lr.all_feasible or e.size < 2:
        return lr
    kw = dict(rng=BOOT_SEED, n_resamples=N_RESAMPLES)
    lr.iqm = seed_interval({"edge": e}, "iqm", **kw)
    lr.mean = seed_interval({"edge": e}, "mean", **kw)
    for bar in REFERENCE_ROLES["classical"]:
        if bar not in refs:
            continue
        v = float(refs[bar].summary["energy_fraction"])
        lr.verdicts[bar] = reference_verdict(lr.iqm, v, better="lower")
        # a deterministic reference on the same slots: every resample of it is the value
        lr.poi[bar] = poi_interval({"edge": e}, {"edge": np.array([v, v])}, better="lower",
                                   **kw)
    return lr


def scenario_result(storage_url: str, scenario: str, results: str = "") -> ScenarioResult:
    """One scenario of the plan: its references and every seed study found in the storage."""
    cfg = scenario_config(scenario, formulation("aligned"))
    # (learner label, config): the label names the learner (sac, sac-sbx, sac-h11, ...)
    planned = [(p.label.split("/")[0], p.config) for p in seed_plans(storage_url,
                                                                      results or "results")
               if p.label.split("/")[1] == scenario]
    opened = {ls.name: ls for ls in open_studies(storage_url,
                                                 [c.study_name for _, c in planned],
                                                 missing_ok=True)}
    test_episodes = 1000
    per_algo: dict[str, list[SeedScore]] = {}
    counts: dict[str, int] = {}
    for label, _ in planned:
        per_algo.setdefault(label, [])
        counts[label] = counts.get(label, 0) + 1
    points: list[dict[str, Any]] = []
    for algo, c in planned:
        i, name = c.agent_seed, c.study_name
        ls = opened.get(name)
        if ls is None:
            continue
        m = ls.meta
        if not has_plan_setup(m, c):
            raise LinkadaptError(f"study '{name}' is not the plan's ({algo}, {c.agent}, "
                                 f"scenario {scenario}, aligned, study seed 0, agent seed {i}); "
                                 "rename it")
        every = ls.study.get_trials(deepcopy=False)
        rows = [trial_row(t, name, storage_url, results or None) for t in every
                if t.state == TrialState.COMPLETE]
        pending = any(t.state in (TrialState.RUNNING, TrialState.WAITING) for t in every)
        stopped = not pending and any(t.state == TrialState.FAIL for t in every)
        if len(rows) < c.target and not stopped:
            continue  # still being evaluated (or its agent still training): not landed yet
        n = int(m["preset"]["test_episodes"])
        if points and n != test_episodes:
            raise LinkadaptError(f"study '{name}' tests on {n} episodes, the others of "
                                 f"{scenario} on {test_episodes}: its seeds are not comparable")
        test_episodes = n
        if not rows:  # every trial failed: a seed that reached no edge, never left out
            per_algo[algo].append(SeedScore(name, i, len(every), 0, None))
            points.append({"algo": algo, "seed": i, "energy_fraction": np.nan, "f1": np.nan,
                           "feasible": False})
            continue
        cpu = float(rows[0].get("shared_agent_seconds") or 0.0) + sum(
            float(r.get("wall_seconds") or 0.0) for r in rows)
        edge = conditioned_edge(ls.study, rows, ScenarioConfig.from_dict(m["scenario"]),
                                episode_seeds(int(m["seed"]), n))
        per_algo[algo].append(SeedScore(name, i, len(rows), sum(r["feasible"] for r in rows),
                                        judged_trial(rows), cpu, edge))
        if edge is not None:
            points.append({"algo": algo, "seed": i, "energy_fraction": edge["energy_fraction"],
                           "f1": edge["f1"], "feasible": True})
        points += [{"algo": algo, "seed": i, "energy_fraction": r["energy_fraction"],
                    "f1": r["f1"], "feasible": r["feasible"]} for r in rows]
    # No seed trained yet: no test slots to measure the bars on (and nothing to compare).
    refs = reference_rows(cfg, episode_seeds(0, test_episodes), REFS) if points else {}
    learners = [_learner(a, s, refs, counts[a]) for a, s in per_algo.items() if s]
    box = hv_box(refs)
    for lr in learners:
        if box is not None and len(lr.seeds) >= 2:
            fronts = [np.array([(p["f1"], p["energy_fraction"]) for p in points
                                if p["algo"] == lr.algo and p["seed"] == s.agent_seed
                                and p["feasible"]], dtype=float).reshape(-1, 2)
                      for s in lr.seeds]
            lr.hv = hypervolume_seeds(fronts, box, rng=BOOT_SEED, n_resamples=N_RESAMPLES)
    res = ScenarioResult(scenario, SCENARIOS[scenario].meaning, test_episodes,
                         cfg.episode_slots, refs, learners, points=points,
                         unstarted={a: counts[a] for a, s in per_algo.items() if not s})
    done = [lr for lr in learners if lr.iqm is not None]
    for k, a in enumerate(done):
        for b in done[k + 1:]:
            res.pairs.append((a.algo, b.algo, compare_seeds(
                {"edge": a.edges}, {"edge": b.edges}, better="lower", rng=BOOT_SEED,
                n_resamples=N_RESAMPLES)))
    return res


@dataclass(frozen=True)
class MemoryCheck:
    """Issue 19's no-loss check on one scenario: a learner with history against its
    memoryless version (``MEMORYLESS_VERSIONS``), both on that scenario's common test slots.
    ``comparison`` is the history learner's (X's), None unless both have an interval;
    ``stand_in`` says the memoryless version is an adopted twin of the first one (fewer slots),
    not that learner itself."""

    scenario: str
    learner: LearnerResult
    memoryless: LearnerResult
    stand_in: bool = False
    comparison: SeedComparison | None = None

    @property
    def preliminary(self) -> bool:
        return self.learner.preliminary or self.memoryless.preliminary

    @property
    def status(self) -> str:
        """"waiting" while a planned seed of either has not landed; once all have:
        "never feasible" (a history seed reached no edge: a loss the intervals cannot show),
        "memoryless never feasible", "no interval" (fewer than 2 seeds planned), or, from the
        two 95 % intervals, "loss" (wholly above), "gain" (wholly below) or "tie"."""
        if self.preliminary:
            return "waiting"
        if not self.learner.all_feasible:
            return "never feasible"
        if not self.memoryless.all_feasible:
            return "memoryless never feasible"
        return self.change or "no interval"

    @property
    def change(self) -> str | None:
        """What history changed by the two intervals, settled or not: "loss", "tie" or
        "gain"; None without both intervals."""
        if self.comparison is None:
            return None
        return {"worse": "loss", "better": "gain"}.get(self.comparison.verdict, "tie")


#: The order a learner's scenarios are told in, worst first; "unchecked": no memoryless
#: version is planned there.
MEMORY_STATUSES = ("loss", "never feasible", "tie", "gain", "memoryless never feasible",
                   "no interval", "waiting", "unchecked")


@dataclass(frozen=True)
class MemoryStatus:
    """One learner with history across the suite: status -> the scenarios in it, over every
    scenario it is planned on (landed or not)."""

    label: str
    scenarios: dict[str, list[str]]

    @property
    def no_loss_anywhere(self) -> bool:
        """Every scenario it is planned on settled as a tie or a gain (none still waiting,
        none unchecked, no seed never feasible)."""
        return bool(self.scenarios) and set(self.scenarios) <= {"tie", "gain"}


def _planned_here(r: ScenarioResult) -> set[str]:
    return {lr.algo for lr in r.learners} | set(r.unstarted)


def memory_checks(results: list[ScenarioResult]) -> list[MemoryCheck]:
    """Every (history learner, scenario) both sides have landed on, against the first of its
    memoryless versions *planned* there (landed or not, so a check never switches baseline
    when a seed lands); learner order, then scenario order. Each comparison is its own
    bootstrap with the doc's settings (the pairs of ``ScenarioResult`` hold the same, in
    either order)."""
    out = []
    for label, versions in MEMORYLESS_VERSIONS.items():
        for r in results:
            by = {lr.algo: lr for lr in r.learners}
            base = next((v for v in versions if v in _planned_here(r)), None)
            if label not in by or base not in by:
                continue
            lr, ml = by[label], by[base]
            cmp = None
            if lr.iqm is not None and ml.iqm is not None:
                cmp = compare_seeds({"edge": lr.edges}, {"edge": ml.edges}, better="lower",
                                    rng=BOOT_SEED, n_resamples=N_RESAMPLES)
            out.append(MemoryCheck(r.name, lr, ml, base != versions[0], cmp))
    return out


def memory_status(results: list[ScenarioResult],
                  checks: list[MemoryCheck]) -> list[MemoryStatus]:
    """Each learner of ``MEMORYLESS_VERSIONS`` planned on some scenario of ``results``: where
    its check is settled (and how), waiting for seeds of either side, or impossible (no
    memoryless version planned)."""
    out = []
    for label, versions in MEMORYLESS_VERSIONS.items():
        mine = {c.scenario: c for c in checks if c.learner.algo == label}
        where: dict[str, list[str]] = {}
        for r in results:
            planned = _planned_here(r)
            if label not in planned:
                continue
            c = mine.get(r.name)
            st = (c.status if c is not None else
                  "waiting" if any(v in planned for v in versions) else "unchecked")
            where.setdefault(st, []).append(r.name)
        if where:
            out.append(MemoryStatus(label, {k: where[k] for k in MEMORY_STATUSES
                                            if k in where}))
    return out


Progress = Callable[[int, int, str], None]


def scenarios_info(storage_url: str, scenarios: tuple[str, ...] = SCENARIO_ORDER,
                   progress: Progress | None = None) -> list[ScenarioResult]:
    """Every scenario's result; ``progress(step, steps, what)`` before each."""
    out = []
    for i, name in enumerate(scenarios):
        if progress is not None:
            progress(i, len(scenarios), f"scenario {name}: references and seeds")
        out.append(scenario_result(storage_url, name))
    return out


# ---- rendering ----------------------------------------------------------------------------

def judged_models(results: list[ScenarioResult]) -> dict[str, str]:
    """The artifact folder of each learner's judged trial per trained scenario (its best
    feasible seed) → the table it goes to in the robustness section, named after the learner
    (``sac-sbx-log-h10f``, not its algorithm) and saying it is a best of the seeds; each of
    the learner's training scenarios is one row of it."""
    out = {}
    for r in results:
        for lr in r.learners:
            best = judged_trial([s.judged for s in lr.seeds if s.judged])
            if best is not None and best["feasible"] and best.get("artifact_dir"):
                out[str(best["artifact_dir"])] = (
                    f"{lr.algo} (best seed of each training scenario)")
    return out


def cheapest_twin(algo: str, cost: dict[str, float]) -> str | None:
    """The cheapest measured learner that stands in for ``algo`` through ``CHEAPER_TWINS``
    (a twin of a twin too: sac -> sac-sbx -> sac-sbx-100k); None if no twin is measured."""
    found = [t for t in CHEAPER_TWINS if t in cost and _stands_for(t, algo)]
    return min(found, key=lambda t: cost[t], default=None)


def _stands_for(twin: str, algo: str) -> bool:
    while twin in CHEAPER_TWINS:
        twin = CHEAPER_TWINS[twin][0]
        if twin == algo:
            return True
    return False


def seed_rows(results: list[ScenarioResult]) -> list[dict[str, Any]]:
    """One row per (scenario, learner, seed) and per reference: the CSV beside the Markdown."""
    rows: list[dict[str, Any]] = []
    for r in results:
        for lr in r.learners:
            for s in lr.seeds:
                j = s.judged or {}
                rows.append({"scenario": r.name, "policy": lr.algo, "agent_seed": s.agent_seed,
                             "study": s.study, "trials": s.trials,
                             "cpu_seconds": round(s.cpu_seconds, 1),
                             "feasible_trials": s.feasible_trials,
                             "edge_energy": s.edge, "judged_trial": j.get("number"),
                             "w1": j.get("w1"), "f1": j.get("f1"),
                             "feasible_episodes": j.get("feasible_episode_fraction"),
                             "obs_dependence_db": j.get("obs_dependence_db")})
        for name, ref in r.refs.items():
            sm = ref.summary
            rows.append({"scenario": r.name, "policy": name, "agent_seed": None,
                         "study": None, "trials": None, "feasible_trials": None,
                         "edge_energy": sm["energy_fraction"], "judged_trial": None,
                         "w1": None, "f1": sm["f1"],
                         "feasible_episodes": sm["feasible_episode_fraction"],
                         "obs_dependence_db": None, "parameter": ref.param})
    return rows

"""docs/scenarios.md: where does learning pay? The scenario plan's seeds, per scenario, beside
fbl-la, ``causal`` and the genie on that scenario's common test slots.

``scenarios_info`` computes everything (one :class:`ScenarioResult` per scenario, nothing
drawn); ``scenarios_markdown`` formats it and ``analysis.scenario_figure`` draws it, from the
same object.

Per (learner, scenario) the score of one training seed is the energy of its judged trial: the
least energy of a feasible trial of that seed's front (its ω1-conditioned agent evaluated at
``SCENARIO_TRIALS`` ω1 points), i.e. the seed's feasibility edge. A seed with no feasible
trial has no edge; its learner then gets no interval (a flattering interval over the feasible
seeds alone would hide it), and the table says how many seeds reached feasibility.
"""

from __future__ import annotations

import datetime
import os
import platform
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from optuna.trial import TrialState

from linkadapt.analysis import (
    compare_seeds,
    hypervolume_2d,
    hypervolume_seeds,
    poi_interval,
    reference_verdict,
    seed_interval,
)
from linkadapt.envs import SCENARIOS, ScenarioConfig, episode_seeds, formulation, scenario_config
from linkadapt.study.core import LinkadaptError
from linkadapt.study.storage import open_studies

from ._agent_edge import W1_TOL, conditioned_edge
from ._judge import DEPENDENCE_DB, RefRow, judged_trial, reference_rows, trial_row, verdict
from ._judge import fmt_fixed as _f
from ._plan import (
    CHEAPER_TWINS,
    OTHER_SEEDS,
    QL_TRAIN_EPISODES,
    SCENARIO_ORDER,
    SCENARIO_SEEDS,
    SCENARIO_TRIALS,
    has_plan_setup,
    seed_plans,
)

#: The references shown on each scenario: the limit, the two classical bars, the history bar
#: (causal-h: causal with one bit of its own pilot history, the bar of a learner with memory)
#: and const.
REFS = ("genie", "fbl-la", "causal", "causal-h", "const")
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


def answer(r: ScenarioResult) -> str:
    """The scenario's answer in one line, drawn from the learners whose planned seeds have
    all landed; the learners still landing (none of their seeds yet, too) are named, since
    one of them may change it."""
    if not r.learners:
        return "not trained yet"
    pending = [f"{lr.algo} {len(lr.seeds)}/{lr.planned}" for lr in r.learners
               if lr.preliminary] + [f"{a} 0/{n}" for a, n in r.unstarted.items()]
    landing = f"; still landing: {', '.join(pending)}" if pending else ""
    best = r.best_settled
    if best is None:
        never = [lr.algo for lr in r.learners if not lr.preliminary]
        if not never:
            return f"not answered yet (preliminary: {', '.join(pending)})"
        return (f"no{', so far' if pending else ''} (no settled learner has every seed "
                f"feasible: {', '.join(never)}){landing}")
    settled = sum(not lr.preliminary for lr in r.learners)
    bars = [b for b in ("fbl-la", "causal", "causal-h") if b in best.verdicts]
    ratios = ", ".join(f"{best.iqm.point / v:.2f}× {b}" for b in bars
                       if (v := r.bar(b)))
    said = "; ".join(_said(best.verdicts[b], b) for b in bars)
    head = (f"yes: {', '.join(r.winners)}" if r.winners else
            "no" if not pending else "no, so far")
    return (f"{head} (best of {settled} settled learner{'s' if settled != 1 else ''}: "
            f"{best.algo}, edge energy IQM {_iv(best.iqm)}, {ratios}: {said}"
            f"{'; its best seed fails: ' + ', '.join(best.fails) if best.fails else ''})"
            f"{landing}")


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
    for bar in ("fbl-la", "causal", "causal-h"):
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

def _iv(iv: Any) -> str:
    return f"{iv.point:.4f} [{iv.low:.4f}, {iv.high:.4f}]" if iv is not None else "–"


def _poi(p: Any) -> str:
    return f"{p.point:.2f} [{p.low:.2f}, {p.high:.2f}]" if p is not None else "–"


def _said(v: str | None, bar: str) -> str:
    return {"better": f"beats {bar}", "worse": f"loses to {bar}",
            "tie": f"ties {bar}"}.get(v or "", f"no interval against {bar}")


def backend_checks(r: ScenarioResult) -> list[str]:
    """The adoption test of each cheaper twin (``CHEAPER_TWINS``: the SBX backend, fewer
    training slots) with its learner on this scenario (each ≥ 2 seeds): does the twin's IQM lie
    inside the learner's 95 % interval (learns as well), below it (better) or above it
    (worse)?"""
    by = {lr.algo: lr for lr in r.learners}
    out = []
    for lr in r.learners:
        base, kind, what = CHEAPER_TWINS.get(lr.algo, (None, "", ""))
        twin = by.get(base) if base else None
        if twin is None or lr.iqm is None or twin.iqm is None:
            continue
        x, iv = lr.iqm.point, twin.iqm
        where = ("inside" if iv.low <= x <= iv.high else "below" if x < iv.low else "above")
        meaning = {"inside": "as well", "below": "better", "above": "worse"}[where]
        partial = "" if len(lr.seeds) >= lr.planned and len(twin.seeds) >= twin.planned else \
            " (preliminary: not every planned seed has landed)"
        out.append(f"{kind} check: {lr.algo} IQM {x:.4f} ({len(lr.seeds)} seeds) lies {where} "
                   f"{twin.algo}'s 95 % interval [{iv.low:.4f}, {iv.high:.4f}] "
                   f"({len(twin.seeds)} seeds): {what} learn{'s' if kind == 'Backend' else ''} "
                   f"{meaning} here{partial}.")
    return out


def scenario_section(r: ScenarioResult, figure: str | None = None) -> list[str]:
    fbl, causal, genie = r.bar("fbl-la"), r.bar("causal"), r.bar("genie")
    lines = [f"## {r.name}: {r.meaning}", ""]
    if not r.learners:
        return [*lines, "No seed of this scenario has been trained yet.", ""]
    if r.winners:
        lines.append(f"**Yes: {', '.join(r.winners)} beat{'s' if len(r.winners) == 1 else ''} "
                     "both fbl-la and `causal` with 95 % confidence.**")
    elif all(lr.preliminary for lr in r.learners):
        lines.append("**Not answered yet: no learner has all its planned seeds here; the "
                     "intervals below are preliminary and no verdict is drawn.**")
    elif any(lr.preliminary for lr in r.learners) or r.unstarted:
        lines.append("**No learner whose planned seeds have all landed beats both fbl-la and "
                     "`causal` with 95 % confidence here; the learners marked preliminary may "
                     "still change that.**")
    else:
        lines.append("**No learner beats both fbl-la and `causal` with 95 % confidence here.**")
    if not all(lr.preliminary for lr in r.learners):
        lines += ["", f"Answer: {answer(r)}."]
    lines += ["", "| policy | seeds (feasible) | edge energy IQM [95 % CI] | mean [95 % CI] | "
              "× fbl-la (IQM) | × causal (IQM) | P(better than fbl-la) | P(better than causal) "
              "| P(better than causal-h) | verdict |", "|---|---|---|---|---|---|---|---|---|---|"]
    for lr in r.learners:
        n, k = len(lr.seeds), len(lr.edges)
        point = lr.iqm.point if lr.iqm is not None else (float(lr.edges[0]) if k == 1 == n
                                                          else None)
        x_fbl = f"{point / fbl:.2f}" if point is not None and fbl else "–"
        x_c = f"{point / causal:.2f}" if point is not None and causal else "–"
        shown = _iv(lr.iqm) if lr.iqm is not None else (
            f"{point:.4f} (one seed: no interval)" if point is not None else "–")
        words = ("; ".join(_said(lr.verdicts.get(b), b) for b in ("fbl-la", "causal")
                           + (("causal-h",) if "causal-h" in lr.verdicts else ()))
                 if lr.iqm is not None else
                 ("needs ≥ 2 seeds" if n < 2 else f"{n - k} of {n} seeds never feasible"))
        if lr.preliminary and lr.iqm is not None:
            words = f"preliminary ({n} of {lr.planned} seeds): {words}"
        if lr.fails:
            words += "; best seed fails: " + ", ".join(lr.fails)
        lines.append(f"| {lr.algo} | {n} ({k}) | {shown} | {_iv(lr.mean)} | {x_fbl} | "
                     f"{x_c} | {_poi(lr.poi.get('fbl-la'))} | {_poi(lr.poi.get('causal'))} | "
                     f"{_poi(lr.poi.get('causal-h'))} | {words} |")
    for name in REFS:
        ref = r.refs.get(name)
        if ref is None:
            lines.append(f"| {name} | – | feasible nowhere in its range | | | | | | | |")
            continue
        e = float(ref.summary["energy_fraction"])
        lines.append(f"| {name}{f' ({ref.param})' if ref.param else ''} | deterministic | "
                     f"{_f(e)} | | {e / fbl:.2f} | {e / causal:.2f} | | | | "
                     f"{'the limit (not causal)' if name == 'genie' else 'reference'} |"
                     if fbl and causal else f"| {name} | deterministic | {_f(e)} | | | | | | | |")
    per_seed = ", ".join(f"{lr.algo}: " + " ".join(
        "–" if s.edge is None else f"{s.edge:.4f}" for s in lr.seeds) for lr in r.learners)
    lines += ["", f"Per-seed edge energies (agent seeds 0, 1, …): {per_seed}."]
    box = hv_box(r.refs)
    if box is not None and any(lr.hv is not None for lr in r.learners):
        refs_hv = ", ".join(
            f"{n} {hypervolume_2d([(x.summary['f1'], x.summary['energy_fraction'])], box):.2e}"
            for n, x in r.refs.items() if n in ("fbl-la", "causal", "genie"))
        hvs = "; ".join(f"{lr.algo} IQM {lr.hv.iqm.point:.2e} [{lr.hv.iqm.low:.2e}, "
                        f"{lr.hv.iqm.high:.2e}]" for lr in r.learners if lr.hv is not None)
        lines.append(f"Hypervolume of each seed's feasible front in the box bounded by const's "
                     f"edge (f1 {box[0]:.2e}, energy {box[1]:.4f}; higher is better; 95 % "
                     f"interval over seeds): {hvs}; single points for comparison: {refs_hv}.")
    for a, b, c in r.pairs:
        lines.append(f"{a} against {b}: {c.verdict} on the IQM "
                     f"({_iv(c.x)} vs {_iv(c.y)}), P({a} better) = {_poi(c.poi)}.")
    lines += backend_checks(r)
    if genie and causal:
        lines.append(f"The genie sits at {genie / causal:.2f}× `causal`: the room left to any "
                     "policy that sees more than the last pilot.")
    hist = r.bar("causal-h")
    if hist and causal:
        lines.append(f"`causal-h`, the same rule with one bit of its own pilot history (did "
                     f"the pilot change one period ago?), sits at {hist / causal:.2f}× "
                     "`causal`: what memory buys a classical rule, the bar a learner with "
                     "history must clear.")
    if figure:
        lines += ["", f"![{r.name}]({figure})"]
    return [*lines, ""]


def scenarios_markdown(results: list[ScenarioResult], storage: str,
                       figures: dict[str, str] | None = None) -> str:
    figures = figures or {}
    seeds = [s for r in results for lr in r.learners for s in lr.seeds]
    cpu_h = sum(s.cpu_seconds for s in seeds) / 3600
    planned = len(seed_plans(storage, "results"))
    head = [
        "# Where does learning pay? The scenario suite",
        "",
        "Generated by `linkadapt results --plan scenarios` from the studies of `linkadapt "
        f"evidence --plan scenarios` (storage `{storage}`), {datetime.date.today().isoformat()},"
        f" on {platform.machine()} with {os.cpu_count()} cores. Do not edit.",
        "",
        "Each SB3 learner trains one ω1-conditioned agent per training seed (`--agent-seed`; "
        f"SAC and DDPG {SCENARIO_SEEDS} seeds on block and ar1-100, TD3, PPO and A2C "
        f"{OTHER_SEEDS} there, DDPG {SCENARIO_SEEDS} on the other four), 200,000 slots each "
        "under the aligned "
        f"formulation; its front is the agent evaluated at {SCENARIO_TRIALS} ω1 points. QL, "
        f"which has no conditioned mode, trains {SCENARIO_TRIALS} trials over sampled ω1 per "
        f"seed ({OTHER_SEEDS} seeds), "
        f"{QL_TRAIN_EPISODES * formulation('aligned').episode_slots:,} slots each, the fair "
        "tabular learner of `--space aligned` (docs/model.md). `sac-sbx` and `ddpg-sbx` are "
        "the same learners on the "
        "JAX backend (`--backend sbx`, `--plan backends`); `sac-h11` is SAC observing the last "
        "11 pilots (`obs_history=11`), `sac-sbx-h10f` SAC (SBX) on 10 pilots and causal-h's "
        "context bit (`obs_change_flag`), `sac-sbx-flag` on that bit alone, "
        "`sac-sbx-log-h10f` the same as `sac-sbx-h10f` but trained over log-uniform ω1 and "
        "observing log ω1 (`--w1-scale log`), and `ppo-lstm` "
        "sb3-contrib's RecurrentPPO, the learners "
        f"with memory (`--plan history`, {SCENARIO_SEEDS} seeds on block and ar1-500, "
        "`sac-sbx-log-h10f` on every scenario: does memory ever cost it?); `sac-sbx-100k` is "
        "`sac-sbx` trained on half the slots, 100,000 (`--plan slots`), whether the suite's "
        f"budget can halve (the budget check below); SAC's {SCENARIO_SEEDS} seeds on the other "
        "four scenarios train as `sac-sbx-100k`. `sac-sbx-50k` is it on half its slots again "
        "and `sac-sbx-50k-utd2` the same with two updates a slot (as many updates as "
        "`sac-sbx-100k`, half the slots): each is checked against `sac-sbx-100k`. "
        "A learner gets a verdict once all its planned seeds have "
        "landed; before that its interval is marked preliminary, and a scenario's answer is "
        "drawn from the settled learners alone. A seed's score is the "
        "energy of its least-energy feasible point (its feasibility edge): for a conditioned "
        "agent, the least of its trials and of a bisection of its ω1 to "
        f"{W1_TOL:g} between its cheapest feasible trial and the next infeasible ω1 below it, "
        "on the same test slots, as the references' parameters are bisected (sampled ω1 "
        "points can leave an agent's edge between them). All seeds and all "
        "references of a scenario face the same 1000 × 500 unseen test slots (study seed 0). "
        "Intervals: 95 % stratified bootstrap over seeds (scipy, "
        f"{N_RESAMPLES:,} resamples, seed {BOOT_SEED}); IQM = interquartile mean. A learner "
        "beats a bar only when its whole IQM interval lies below the bar's energy; an interval "
        "containing it is a tie. P(better) is the probability of improvement with its interval.",
        "",
        "`causal` is the best stationary policy that sees what the learners see (the last "
        "pilot), fitted on training episodes only (docs/model.md); fbl-la and const are at "
        "their feasibility edges on the same test slots. A learner counts only if its best "
        "seed is also feasible, beats `const` and fbl-la, and its power moves by more than "
        f"{DEPENDENCE_DB:g} dB across the deciles of what it observes.",
        "",
        f"Trained so far: {len(seeds)} of {planned} planned seed studies, {cpu_h:.1f} "
        "core-hours (each agent's training plus its trials' evaluations, one core each). "
        "`linkadapt evidence --plan scenarios|backends|history|slots --part K/N` resumes "
        "each plan (`--list` shows what it has left); this file is regenerated from whatever "
        "has landed.",
        "",
        "| scenario | answer |",
        "|---|---|",
    ]
    head += [f"| {r.name} | {answer(r)} |" for r in results]
    body = [line for r in results for line in scenario_section(r, figures.get(r.name))]
    return "\n".join([*head, "", *body])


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


def robustness_section(cells: list[Any], episodes: int) -> list[str]:
    from ._robustness import matrix_markdown

    if not cells:
        return []
    return ["## Robustness: chosen on one scenario, run unchanged on every other", "",
            "Each learner's best seed on its training scenario (a best of the seeds trained so "
            "far, not a typical seed), and fbl-la, `causal` and `causal-h` at their edges on "
            "the training scenario (the causal tables fitted there), each run on every "
            "scenario's first "
            f"{episodes} test episodes; a cell is energy / feasible share, infeasible cells in "
            "bold. `linkadapt robustness` computes the same cells for any policy.", "",
            matrix_markdown(cells)]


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


def plan_section(results: list[ScenarioResult], storage: str) -> list[str]:
    """What the plan has cost and what it will: per learner, the measured core-seconds of a
    seed study (its agent's training and its trials' evaluations) and the studies left; then
    the same plan with each learner at its cheapest measured twin (SBX, fewer slots), the
    projection the twins' checks decide on."""
    plan = seed_plans(storage, "results")
    done: dict[str, list[float]] = {}
    for r in results:
        for lr in r.learners:
            done.setdefault(lr.algo, []).extend(s.cpu_seconds for s in lr.seeds if s.cpu_seconds)
    landed = {s.study for r in results for lr in r.learners for s in lr.seeds}
    cost = {a: sum(x) / len(x) / 3600 for a, x in done.items() if x}
    lines = ["## The plan's cost", "",
             "Core-seconds per seed study as measured here, on a 2-core machine running both "
             "plan shares and other work (not an idle figure); the projection multiplies the "
             "mean by the studies still to run. The last columns run each learner's studies "
             "left as its cheapest measured twin instead (the SBX backend, fewer training "
             "slots), the twins' own studies left included: what the plan costs once the "
             "backend and budget checks above allow the twin.", "",
             "| learner | studies landed | planned | core-hours per study (mean) | "
             "projected core-hours left | cheapest twin (core-hours per study) | "
             "projected on the twin |", "|---|---|---|---|---|---|---|"]
    before = after = 0.0
    unmeasured: list[str] = []  # no cost of its own: left out of the planned total
    unknown: list[str] = []  # neither its own nor a twin's: left out of both
    for algo in dict.fromkeys(p.label.split("/")[0] for p in plan):
        planned = [p for p in plan if p.label.split("/")[0] == algo]
        left = sum(p.config.study_name not in landed for p in planned)
        mean = cost.get(algo)
        twin = cheapest_twin(algo, cost)
        if twin is not None and mean is not None and cost[twin] >= mean:
            twin = None  # a dearer twin is no saving: the learner stays itself
        on_twin = cost[twin] if twin else mean
        if mean is None and left:
            unmeasured.append(algo)
        if on_twin is None and left:
            unknown.append(algo)
        before += (mean or 0.0) * left
        after += (on_twin or 0.0) * left
        lines.append(
            f"| {algo} | {len(planned) - left} | {len(planned)} | "
            f"{f'{mean:.2f}' if mean is not None else '–'} | "
            f"{f'{mean * left:.1f}' if mean is not None else 'not measured yet'} | "
            f"{f'{twin} ({cost[twin]:.2f})' if twin else '–'} | "
            f"{f'{on_twin * left:.1f}' if on_twin is not None else 'not measured yet'} |")
    def _rest(names: list[str]) -> str:
        return f" ({', '.join(names)}: not measured yet, not counted)" if names else ""

    lines += ["", f"Left, for the learners measured{_rest(unmeasured)}: {before:.1f} "
              f"core-hours, about {before / 2:.1f} h on 2 cores, as planned. With each learner "
              f"on its cheapest measured twin{_rest(unknown)}: {after:.1f} core-hours, about "
              f"{after / 2:.1f} h on 2 cores.", ""]
    return lines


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


def write_scenarios(storage_url: str, out: str = "docs/scenarios.md",
                    img_dir: str | None = None,
                    scenarios: tuple[str, ...] = SCENARIO_ORDER,
                    robustness_episodes: int = 0,
                    progress: Progress | None = None) -> list[ScenarioResult]:
    """docs/scenarios.md, its CSV (same stem) and one Pareto figure per scenario; with
    ``robustness_episodes`` > 0 also the robustness matrix of the judged policies.
    ``progress(step, steps, what)`` is called before each scenario, then before each policy of
    the matrix (a second count, its ``what`` starting with "robustness")."""
    import pandas as pd

    from linkadapt.analysis import write_seed_fronts

    path = Path(out)
    img = Path(img_dir) if img_dir else path.parent / "img"
    results = scenarios_info(storage_url, scenarios, progress)
    figures = {}
    for r in results:
        if not r.learners:
            continue
        refs = pd.DataFrame([{"name": n, "f1": x.summary["f1"],
                              "energy_fraction": x.summary["energy_fraction"]}
                             for n, x in r.refs.items()])
        edges = pd.DataFrame([
            {"algo": lr.algo, "seed": s.agent_seed,
             "edge": s.edge if s.edge is not None else np.nan,
             "iqm": lr.iqm.point if lr.iqm else np.nan, "low": lr.iqm.low if lr.iqm else np.nan,
             "high": lr.iqm.high if lr.iqm else np.nan}
            for lr in r.learners for s in lr.seeds])
        write_seed_fronts(pd.DataFrame(r.points), refs, img, f"scenario-{r.name}",
                          f"{r.name}: every training seed's front, and its edge against the bars",
                          edges=edges)
        figures[r.name] = os.path.relpath(img / f"scenario-{r.name}.png", path.parent)
    path.parent.mkdir(parents=True, exist_ok=True)
    csv = path.with_suffix(".csv")
    pd.DataFrame(seed_rows(results)).to_csv(csv.with_suffix(".csv.tmp"), index=False)
    os.replace(csv.with_suffix(".csv.tmp"), csv)
    extra: list[str] = []
    if robustness_episodes > 0:

        from ._robustness import robustness_matrix

        models = judged_models(results)

        def after_scenarios(i: int, n: int, what: str) -> None:
            if progress is not None:
                progress(i, n, f"robustness: {what}")

        # one table per learner, each row its best seed on that row's training scenario
        cells = robustness_matrix(models=list(models), scenarios=scenarios,
                                  episodes=robustness_episodes, storage=storage_url,
                                  progress=after_scenarios, model_names=models)
        extra = robustness_section(cells, robustness_episodes)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text("\n".join([scenarios_markdown(results, storage_url, figures), *extra,
                             *plan_section(results, storage_url)]) + "\n")
    os.replace(tmp, path)
    return results

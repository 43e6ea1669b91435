"""docs/scenarios.md: where does learning pay? The scenario plan's seeds, per scenario, beside
fbl-la, ``causal`` and the genie on that scenario's common test slots, formatted from the
:class:`ScenarioResult` objects that ``_scenarios_info.scenarios_info`` computes
(``_scenarios_write`` writes it, with the figures drawn from the same objects).
"""

from __future__ import annotations

import datetime
import os
import platform
from typing import Any

from linkadapt.analysis import REFERENCE_ROLES, hypervolume_2d
from linkadapt.envs import formulation

from ._agent_edge import W1_TOL
from ._judge import DEPENDENCE_DB
from ._judge import fmt_fixed as _f
from ._plan import (
    CHEAPER_TWINS,
    OTHER_SEEDS,
    QL_TRAIN_EPISODES,
    SCENARIO_SEEDS,
    SCENARIO_TRIALS,
    seed_plans,
)
from ._scenarios_info import (
    BOOT_SEED,
    N_RESAMPLES,
    REFS,
    MemoryCheck,
    ScenarioResult,
    cheapest_twin,
    hv_box,
    memory_checks,
    memory_status,
)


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
    bars = [b for b in REFERENCE_ROLES["classical"] if b in best.verdicts]
    ratios = ", ".join(f"{best.iqm.point / v:.2f}× {b}" for b in bars
                       if (v := r.bar(b)))
    said = "; ".join(_said(best.verdicts[b], b) for b in bars)
    head = (f"yes: {', '.join(r.winners)}" if r.winners else
            "no" if not pending else "no, so far")
    return (f"{head} (best of {settled} settled learner{'s' if settled != 1 else ''}: "
            f"{best.algo}, edge energy IQM {_iv(best.iqm)}, {ratios}: {said}"
            f"{'; its best seed fails: ' + ', '.join(best.fails) if best.fails else ''})"
            f"{landing}")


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


#: How a scenario's check reads in its row, settled.
_MEMORY_ROW = {"loss": "loss", "tie": "no loss (tie)", "gain": "gain",
               "no interval": "no interval (fewer than 2 seeds)"}
#: How a group of scenarios reads in a learner's summary line.
_MEMORY_GROUP = {"loss": "a loss on", "never feasible": "a seed never feasible on",
                 "tie": "a tie on", "gain": "a gain on",
                 "memoryless never feasible": "its memoryless version never feasible on",
                 "no interval": "no interval on", "waiting": "not settled yet on",
                 "unchecked": "no memoryless version planned on"}


def _memory_row(c: MemoryCheck) -> str:
    lr, ml = c.learner, c.memoryless
    if c.status == "waiting":
        said = f"{c.change} so far (preliminary)" if c.change else "waiting for seeds"
    elif c.status in ("never feasible", "memoryless never feasible"):
        who = lr if c.status == "never feasible" else ml
        said = (f"{'its memoryless version: ' if who is ml else ''}"
                f"{len(who.seeds) - len(who.edges)} of {len(who.seeds)} seeds never feasible")
    else:
        said = _MEMORY_ROW[c.status]

    def side(x: Any) -> str:
        return f"{_iv(x.iqm)} ({len(x.edges)} feasible of {len(x.seeds)}/{x.planned})"

    poi = _poi(c.comparison.poi) if c.comparison is not None else "–"
    return (f"| {lr.algo} | {c.scenario} | {side(lr)} | {ml.algo}"
            f"{' (stand-in)' if c.stand_in else ''} | {side(ml)} | {poi} | {said} |")


def memory_section(results: list[ScenarioResult],
                   checks: list[MemoryCheck] | None = None) -> list[str]:
    """Issue 19's no-loss check across the suite: each learner with history against its
    memoryless version, one row per scenario both have landed on, then a line per learner
    over every scenario it is planned on (``memory_status``)."""
    checks = memory_checks(results) if checks is None else checks
    if not checks:
        return []
    lines = ["## Does history ever cost? Each learner with history against its memoryless "
             "version", "",
             "Issue 19 asks that a learner with history show no loss against its memoryless "
             "version on any scenario of the suite. Each row sets the two learners' edge "
             "energies side by side on that scenario's common test slots. A loss needs the two "
             "95 % IQM intervals apart, with the history learner's above; overlapping "
             "intervals are a tie: no loss, and no gain either. A seed that never reaches "
             "feasibility is a failure the intervals cannot show, and is named. A check "
             "settles once every planned seed of both learners has landed. The memoryless "
             "version is the same learner on the plain observation; a stand-in is its adopted "
             "twin at 100,000 slots (both its checks passed), where only that trains. "
             "`sac-sbx-log-h10f` also differs from `sac-sbx` in its ω1 scale (log, a tie with "
             "the linear one on block).", "",
             "| learner with history | scenario | its edge IQM [95 % CI] (seeds) | memoryless "
             "version | its edge IQM [95 % CI] (seeds) | P(history better) | outcome |",
             "|---|---|---|---|---|---|---|"]
    lines += [_memory_row(c) for c in checks]
    lines.append("")
    for st in memory_status(results, checks):
        said = "; ".join(f"{_MEMORY_GROUP[k]} {', '.join(v)}" for k, v in st.scenarios.items())
        whole = " — no loss on any scenario it trains on" if st.no_loss_anywhere else ""
        lines.append(f"- **{st.label}:** {said}{whole}.")
    return [*lines, ""]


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
        words = ("; ".join(_said(lr.verdicts.get(b), b) for b in REFERENCE_ROLES["classical"]
                           if b != "causal-h" or b in lr.verdicts)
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
            for n, x in r.refs.items() if n in REFERENCE_ROLES["hypervolume"])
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
    return "\n".join([*head, "", *memory_section(results), *body])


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

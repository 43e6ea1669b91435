"""The paper's question as a table: the learners of the ranking plan ranked by test energy.

Per scenario each learner's score is its two-level interval (``analysis._twolevel``) on the
first test set at its validation ω1. Learners are sorted by mean energy; one shares the rank
of the learner above it when their paired difference (seeds of each, the same episodes) is a
tie, so a rank is only as fine as the evidence. Beside each: × ``causal`` (the best memoryless
rule), the probability that it spends less than the next one down on an episode, and the
resource share the paper reports for its algorithm.
"""

from __future__ import annotations

from dataclasses import dataclass

from linkadapt.analysis._twolevel import (
    TwoLevelInterval,
    learners_difference,
    paired_improvement,
)

from ._verdicts_info import FIRST_TEST, LearnerScore, ScenarioVerdicts


@dataclass(frozen=True)
class RankRow:
    rank: int | None  # None: not ranked (no interval yet)
    learner: str
    algo: str
    seeds: int
    planned: int
    score: TwoLevelInterval | None
    x_causal: float | None
    p_better_next: float | None  # P(spends less than the next one down), paired on episodes
    tie_with_next: bool
    paper_share: float | None  # the resources the paper reports for its algorithm
    note: str = ""


def _scored(lr: LearnerScore) -> bool:
    return FIRST_TEST in lr.interval and lr.energies(FIRST_TEST).shape[0] >= 2


def ranking(r: ScenarioVerdicts, learners: dict[str, str], paper: dict[str, float],
            not_judged: dict[str, str], planned: dict[str, int]) -> list[RankRow]:
    """The ranking of ``learners`` (label -> algorithm) on scenario ``r``; ``not_judged``
    (label -> why) lists those the protocol cannot score; ``planned``: label -> seeds."""
    causal = r.refs.get("causal")
    base = causal.interval[FIRST_TEST].point if causal and FIRST_TEST in causal.interval \
        else None
    scores = {lr.label: lr for lr in r.learners if lr.label in learners}
    ranked = sorted((lr for lr in scores.values() if _scored(lr)),
                    key=lambda lr: lr.interval[FIRST_TEST].point)
    rows: list[RankRow] = []
    rank = 0
    for i, lr in enumerate(ranked):
        nxt = ranked[i + 1] if i + 1 < len(ranked) else None
        x = lr.energies(FIRST_TEST)
        tie_above = bool(rows) and rows[-1].tie_with_next
        rank = rank if tie_above else i + 1
        tie_next = nxt is not None and learners_difference(
            x, nxt.energies(FIRST_TEST)).verdict == "tie"
        iv = lr.interval[FIRST_TEST]
        rows.append(RankRow(
            rank, lr.label, learners[lr.label], len(lr.seeds), lr.planned, iv,
            iv.point / base if base else None,
            paired_improvement(x, nxt.energies(FIRST_TEST)) if nxt is not None else None,
            tie_next, paper.get(learners[lr.label]),
            "" if lr.settled else f"preliminary: {len(lr.seeds)} of {lr.planned} seeds"))
    for label, algo in learners.items():
        if label in scores and _scored(scores[label]):
            continue
        lr = scores.get(label)
        why = not_judged.get(label) or (
            "fewer than 2 seeds judged" if lr is not None else "no seed judged yet")
        rows.append(RankRow(None, label, algo, len(lr.seeds) if lr else 0,
                            planned.get(label, 0), None, None, None, False,
                            paper.get(algo), why))
    return rows


def ranking_lines(rows: list[RankRow]) -> list[str]:
    """The Markdown table of one scenario's ranking."""
    out = ["| rank | learner | seeds | `test` energy [95 % CI] | × causal | P(better than the "
           "next one down) | the paper's resource share | note |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        rank = "—" if r.rank is None else str(r.rank)
        score = "—" if r.score is None else (
            f"{r.score.point:.4f} [{r.score.low:.4f}, {r.score.high:.4f}]")
        x = "—" if r.x_causal is None else f"{r.x_causal:.2f}"
        p = "—" if r.p_better_next is None else (
            f"{r.p_better_next:.2f}" + (" (tie)" if r.tie_with_next else ""))
        share = "—" if r.paper_share is None else f"{100 * r.paper_share:.0f} % ({r.algo})"
        out.append(f"| {rank} | {r.learner} | {r.seeds} of {r.planned} | {score} | {x} | {p} "
                   f"| {share} | {r.note} |")
    return out + [""]


def ranking_section(results: list[ScenarioVerdicts],
                    planned: dict[tuple[str, str], int]) -> list[str]:
    """The doc's section: the ranking plan's learners ranked on each of its scenarios;
    ``planned``: (scenario, label) -> seeds the plans train there."""
    from ._plan import load_plan_file

    plan = load_plan_file("ranking")
    learners = {label: lr.algo for label, lr in plan.learners.items()}
    scenarios = [s for ph in plan.phases for s in ph.scenarios if s is not None]
    out = ["## The paper's ranking", "",
           "The question of Salehi et al.: which algorithm spends least? Each learner of "
           "`plans/ranking.toml` at its cheapest adopted twin, ranked by its mean test "
           "energy at its validation ω1; a learner shares the rank of the one above it when "
           "their paired difference (seeds of each, the same episodes) is a tie. "
           "P(better than the next one down): the chance it spends less on an episode, over "
           "every pair of their seeds. The paper's resource share is its own figure for the "
           "algorithm (a different channel model and protocol: the order, not the numbers, "
           "compares).", ""]
    for name in dict.fromkeys(scenarios):
        r = next((x for x in results if x.name == name), None)
        seeds = {label: planned.get((name, label), 0) for label in learners}
        if r is not None:
            out += [f"**{name}**", "", *ranking_lines(ranking(r, learners, dict(plan.paper),
                                                               {}, seeds))]
    return out

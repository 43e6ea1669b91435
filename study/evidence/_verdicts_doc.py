"""docs/scenarios.md and docs/scenarios.csv, drawn from the verdicts' info objects
(``_verdicts_info``); nothing here computes a score."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from linkadapt.analysis._twolevel import TwoLevelInterval
from linkadapt.envs._information import describe

from ._protocol import PROTOCOL, REF_TOL_DB, TESTS, VALIDATION, W1_STEPS
from ._verdicts_info import (
    COMPARISON_COLUMNS,
    FIRST_TEST,
    SECOND_TEST,
    CoverageCheck,
    LearnerScore,
    ScenarioVerdicts,
    comparison_rows,
    info_of,
    verdict_rows,
)

_WORD = {"better": "**beats**", "worse": "loses to", "tie": "ties"}
_FIGURE = "<!-- figure -->"


def _f(x: float | None, nd: int = 4) -> str:
    return "—" if x is None else f"{x:.{nd}f}"


def _iv(iv: TwoLevelInterval | None, nd: int = 4) -> str:
    if iv is None:
        return "—"
    return f"{iv.point:.{nd}f} [{iv.low:.{nd}f}, {iv.high:.{nd}f}]"


def _pct(iv: TwoLevelInterval, base: float) -> str:
    """A difference as a share of ``base`` [%], with its interval."""
    return (f"{100 * iv.point / base:+.1f} % [{100 * iv.low / base:+.1f}, "
            f"{100 * iv.high / base:+.1f}]")


def _share(lr: LearnerScore, test: str = FIRST_TEST) -> str:
    """The seeds' mean feasible share on ``test`` at their validation ω1."""
    v = [j.tests[test]["feasible_episode_fraction"] for j in lr.seeds if test in j.tests]
    return _f(sum(v) / len(v), 3) if v else "—"


def _protocol_lines(cov: CoverageCheck) -> list[str]:
    seed, n = VALIDATION
    tests = ", ".join(f"`{t}` ({e} episodes, study seed {s})" for t, (s, e) in TESTS.items())
    return [
        "## How a row is judged (protocol " + str(PROTOCOL) + ")", "",
        f"- **Chosen on validation.** Every parameter is chosen on {n} validation episodes "
        "(a stream of their own, never trained on, never tested on): a reference's sweep "
        f"parameter is bisected to its feasibility edge (to {REF_TOL_DB} dB), a conditioned "
        f"agent's ω1 in its own scale over the range it trained on ({W1_STEPS} halvings). "
        "The causal rules are fitted on training episodes only.",
        f"- **Reported on test, once.** Each choice then runs on two disjoint test sets: "
        f"{tests}. Energies and feasible shares are the test ones; a policy infeasible on a "
        "test set at its validation edge says so in its row, and is never re-tuned.",
        "- **Intervals over seeds and test episodes.** A learner's score is the mean over its "
        "training seeds of each seed's mean energy on the test episodes; its 95 % interval "
        f"is a {cov.method}: the seeds' variance over n plus the episodes' variance over E, "
        "at min(Welch, n − 1) degrees of freedom. Differences are paired on the same "
        "episodes. A **win** needs the interval of the difference wholly below 0; wholly "
        "above is a loss; anything else is a tie.",
        f"- **Coverage checked.** In {cov.seeds}-seed Monte Carlo with log-normal seed "
        f"spreads of σ = {cov.seed_sigma:.2f} (at least the widest judged learner's), the "
        f"interval covered the true difference **{cov.coverage:.3f}** of the time at nominal "
        f"0.95 ({'passes' if cov.passes else 'FAILS'} the ≥ 0.94 check; "
        "tests/analysis/test_twolevel.py runs it).",
        "- **Information.** Each row says what the policy saw. A learner's **bar** is the "
        "classical rule of least validation energy among those that see no more than it "
        "does; a fixed bar that sees more is marked †.", ""]


def _answer_table(results: list[ScenarioVerdicts]) -> list[str]:
    lines = ["## The answer", "",
             "| scenario | best learner (what it saw) | energy [95 % CI] | share | its bar "
             "(what it saw) | bar's energy | share | learner − bar | verdict | on `test-2` | "
             "genie |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        lr = r.best
        genie = r.refs.get("genie")
        g = _f(genie.interval[FIRST_TEST].point) if genie else "—"
        if lr is None:
            waiting = ", ".join(f"{x.label} ({len(x.seeds)}/{x.planned})" for x in r.learners)
            lines.append(f"| {r.name} | no learner settled yet: {waiting or 'none judged'} "
                         f"| | | | | | | | | {g} |")
            continue
        bar = lr.comparisons.get(lr.same_info_bar or "")
        b = r.refs.get(lr.same_info_bar or "")
        if bar is None or b is None:
            lines.append(f"| {r.name} | {lr.label} ({describe(lr.information)}) | "
                         f"{_iv(lr.interval[FIRST_TEST])} | {_share(lr)} | no rule judged "
                         f"yet | | | | | | {g} |")
            continue
        base = b.interval[FIRST_TEST].point
        lines.append(
            f"| {r.name} | {lr.label} ({describe(lr.information)}) | "
            f"{_iv(lr.interval[FIRST_TEST])} | {_share(lr)} | {b.label} "
            f"({describe(info_of(b.judged))}) | {_iv(b.interval[FIRST_TEST])} | "
            f"{_f(b.judged.tests[FIRST_TEST]['feasible_episode_fraction'], 3)} | "
            f"{_pct(bar.diff[FIRST_TEST], base)} | "
            f"{_WORD[bar.verdict()]} | {_WORD.get(bar.verdict(SECOND_TEST), '—')} | {g} |")
    return lines + ["", "The best learner is the settled one of least mean test energy (a "
                    "best-of-learners row: each learner's own verdicts are below). share: the "
                    "feasible share of test episodes at the validation choice (the seeds' "
                    "mean; feasible is ≥ 0.9). Every policy is chosen at its validation edge, "
                    "so its test share lies near 0.9, above or below by the test set's own "
                    "sampling (sd ≈ 0.01 at 1000 episodes), alike for a learner and its bar. "
                    "`test-2`: the same choices on the second test set.", ""]


def _ref_table(r: ScenarioVerdicts) -> list[str]:
    lines = ["| reference | what it saw | chosen on validation | validation share | "
             f"`{FIRST_TEST}` energy [95 % CI] | share | `{SECOND_TEST}` energy | share |",
             "|---|---|---|---|---|---|---|---|"]
    for s in r.refs.values():
        j = s.judged
        chosen = "—" if j.param is None else (
            f"{j.param} = {j.value:.3g}" if j.value is not None else "infeasible")
        t1, t2 = j.tests.get(FIRST_TEST, {}), j.tests.get(SECOND_TEST, {})
        lines.append(
            f"| {j.label} | {describe(info_of(j))} | {chosen} | "
            f"{_f(j.validation.get('feasible_episode_fraction'), 3)} | "
            f"{_iv(s.interval.get(FIRST_TEST))} | {_f(t1.get('feasible_episode_fraction'), 3)} "
            f"| {_f(t2.get('energy_fraction'))} | {_f(t2.get('feasible_episode_fraction'), 3)} |")
    return lines + [""]


def _learner_table(r: ScenarioVerdicts) -> list[str]:
    """One row per learner: its score, its bar (the rule of its information) and the paired
    difference; the other pairwise differences are in the comparisons' CSV."""
    genie = r.refs.get("genie")
    g = genie.interval[FIRST_TEST].point if genie and FIRST_TEST in genie.interval else None
    lines = ["| learner | what it saw | seeds judged | "
             f"`{FIRST_TEST}` energy [95 % CI] | share | × genie | its bar | learner − bar "
             f"[95 % CI] | verdict | on `{SECOND_TEST}` |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for lr in sorted(r.learners, key=lambda x: x.label):
        seeds = f"{len(lr.seeds)} of {lr.planned}"
        iv = lr.interval.get(FIRST_TEST)
        if lr.infeasible_on_validation:
            note = f"seed(s) {lr.infeasible_on_validation} never feasible on validation"
            lines.append(f"| {lr.label} | {describe(lr.information)} | {seeds} | — | — | — "
                         f"| — | — | {note} | — |")
            continue
        c = lr.comparisons.get(lr.same_info_bar or "")
        bar = r.refs.get(c.bar) if c else None
        diff = (_pct(c.diff[FIRST_TEST], bar.interval[FIRST_TEST].point)
                if c and bar and FIRST_TEST in c.diff else "—")
        verdict = "no verdict yet" if not lr.settled else _WORD[c.verdict()] if c else "—"
        again = c.verdict(SECOND_TEST) if c and lr.settled else "—"
        ratio = f"{iv.point / g:.2f}" if iv is not None and g else "—"
        lines.append(f"| {lr.label} | {describe(lr.information)} | {seeds} | {_iv(iv)} | "
                     f"{_share(lr)} | {ratio} | {c.bar if c else '—'} | {diff} | {verdict} | "
                     f"{again} |")
    return lines + ["", "seeds judged: of the planned seeds (a verdict waits for all of them). "
                    "share: the seeds' mean feasible share on `test` at their validation ω1. "
                    "Every other pairwise difference (each learner against every rule, on "
                    "both test sets) is a row of [scenarios-comparisons.csv]"
                    "(scenarios-comparisons.csv).", ""]


def scenarios_markdown(results: list[ScenarioVerdicts], cov: CoverageCheck,
                       not_judged: list[str], extra: list[str] | None = None) -> str:
    lines = ["# Where does learning pay? Verdicts chosen on validation, reported on test", "",
             "Each scenario's learners against the classical rules, every parameter chosen on "
             "validation episodes and reported once on two test sets. Generated by "
             "`linkadapt rejudge`; the per-policy table is docs/scenarios.csv, every pairwise "
             "difference docs/scenarios-comparisons.csv.", ""]
    lines += [_FIGURE, ""] + _protocol_lines(cov) + _answer_table(results) + (extra or [])
    for r in results:
        lines += [f"## {r.name}", "", r.meaning + ".", "", *_ref_table(r), *_learner_table(r)]
    if not_judged:
        lines += ["## Not judged yet", "",
                  "Landed per-trial studies not judged yet (`linkadapt rejudge` judges them: "
                  "the trial chosen on validation): "
                  + ", ".join(f"`{s}`" for s in not_judged) + ".", ""]
    return "\n".join(lines)


def write_verdicts(results: list[ScenarioVerdicts], cov: CoverageCheck, not_judged: list[str],
                   out: str | Path, extra: list[str] | None = None) -> Path:
    """docs/scenarios.md, its CSV beside it and its figure in img/verdicts.png."""
    from linkadapt.analysis._interval_plot import interval_figure

    from ._verdicts_info import figure_rows

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig = interval_figure(figure_rows(results), out.parent / "img" / "verdicts.png")
    rel = fig.relative_to(out.parent).as_posix()
    text = scenarios_markdown(results, cov, not_judged, extra).replace(
        _FIGURE, f"![Each policy's test energy with its 95 % interval, per scenario]({rel})")
    out.write_text(text + "\n")
    pd.DataFrame(verdict_rows(results)).to_csv(out.with_suffix(".csv"), index=False,
                                               float_format="%.6g")
    pd.DataFrame(comparison_rows(results), columns=list(COMPARISON_COLUMNS)).to_csv(
        out.with_name(out.stem + "-comparisons.csv"), index=False, float_format="%.6g")
    return out

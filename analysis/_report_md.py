"""REPORT.md and the console summary, rendered from a :class:`ReportInfo` (no computing)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from ._format import fmt
from ._judged import DEPENDENCE_DB, judged_trial
from ._report_info import FIGURES, ReportInfo
from ._series import MAX_SERIES, pareto_series
from ._table import learner_algos
from ._verdict import BARS, LIMIT, bar_energies, rank_learners

_SUMMARY_VIEW: tuple[tuple[str, str], ...] = (
    ("algo", "algo"),
    ("status", "status"),
    ("trials", "trials"),
    ("complete", "complete"),
    ("pruned", "pruned"),
    ("feasible", "feasible"),
    ("non_dominated", "non-dom"),
    ("hull_points", "hull"),
    ("hypervolume", "HV"),
    ("hv_const_box", "HV (const box)"),
    ("min_energy", "min energy"),
    ("min_energy_f1", "f1 @ min energy"),
    ("representative", "repr. trial"),
    ("representative_f1", "repr. f1"),
    ("representative_energy", "repr. energy"),
    ("train_ms_per_step_mean", "ms/step"),
)



def _fmt(value: object, digits: int = 4) -> str:
    return fmt(value, digits)


def _cells(summary: pd.DataFrame) -> tuple[list[str], list[list[str]]]:
    cols = [(c, h) for c, h in _SUMMARY_VIEW if c in summary.columns]
    header = [h for _, h in cols]
    body = [[_fmt(rec[c]) for c, _ in cols] for rec in summary.to_dict("records")]
    return header, body


def format_summary(summary_df: pd.DataFrame) -> str:
    """The summary as a plain-text, column-aligned table (for the CLI)."""
    header, body = _cells(summary_df)
    widths = [max(len(r[i]) for r in [header, *body]) for i in range(len(header))]

    def line(cells: list[str]) -> str:
        return "  ".join(
            c.ljust(w) if i < 2 else c.rjust(w)
            for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        ).rstrip()

    rule = "  ".join("-" * w for w in widths)
    return "\n".join([line(header), rule, *(line(r) for r in body)])


def markdown_table(header: Sequence[str], body: Sequence[Sequence[str]]) -> str:
    """A GitHub-flavoured markdown table (``|`` in cells escaped)."""

    def row(cells: Sequence[str]) -> str:
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"

    return "\n".join([row(header), row(["---"] * len(header)), *(row(r) for r in body)])


def diagnostics_lines(trials: pd.DataFrame) -> list[str]:
    """In words: which learners' best points are constant policies or farm outages.

    A learner's "best point" is its least-energy feasible trial (or, with none feasible, its
    least-energy trial); the flags are the trial diagnostics (envs._diagnostics).
    """
    if "constant_policy" not in trials.columns:
        return []
    out = []
    done = trials[(trials["state"] == "COMPLETE") & trials["algo"].isin(learner_algos(trials))]
    for algo, g in done.groupby("algo", sort=False):
        pick = judged_trial(g)
        which = "best feasible point" if pick["feasible"] else \
            "trial nearest feasibility (none is feasible)"
        dep = pick.get("obs_dependence_db")
        dep_txt = f"{float(dep):.1f} dB" if dep is not None and pd.notna(dep) else "?"
        if bool(pick.get("constant_policy")) is True:
            out.append(f"- **{algo}**: its {which}, trial {int(pick['number'])}, is a constant "
                       f"policy: its power moves by {dep_txt} across its observations.")
        elif bool(pick.get("outage_farming")) is True:
            out.append(f"- **{algo}**: its {which}, trial {int(pick['number'])}, farms outages: "
                       "infeasible while spending less than the genie.")
        elif dep is not None and pd.notna(dep) and float(dep) >= DEPENDENCE_DB:
            out.append(f"- **{algo}**: its {which}, trial {int(pick['number'])}, depends on its "
                       f"observation: its mean power moves by {dep_txt} across the deciles of "
                       "what it observes.")
        else:
            out.append(f"- **{algo}**: its {which}, trial {int(pick['number'])}, barely depends "
                       f"on its observation (its mean power moves by {dep_txt}).")
        farming = int(g["outage_farming"].fillna(False).astype(bool).sum()) \
            if "outage_farming" in g else 0
        if farming:
            out.append(f"  {farming} of its {len(g)} complete trials farm outages.")
    return ["## Does the learned policy adapt?", "", *out, ""] if out else []


def verdict_lines(trials: pd.DataFrame) -> list[str]:
    """The ranking of the learners in words, against the bars present (best of N, labelled)."""
    ranked = rank_learners(trials)
    if not ranked:
        return []
    bars = bar_energies(trials)
    out = ["## Verdict", ""]
    best = ranked[0]
    if not best.feasible:
        out.append("No learner has a feasible trial: none can count.")
    else:
        beaten = [b for b in BARS if b in bars and best.energy < bars[b]]
        lost = [b for b in BARS if b in bars and not best.energy < bars[b]]
        out.append(f"Best learner here: **{best.algo}**, trial {best.number}, at energy "
                   f"{_fmt(best.energy)} (best of its {best.trials} complete trials).")
        if beaten:
            out.append("It spends less than the best feasible trial of " + ", ".join(
                f"{b} ({best.energy / bars[b]:.2f}×)" for b in beaten) + ".")
        if lost:
            out.append("It does not beat " + ", ".join(
                f"{b} ({best.energy / bars[b]:.2f}× its energy)" for b in lost) + ".")
    if LIMIT in bars:
        out.append(f"The genie (the limit: it sees the current gain) spends {_fmt(bars[LIMIT])}.")
    out += ["", "| rank | learner | judged trial | energy_fraction | feasible episodes "
            "(Wilson 95 % low) | over studies: IQM [95 % CI] |", "|---|---|---|---|---|---|"]
    for i, r in enumerate(ranked, 1):
        seeds = "–" if r.seeds_iqm is None else (
            f"{_fmt(r.seeds_iqm[0])} [{_fmt(r.seeds_iqm[1])}, {_fmt(r.seeds_iqm[2])}] "
            f"({r.seeds_iqm[3]} studies)")
        out.append(f"| {i} | {r.algo} | #{r.number}{'' if r.feasible else ' (infeasible)'} | "
                   f"{_fmt(r.energy)} | {r.feasible_fraction:.3f} ({_fmt(r.feasible_low)}) | "
                   f"{seeds} |")
    out += ["", "Each learner's figure is the best of its trials (its judged trial), not a "
            "mean over training seeds; the interval column appears where a learner has two or "
            "more studies (seeds). Intervals that overlap are a tie. Whether a result counts "
            "(feasible on unseen slots, beats const and fbl-la at their feasibility edges, acts "
            "on its observation; causal beside it) is `linkadapt judge`'s verdict.", ""]
    return out


def coinciding(samples: dict[str, np.ndarray]) -> list[list[str]]:
    """Groups of algorithms whose empirical distributions are identical (same sorted values)."""
    groups: list[list[str]] = []
    keys: list[np.ndarray] = []
    for algo, v in samples.items():
        sv = np.sort(np.asarray(v, dtype=float))
        for g, k in zip(groups, keys, strict=True):
            if k.shape == sv.shape and np.array_equal(k, sv):
                g.append(algo)
                break
        else:
            groups.append([algo])
            keys.append(sv)
    return [g for g in groups if len(g) > 1]


def _left_out(info: ReportInfo) -> str:
    _, left_out = pareto_series(info.fronts.fronts, info.fronts.algos)
    if not left_out:
        return ""
    return (f" At most {MAX_SERIES} algorithms are drawn, those of least energy; not drawn "
            f"(their trials are in fronts.csv): {', '.join(left_out)}.")


def _figure_lines(info: ReportInfo, figure_files: dict[str, list[Path]]) -> list[str]:
    """The figures with their captions (naming coinciding curves)."""
    frac = info.feasible_fraction
    lines: list[str] = []
    captions = {
        "pareto": "Feasible trials per algorithm: dominated as small rings, non-dominated "
        "as large markers (learners filled, references hollow; references at one spot are "
        "drawn side by side, a marker apart), the lower hull as a line (learners solid, "
        "references dashed) where it spans both objectives. f1 = 0 is drawn on a symlog axis "
        "when the values span decades." + _left_out(info),
        "cdf_unavailability": "CDF of per-episode unavailability of the representative "
        f"models; dotted line at 1 − A_th, dash-dotted line at CDF = {frac:g}.",
        "cdf_energy": "CDF of per-episode energy fraction of the representative models.",
        "cdf_bursts": "CCDF of outage-burst lengths of the representative models, per burst "
                      "(log scale): a policy with few but long bursts (MR and the genie fail "
                      "only in hopeless slots, which last a fading block) sits high although "
                      "it fails least per slot; bursts beyond the dotted L_th line count in "
                      "f1.",
        "train_reward": "Training reward per slot of each episode: the median over each "
                        "learner's complete trials, feasible or not (each at its own ω1), with "
                        "its quartiles.",
    }
    for name, col in (("cdf_unavailability", "unavailability"), ("cdf_energy", "energy_fraction")):
        same = coinciding({a: d[col].to_numpy(float) for a, d in info.rep.episodes.items()})
        if same:
            captions[name] += " Coinciding curves (drawn on top of each other): " + "; ".join(
                " = ".join(g) for g in same) + "."
    lines += ["## Figures", ""]
    for name in FIGURES:
        files = figure_files[name]
        shown = next((p for p in files if p.suffix == ".png"), files[0])
        others = ", ".join(f"[{p.suffix[1:]}]({p.name})" for p in files if p != shown)
        if shown.suffix == ".png":
            lines.append(f"![{name}]({shown.name})")
        else:
            lines.append(f"[{name}]({shown.name})")
        lines += ["", captions[name] + (f" Also as {others}." if others else ""), ""]
    return lines


def _tail_lines(info: ReportInfo) -> list[str]:
    """Hyperparameter importance, training time per step and the artifact check."""
    train_time, missing = info.train_time, info.missing
    lines: list[str] = []
    if len(info.importances):
        lines += ["## Hyperparameter importance (`--space tune` studies)", "",
                  "Optuna's default evaluator over each study's feasible trials, for the energy "
                  "fraction (importance.csv).", ""]
        lines.append(markdown_table(
            ["study", "param", "importance"],
            [[r.study, r.param, f"{r.importance:.3f}"]
             for r in info.importances.itertuples(index=False)]))
        lines.append("")
    else:  # say why importance.csv holds only its header
        lines += ["## Hyperparameter importance", "",
                  "None to show: no study sampled its hyperparameters (`--space tune`), so "
                  "importance.csv holds only its header.", ""]
    lines += ["## Training time per step (ms)", ""]
    lines.append(markdown_table(
        ["algo", "trials", "mean", "std", "train steps"],
        [[_fmt(v) for v in r] for r in train_time.itertuples(index=False)],
    ))  # fmt: skip
    lines += ["", "## Missing artifacts", ""]
    if not missing:
        lines.append("None: every complete trial's artifacts were found.")
    else:
        lines.append(f"{len(missing)} complete trial(s) lack artifacts on this machine; the "
                     "figures use what exists.")  # fmt: skip
        lines.append("")
        lines.append(markdown_table(
            ["study", "algo", "trial", "artifact_dir", "missing"],
            [[m.study, m.algo, str(m.number), m.artifact_dir or "-", ", ".join(m.missing)]
             for m in missing],
        ))  # fmt: skip
    return lines


def _preset_name(p: object) -> str | None:
    return p.get("name") if isinstance(p, dict) else (p if isinstance(p, str) else None)


def demo_grade_lines(trials: pd.DataFrame) -> list[str]:
    """A warning when any study ran the ``quick`` preset: a demo budget, not evidence."""
    if "preset" not in trials.columns:
        return []
    quick = sorted({str(st) for st, p in zip(trials["study"], trials["preset"], strict=True)
                    if _preset_name(p) == "quick"})
    if not quick:
        return []
    return ["", f"**Demo-grade:** {', '.join(quick)} ran the `quick` preset (a few training "
            "episodes and few test episodes per trial): its figures show that the toolkit "
            "works, not how well a learner does. Use `--preset paper` or `aligned` for "
            "evidence."]


def _information_lines(trials: pd.DataFrame) -> list[str]:
    """"What each saw": every algorithm's information set, as its studies stored it."""
    if "information" not in trials:
        return []
    seen = trials.groupby("algo", sort=False)["information"].first()
    return ["What each saw: " + "; ".join(f"{a}: {i}" for a, i in seen.items()) + ".", ""]


def render_markdown(info: ReportInfo, figure_files: dict[str, list[Path]]) -> str:
    """REPORT.md: definitions, summary, adaptivity in words, figures, timings, checks."""
    storage_label, trials, fronts = info.storage_label, info.trials, info.fronts
    s = fronts.summary
    a_th, frac = info.availability_th, info.feasible_fraction
    lines = [
        "# linkadapt report",
        "",
        f"Storage: `{storage_label}`; studies: {', '.join(sorted(trials['study'].unique()))}.",
        f"Trials: {len(trials)} ({int((trials['state'] == 'COMPLETE').sum())} complete, "
        f"{int(trials['feasible'].sum())} feasible"
        + (f", {n_pruned} pruned by --pruner: never feasible, not on any front"
           if (n_pruned := int((trials['state'] == 'PRUNED').sum())) else "") + ").",
        *demo_grade_lines(trials),
        "",
        "## Definitions",
        "",
        f"- Feasible: at least {frac:g} of the test episodes reach availability ≥ {a_th:g}: "
        f"the stored constraint `availability` = {frac:g} − feasible-episode fraction ≤ 0.",
        "- Non-dominated: no other feasible trial of the algorithm is at least as good in both "
        "(f1, energy_fraction) and better in one; duplicates of a non-dominated point all are.",
        "- Hull: lower-left convex hull of the non-dominated points (supported solutions). "
        "Points on a hull edge but not vertices count as supported, not as hull points.",
        f"- Normalisation shared by all algorithms: f1 / {fronts.scale[0]:.4g}, "
        f"energy_fraction / {fronts.scale[1]:.4g} (the maxima over all feasible trials). "
        "ω1 intervals [w1_low, w1_high] are those of ω1·f1_n + (1 − ω1)·energy_n; the "
        "representative trial minimises that sum at the study's ω1.",
        f"- Hypervolume reference point (all algorithms): f1 = {fronts.ref[0]:g}, "
        f"energy_fraction = {fronts.ref[1]:g}. With f1 of order 1e-3 that volume is about "
        "1 − energy; \"HV (const box)\" is bounded instead by the best feasible const trial "
        "(its f1 and energy), so it counts only trade-offs better than the best constant "
        "action in both objectives (empty without a feasible const trial).",
        "- Confidence intervals (trials.csv): Wilson 95 % on the feasible-episode fraction; "
        "f1_ucb = one-sided 95 % Clopper–Pearson bound over the test slots "
        "(1 − 0.05^(1/n) when no slot counted). Slots are correlated, so this is optimistic.",
        "",
        "## Summary",
        "",
        markdown_table(*_cells(s)),
        "",
        *_information_lines(trials),
    ]
    bad = s[s["status"] != "ok"]
    if len(bad):
        lines += ["Algorithms without a usable front:", ""]
        lines += [f"- **{r.algo}**: {r.status} ({r.trials} trials)" for r in bad.itertuples()]
        lines.append("")
    lines += verdict_lines(trials)
    lines += diagnostics_lines(trials)
    pooled = s[s["studies"].astype(str).str.contains(";")]
    if len(pooled):
        lines += [
            "Note: trials of several studies were pooled per algorithm: "
            + "; ".join(f"{r.algo} ({r.studies})" for r in pooled.itertuples()),
            "",
        ]
    lines += _figure_lines(info, figure_files)
    lines += _tail_lines(info)
    return "\n".join(lines) + "\n"

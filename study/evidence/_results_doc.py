"""docs/results.md: the evidence of the evidence plan, beside the references on the same seeds.

``results_info`` computes everything (pure of any drawing); ``render_markdown`` formats it.
A learned result counts only when, on the unseen test seeds, it is feasible, beats the best
constant action (``const`` at its edge), beats fbl-la at its feasibility edge, and its action
depends on its observation; the genie (the limit) stands beside it.
"""

from __future__ import annotations

import datetime
import os
import platform
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from optuna.trial import TrialState

from linkadapt.analysis import REFERENCE_ROLES
from linkadapt.envs import (
    EDGE_TOL_DB,
    ScenarioConfig,
    episode_seeds,
    simulate,
)
from linkadapt.study.storage import open_studies

from ._judge import (
    DEPENDENCE_DB,
    HOLDOUT_SEED,
    RefRow,
    judged_trial,
    reference_rows,
    trial_row,
    verdict,
)
from ._judge import fmt_fixed as _f
from ._plan import plan

_HOLDOUT_REFS = REFERENCE_ROLES["holdout"]


@dataclass
class LearnRow:
    label: str  # algo/formulation, or ablation/NAME
    best: dict[str, Any] | None  # the best feasible trial's attributes (None: none feasible)
    closest: dict[str, Any] | None  # the trial nearest feasibility, when none is
    trials: int
    feasible: int


@dataclass
class SeedRow:
    label: str
    w1: float
    energies: list[float]
    feasible: list[bool]


@dataclass
class ResultsInfo:
    scenario: ScenarioConfig
    test_episodes: int
    refs: dict[str, RefRow]
    learners: list[LearnRow] = field(default_factory=list)
    seeds: list[SeedRow] = field(default_factory=list)
    ablations: list[LearnRow] = field(default_factory=list)
    storage: str = ""
    #: Out-of-sample check: the selected models and the references' edge parameters, run again
    #: on a second unseen seed set (label → summary).
    holdout: dict[str, dict[str, Any]] = field(default_factory=dict)
    holdout_seed: int = HOLDOUT_SEED
    ablation_w1: float | None = None  # the ω1 the plan's ablations train at


def _row(label: str, trials: list[dict[str, Any]]) -> LearnRow:
    pick = judged_trial(trials)  # the trial `linkadapt judge` would judge
    ok = pick is not None and pick["feasible"]
    return LearnRow(label, pick if ok else None, None if ok else pick, len(trials),
                    sum(t["feasible"] for t in trials))


def results_info(storage_url: str, results: str = "results/evidence") -> ResultsInfo:
    planned = plan(storage_url, results)
    opened = {ls.name: ls.study for ls in open_studies(
        storage_url, [p.config.study_name for p in planned], missing_ok=True)}
    by_label: dict[str, list[dict[str, Any]]] = {}
    per_study: dict[str, list[dict[str, Any]]] = {}
    test_episodes = 1000
    for p in planned:
        name = p.config.study_name
        if name not in opened:
            continue
        st = opened[name]
        rows = [{**trial_row(t, name, storage_url, results), "study": name}
                for t in st.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))]
        by_label.setdefault(p.label, []).extend(rows)
        per_study[name] = rows
        test_episodes = p.config.resolved_preset().test_episodes
    cfg = ScenarioConfig()
    info = ResultsInfo(cfg, test_episodes,
                       reference_rows(cfg, episode_seeds(0, test_episodes)), storage=storage_url)
    labels = list(dict.fromkeys(p.label for p in planned))  # the plan file's order
    for label in labels:
        if not label.startswith("ablation/"):
            info.learners.append(_row(label, by_label.get(label, [])))
    for p in planned:  # every study trained with 3 or more seeds
        rows = per_study.get(p.config.study_name, [])
        if len(rows) >= 3 and p.config.w1 is not None:
            info.seeds.append(SeedRow(p.label, p.config.w1,
                                      [r["energy_fraction"] for r in rows],
                                      [r["feasible"] for r in rows]))
    for label in labels:
        if label.startswith("ablation/"):
            info.ablations.append(_row(label, by_label.get(label, [])))
    info.ablation_w1 = next((p.config.w1 for p in planned if p.label.startswith("ablation/")),
                            None)
    info.holdout = holdout(info, episode_seeds(HOLDOUT_SEED, test_episodes))
    return info


def holdout(info: ResultsInfo, seeds: list[int]) -> dict[str, dict[str, Any]]:
    """Every selected learner model and every reference at its seed-0 edge, on ``seeds``."""
    from linkadapt.study.agents import load_trial_policy

    out = {name: r.run(seeds) for name, r in info.refs.items() if name in _HOLDOUT_REFS}
    for row in info.learners:
        if row.best is None:
            continue
        # Our own evidence files: the hash check is for models from elsewhere.
        policy, scen, _ = load_trial_policy(Path(row.best["artifact_dir"]), trust=True)
        out[row.label] = simulate(policy, scen, seeds=seeds).summary
    return out


# ---- rendering ----------------------------------------------------------------------------

def _ratio(x: float, ref: float | None, nd: int = 2) -> str:
    return f"{x / ref:.{nd}f}" if ref else "–"


def render_markdown(info: ResultsInfo) -> str:
    refs = info.refs
    fbl, genie = refs.get("fbl-la"), refs["genie"]
    e_fbl = fbl.summary["energy_fraction"] if fbl else None
    f1_fbl = fbl.summary["f1"] if fbl else None
    e_genie = genie.summary["energy_fraction"]
    lines = [
        "# Results: do the learners adapt the link?",
        "",
        "Generated by `linkadapt results` from the studies of `linkadapt evidence` "
        f"(storage `{info.storage}`), {datetime.date.today().isoformat()}, on "
        f"{platform.machine()} with {os.cpu_count()} cores. Every figure below is measured on "
        f"the same {info.test_episodes} × {info.scenario.episode_slots} unseen test slots "
        "(study seed 0, test stream): learners and references face the same channel.",
        "",
        "A learned policy counts only if it is feasible, beats `const` and fbl-la at their "
        "feasibility edges, and its power depends on its observation "
        f"(mean power moves by > {DEPENDENCE_DB:g} dB across the deciles of what it observes).",
        "",
        *_targets(info, e_fbl, f1_fbl, e_genie),
        *_references_section(refs),
        "",
        "## Best feasible trial of every learner",
        "",
        "| learner / formulation | trials | feasible | energy_fraction | × fbl-la | × genie | "
        "f1 | × fbl-la f1 | feasible episodes | training slots | power moves [dB] | verdict |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in info.learners:
        lines.append(_learner_line(row, refs, e_fbl, f1_fbl, e_genie))
    lines += _holdout_section(info)
    lines += _seeds_section(info, e_fbl)
    lines += _ablation_section(info, e_fbl)
    return "\n".join(lines) + "\n"


def _references_section(refs: dict[str, RefRow]) -> list[str]:
    lines = ["## References (the bars and the limit)", "",
             "| reference | parameter | energy_fraction | f1 | feasible episodes |",
             "|---|---|---|---|---|"]
    for r in refs.values():
        s = r.summary
        lines.append(f"| {r.name} | {r.param or '–'} | {_f(s['energy_fraction'])} | "
                     f"{_f(s['f1'], 5)} | {s['feasible_episode_fraction']:.3f} |")
    return [*lines, "",
            f"Edges are found by bisection of the parameter to {EDGE_TOL_DB:g} dB "
            "(`envs.feasibility_edge`). "
            "The genie spends the least energy in slots that no action can rescue; the row below "
            "it spends MR's there, as the first release did."]


def _holdout_section(info: ResultsInfo) -> list[str]:
    ho = info.holdout
    if not ho:
        return []
    e_fbl_h = ho["fbl-la"]["energy_fraction"] if "fbl-la" in ho else None
    lines = ["", f"## Out of sample: the same choices on a second unseen test set "
             f"(study seed {info.holdout_seed})", "",
             "Best trials and reference edges above are both selected on the same test "
             "slots. Here the selected models, and the references at the parameter found "
             "there, run on 1000 × 500 slots that played no part in any choice.", "",
             "| policy | energy_fraction | × fbl-la | f1 | feasible episodes | feasible |",
             "|---|---|---|---|---|---|"]
    for label, sm in ho.items():
        lines.append(f"| {label} | {_f(sm['energy_fraction'])} | "
                     f"{_ratio(sm['energy_fraction'], e_fbl_h)} | "
                     f"{_f(sm['f1'], 5)} | {sm['feasible_episode_fraction']:.3f} | "
                     f"{'yes' if sm['feasible'] else 'no'} |")
    return lines


def _seeds_section(info: ResultsInfo, e_fbl: float | None) -> list[str]:
    if not info.seeds:
        return []
    lines = ["", "## Seed spread (same ω1, same test seeds, different training seeds)", "",
             "| learner | ω1 | seeds | feasible | energy mean | min | max | × fbl-la (mean) |",
             "|---|---|---|---|---|---|---|---|"]
    for s in info.seeds:
        e = np.array(s.energies)
        lines.append(f"| {s.label} | {s.w1:g} | {len(e)} | {sum(s.feasible)}/{len(e)} | "
                     f"{e.mean():.4f} | {e.min():.4f} | {e.max():.4f} | "
                     f"{_ratio(e.mean(), e_fbl)} |")
    return lines


def _g(x: float | None) -> str:
    return "–" if x is None else f"{x:g}"


def _ablation_section(info: ResultsInfo, e_fbl: float | None) -> list[str]:
    if not any(r.trials for r in info.ablations):
        return []
    lines = ["", f"## Ablation (SAC, ω1 = {_g(info.ablation_w1)}, one ingredient of the aligned "
             "formulation undone each; one training seed)", "",
             "| variant | feasible | energy_fraction | × fbl-la | feasible episodes | "
             "power moves [dB] | verdict |", "|---|---|---|---|---|---|---|"]
    for row in info.ablations:
        t = row.best or row.closest
        if t is None:
            lines.append(f"| {row.label} | not run | | | | | |")
            continue
        v = verdict(t, info.refs)
        lines.append(f"| {row.label} | {row.feasible}/{row.trials} | "
                     f"{_f(t['energy_fraction'])} | {_ratio(t['energy_fraction'], e_fbl)} | "
                     f"{t['feasible_episode_fraction']:.3f} | "
                     f"{t.get('obs_dependence_db', 0.0):.1f} | "
                     f"{'counts' if not v else '; '.join(v)} |")
    return lines


def _targets(info: ResultsInfo, e_fbl: float | None, f1_fbl: float | None,
             e_genie: float) -> list[str]:
    """Each aligned learner against the targets: feasible, ≤ 0.5× fbl-la's energy with f1 at
    most 1.5× fbl-la's, ≤ 100,000 training slots (stretch: within 2× the genie)."""
    if not e_fbl or not f1_fbl:
        return []
    out = ["## Verdict", "",
           "Target: a feasible policy at ≤ 0.5× the energy of fbl-la at its edge, with f1 at "
           "most 1.5× fbl-la's, from scratch in ≤ 100,000 training slots; stretch: within 2× "
           "the genie. Best feasible trial of each learner under the aligned formulation:", ""]
    for row in info.learners:
        if not row.label.endswith("/aligned"):
            continue
        algo = row.label.split("/")[0]
        if row.best is None:
            out.append(f"- **{algo}**: no feasible trial in {row.trials}: target missed.")
            continue
        b = row.best
        r, rf = b["energy_fraction"] / e_fbl, b["f1"] / f1_fbl
        ok = r <= 0.5 and rf <= 1.5 and b.get("train_steps", 0) <= 100_000
        v = verdict(b, info.refs)
        how = "met" if ok else (f"missed by {(r / 0.5 - 1) * 100:.0f} % of energy" if r > 0.5
                                else "missed (f1 or budget)")
        out.append(f"- **{algo}**: {r:.2f}× fbl-la's energy, f1 {rf:.2f}× fbl-la's, "
                   f"{b.get('train_steps', 0):,} slots: target {how}; "
                   f"{b['energy_fraction'] / e_genie:.1f}× the genie (stretch "
                   f"{'met' if b['energy_fraction'] <= 2 * e_genie else 'missed'}); "
                   f"{'counts' if not v else 'does not count: ' + '; '.join(v)}.")
    return [*out, ""]


def _learner_line(row: LearnRow, refs: dict[str, RefRow], e_fbl: float | None,
                  f1_fbl: float | None, e_genie: float) -> str:
    t = row.best or row.closest
    if t is None:
        return f"| {row.label} | 0 | – | not run | | | | | | | | |"
    e, f1 = t["energy_fraction"], t["f1"]
    v = verdict(t, refs)
    shown = "counts" if not v else "; ".join(v)
    if row.best is None:
        shown = f"no feasible trial (closest shown): {shown}"
    return (f"| {row.label} | {row.trials} | {row.feasible} | {_f(e)} | "
            f"{_ratio(e, e_fbl)} | {_ratio(e, e_genie, 1)} | {_f(f1, 5)} | "
            f"{_ratio(f1, f1_fbl)} | "
            f"{t['feasible_episode_fraction']:.3f} | {t.get('train_steps', 0):,} | "
            f"{t.get('obs_dependence_db', 0.0):.1f} | {shown} |")


def write_results(storage_url: str, out: str = "docs/results.md",
                  results: str = "results/evidence") -> ResultsInfo:
    info = results_info(storage_url, results)

    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    # the file holds only what this function writes: no hand-written tail survives a rebuild
    tmp.write_text(render_markdown(info))
    os.replace(tmp, path)
    return info

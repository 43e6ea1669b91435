"""``linkadapt judge``: does a study's best learned policy count? (library API: judge_studies)

A learned result counts only when, on unseen test slots, it is feasible, beats the best
constant action (``const`` at its feasibility edge), beats the classical reference (fbl-la at
its edge), and its action depends on its observation; the genie, the limit, stands beside it.
All of them run on the study's own test slots (its scenario, seed and test episodes), so the
comparison is paired. The best trial and the edges are both *selected* on those slots, so
``holdout_seed`` runs the same choices once more on slots that played no part in any choice.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import optuna
from optuna.trial import TrialState

from linkadapt.analysis import DEPENDENCE_DB, REFERENCE_ROLES, fmt, judged_trial
from linkadapt.envs import (
    TEST_STREAM,
    ScenarioConfig,
    episode_seeds,
    feasibility_edge,
    make_reference,
    policy_diagnostics,
    scenario_of,
)
from linkadapt.envs import simulate as _simulate
from linkadapt.study.artifacts import locate_artifact_dir
from linkadapt.study.core import LinkadaptError
from linkadapt.study.storage import is_feasible, open_studies, redact, trial_attrs

from ._agent_edge import W1_TOL, conditioned_edge
from ._table import algo_kind, learner_label, study_information

#: The default second test set: a study seed no study of the evidence uses.
HOLDOUT_SEED = 777
#: The references a learned result is judged against, the best memoryless rule of the same
#: observation (``causal``: information, not a rule) and the limit beside them.
JUDGED_REFS = REFERENCE_ROLES["judged"]


@dataclass
class RefRow:
    name: str  # the row's label
    policy: str  # the reference it runs
    cfg: ScenarioConfig
    params: dict[str, float]  # its parameter at the edge (exact, not the rounded label)
    summary: dict[str, Any]

    @property
    def param(self) -> str:
        return ", ".join(f"{k}={v:.3g}" for k, v in self.params.items())

    def run(self, seeds: list[int]) -> dict[str, Any]:
        """The same reference, the same parameter, on other seeds."""
        pol = make_reference(self.policy, self.cfg, **self.params)
        return _simulate(pol, self.cfg, seeds=seeds).summary


def reference_rows(cfg: ScenarioConfig, seeds: list[int],
                   names: Sequence[str] = REFERENCE_ROLES["rows"]) -> dict[str, RefRow]:
    """MR, the genie (least energy in hopeless slots, and MR there), and the feasibility edges
    of fbl-la, olla, causal and const (bisection to ``envs.EDGE_TOL_DB``), those of ``names``,
    all on ``seeds``. A reference feasible nowhere in its range has no row. ``causal`` is
    fitted on training episodes only; its edge, like the others', on ``seeds``."""
    fixed = {"mr": ("mr", cfg), "genie": ("genie", cfg),
             "genie (mr in hopeless slots)": ("genie", cfg.replace(genie_hopeless="mr"))}
    rows: dict[str, RefRow] = {}
    for name in names:
        if name in fixed:
            policy, c = fixed[name]
            row = RefRow(name, policy, c, {}, {})
            rows[name] = dataclasses.replace(row, summary=row.run(seeds))
            continue
        edge = feasibility_edge(name, cfg, seeds)
        if edge.value is not None:
            rows[name] = RefRow(name, name, cfg, {edge.param: edge.value}, edge.result.summary)
    return rows


def verdict(row: dict[str, Any], refs: dict[str, RefRow]) -> list[str]:
    """What a learned result fails of the four rules (empty: it counts)."""
    out = []
    if not row["feasible"]:
        out.append("infeasible")
    e = row["energy_fraction"]
    if "const" in refs and not e < refs["const"].summary["energy_fraction"]:
        out.append("does not beat const")
    if "fbl-la" in refs and not e < refs["fbl-la"].summary["energy_fraction"]:
        out.append("does not beat fbl-la")
    if row.get("constant_policy") or row.get("obs_dependence_db", 0.0) < DEPENDENCE_DB:
        out.append("action ignores the observation")
    if row.get("outage_farming"):
        out.append("farms outages")
    return out


@dataclass
class Judgement:
    """One study's best feasible trial (or the one nearest feasibility) against the rules."""

    study: str
    algo: str
    trials: int  # COMPLETE
    feasible: int
    best: dict[str, Any] | None  # the trial judged: its attributes, number and ω1
    refs: dict[str, RefRow]
    verdict: list[str]  # empty: the result counts
    holdout_seed: int | None = None
    holdout: dict[str, dict[str, Any]] = field(default_factory=dict)  # label → summary
    holdout_verdict: list[str] = field(default_factory=list)
    #: Rules that could not bite (a bar feasible nowhere in its range on these slots).
    notes: list[str] = field(default_factory=list)
    scenario: str | None = None  # the study's channel in the suite (envs.SCENARIOS)
    #: a conditioned study's agent at its ω1-bisected edge on the same slots (_agent_edge)
    agent_edge: dict[str, Any] | None = None
    information: str = ""  # what the learner observes, in words (envs._information)

    def information_line(self) -> str:
        """What each side saw: the learner, then every reference of the table."""
        from linkadapt.envs._information import describe, reference_information

        refs = "; ".join(f"{n}: {describe(reference_information(r.policy, r.params))}"
                         for n, r in self.refs.items())
        return f"What each saw. {self.algo}: {self.information or 'not recorded'}; {refs}."

    def agent_edge_line(self) -> str | None:
        """The conditioned agent's own edge beside the references' (None: not conditioned,
        or no feasible trial to bisect from)."""
        e = self.agent_edge
        if e is None:
            return None
        ratios = ", ".join(f"{e['energy_fraction'] / r.summary['energy_fraction']:.2f}× {n}"
                           for n, r in self.refs.items()
                           if n in REFERENCE_ROLES["classical"]
                           and r.summary["energy_fraction"] > 0)
        return (f"Its agent's own edge, ω1 bisected to {W1_TOL:g} on these slots as the "
                f"references' parameters are: ω1 {e['w1']:.3f}, energy "
                f"{e['energy_fraction']:.4f} ({ratios}), f1 {e['f1']:.5f}, "
                f"{e['feasible_episode_fraction']:.3f} of episodes feasible (the verdict "
                "above judges the trial; the 20 trials' ω1 can leave the edge between them).")

    @property
    def versus_causal(self) -> float | None:
        """The judged trial's energy over ``causal``'s at its edge (None: no such bar)."""
        c = self.refs.get("causal")
        if self.best is None or c is None or not c.summary["energy_fraction"] > 0:
            return None
        return self.best["energy_fraction"] / c.summary["energy_fraction"]

    def causal_line(self) -> str:
        """The fifth line (SPEC §6): what beating, or not beating, ``causal`` says."""
        r = self.versus_causal
        if r is None:
            return "causal has no feasible edge on these slots: nothing to say against it."
        if self.best is not None and self.best["feasible"] and r < 1.0:
            return (f"It beats causal ({r:.2f}× its energy): it uses information a memoryless "
                    "rule of the same observation lacks.")
        return (f"It does not beat causal ({r:.2f}× its energy): the best memoryless rule of "
                "the same observation does at least as well.")

    def history_line(self) -> str | None:
        """The sixth line: the judged trial against ``causal-h``, causal with one bit of its
        own pilot history (the bar a learner with memory must clear); None without that bar."""
        h = self.refs.get("causal-h")
        if self.best is None or h is None or not h.summary["energy_fraction"] > 0:
            return None
        r = self.best["energy_fraction"] / h.summary["energy_fraction"]
        if self.best["feasible"] and r < 1.0:
            return (f"It beats causal-h ({r:.2f}× its energy): it uses more than one bit of "
                    "history, or uses it better.")
        return (f"It does not beat causal-h ({r:.2f}× its energy), the classical rule with "
                "one bit of pilot history.")

    @property
    def counts(self) -> bool:
        return self.best is not None and not self.verdict

    @property
    def holdout_counts(self) -> bool:
        """It counts in sample *and* passes again on the unseen slots."""
        return self.counts and bool(self.holdout) and not self.holdout_verdict


def trial_row(t: optuna.trial.FrozenTrial, study: str, url: str | None,
              results: str | None = None) -> dict[str, Any]:
    """A complete trial's attributes, its number and its stored feasibility; its artifact
    folder found again if the storage ``url`` moved with its results (``locate_artifact_dir``,
    ``results``: the results root, when the caller knows it)."""
    attrs = trial_attrs(t)
    return {**attrs, "number": t.number, "feasible": is_feasible(t.constraints),
            "artifact_dir": locate_artifact_dir(attrs, url, study, t.number, results)}


def _learner_studies(url: str, studies: Sequence[str] | None
                     ) -> list[tuple[optuna.Study, dict[str, Any]]]:
    """The learner studies to judge: those named (a named reference is refused), or all."""
    out = []
    for ls in open_studies(url, studies):
        if algo_kind(ls.meta) == "reference":
            if studies:
                raise LinkadaptError(f"study '{ls.name}' runs the reference {ls.meta['algo']}: "
                                     "only learned policies are judged (it is one of the bars)")
            continue
        out.append((ls.study, ls.meta))
    if not out:
        raise LinkadaptError(f"no learner study in {redact(url)} to judge")
    return out


def _slots(meta: dict[str, Any], seed: int) -> tuple[str, ScenarioConfig, list[int]]:
    """A key for the study's test slots with study seed ``seed``, its scenario and seeds."""
    n = int(meta["preset"]["test_episodes"])
    key = json.dumps([meta["scenario"], seed, n], sort_keys=True)
    return key, ScenarioConfig.from_dict(meta["scenario"]), episode_seeds(seed, n, TEST_STREAM)


def judge_studies(url: str, studies: Sequence[str] | None = None,
                  holdout_seed: int | None = HOLDOUT_SEED,
                  progress: Callable[[int, int, str], None] | None = None) -> list[Judgement]:
    """Judge every learner study of the storage ``url`` (or those named) by the four rules.

    References are computed once per set of test slots. ``holdout_seed``: also run the judged
    trial and the references at their edge parameters on that study seed's test slots (None:
    skip). ``progress(step, steps, what)`` is called before each step (None: quiet).
    """
    jobs = _learner_studies(url, studies or None)
    same = [st.study_name for st, m in jobs
            if holdout_seed is not None and m["seed"] == holdout_seed]
    if same:
        raise LinkadaptError(f"--holdout-seed {holdout_seed} is the study seed of "
                             f"{', '.join(same)}: its test slots are not unseen (pick another)")
    plan = [(st, meta, *_slots(meta, meta["seed"])) for st, meta in jobs]
    n_keys = len({key for _, _, key, _, _ in plan})
    steps = n_keys + (n_keys + len(jobs) if holdout_seed is not None else 0)
    step = 0

    def say(what: str) -> None:
        nonlocal step
        if progress is not None:
            progress(step, steps, what)
        step += 1

    edges: dict[str, dict[str, RefRow]] = {}
    held: dict[str, dict[str, dict[str, Any]]] = {}
    out = []
    for st, meta, key, cfg, seeds in plan:
        if key not in edges:
            say(f"reference edges on {len(seeds)} × {cfg.episode_slots} test slots of seed "
                f"{meta['seed']}")
            edges[key] = reference_rows(cfg, seeds, JUDGED_REFS)
        refs = edges[key]
        rows = [trial_row(t, st.study_name, url)
                for t in st.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))]
        best = judged_trial(rows)
        j = Judgement(st.study_name, learner_label(meta, str(meta["algo"])), len(rows),
                      sum(r["feasible"] for r in rows), best, refs,
                      verdict(best, refs) if best is not None else ["no complete trial"],
                      notes=[f"{n} is feasible nowhere in its range on these slots: the rule "
                             f"to beat it cannot bite" for n in REFERENCE_ROLES["must-beat"]
                             if n not in refs], scenario=scenario_of(cfg),
                      agent_edge=conditioned_edge(st, rows, cfg, seeds)
                      if meta.get("agent") == "conditioned" else None,
                      information=study_information(meta))
        if best is None:
            j.holdout_verdict = list(j.verdict)
        elif holdout_seed is not None:
            _, _, hseeds = _slots(meta, holdout_seed)
            if key not in held:
                say(f"the references at their edges on the test slots of seed {holdout_seed}")
                held[key] = {n: r.run(hseeds) for n, r in refs.items()}
            say(f"{st.study_name}: its trial on the test slots of seed {holdout_seed}")
            j.holdout_seed = holdout_seed
            _holdout(j, url, hseeds, held[key])
        out.append(j)
    return out


def _holdout(j: Judgement, url: str, seeds: list[int],
             ref_summaries: dict[str, dict[str, Any]]) -> None:
    from linkadapt.study.agents import load_trial_policy

    assert j.best is not None
    refs = {n: dataclasses.replace(r, summary=ref_summaries[n]) for n, r in j.refs.items()}
    try:
        policy, scen, _ = load_trial_policy(Path(j.best["artifact_dir"]), storage=url)
    except LinkadaptError as e:
        raise LinkadaptError(f"{j.study}: {str(e).split(' (')[0]} (judge --no-holdout skips "
                             "the out-of-sample run)") from None
    res = _simulate(policy, scen, seeds=seeds, record=True)
    genie = ref_summaries.get("genie", {}).get("energy_fraction")
    sl = res.slots
    # Every rule again on these slots: feasibility, energy, and the diagnostics of this run.
    diag = policy_diagnostics(sl.obs, sl.zeta, sl.blocklength, res.summary, genie)
    j.holdout = {"best trial": {**res.summary, **diag}, **ref_summaries}
    j.holdout_verdict = verdict({**diag, "feasible": bool(res.summary["feasible"]),
                                 "energy_fraction": res.summary["energy_fraction"]}, refs)


# ---- rendering ----------------------------------------------------------------------------

def fmt_fixed(x: float | None, nd: int = 4) -> str:
    """``x`` to ``nd`` decimals, "–" for a figure that does not exist."""
    return fmt(x, decimals=nd, missing="–")


def _rows(j: Judgement, summaries: dict[str, dict[str, Any]], best_label: str) -> list[str]:
    fbl = summaries.get("fbl-la", {}).get("energy_fraction")
    genie = summaries.get("genie", {}).get("energy_fraction")
    lines = []
    for label, s in summaries.items():
        e = s["energy_fraction"]
        param = j.refs[label].param if label in j.refs else ""
        lines.append(f"| {best_label if label == 'best trial' else label} | {param or '–'} | "
                     f"{fmt_fixed(e)} | {fmt_fixed(e / fbl if fbl else None, 2)} | "
                     f"{fmt_fixed(e / genie if genie else None, 1)} | {fmt_fixed(s['f1'], 5)} | "
                     f"{s['feasible_episode_fraction']:.3f} |")
    return lines


def judgement_markdown(js: Sequence[Judgement]) -> str:
    """Each study: the judged trial beside the genie and the edges, the rules, the verdict."""
    head = ["| policy | parameter | energy_fraction | × fbl-la | × genie | f1 | "
            "feasible episodes |", "|---|---|---|---|---|---|---|"]
    out: list[str] = [
        "Edges and the judged trial are chosen here on each study's own test slots, and checked "
        "out of sample below: a diagnostic. `linkadapt rejudge` chooses every parameter on "
        "validation episodes and reports once on two test sets (docs/scenarios.md).", ""]
    for j in js:
        on = f" on {j.scenario}" if j.scenario else ""
        out += [f"## {j.study} ({j.algo}{on}): {j.trials} complete, {j.feasible} feasible", ""]
        b = j.best
        if b is None:
            out += ["No complete trial: nothing to judge.", ""]
            continue
        what = "best feasible trial" if b["feasible"] else "no feasible trial; closest"
        label = f"{what} #{b['number']} (ω1 {b.get('w1', float('nan')):.3f})"
        summaries = {"best trial": b, **{n: r.summary for n, r in j.refs.items()}}
        out += [*head, *_rows(j, summaries, label), "", j.information_line(), ""]
        out.append(f"Its power moves {b.get('obs_dependence_db', 0.0):.1f} dB across the deciles "
                   f"of what it observes (rule: > {DEPENDENCE_DB:g} dB).")
        out += ["", "**Verdict: " + ("counts.**" if not j.verdict
                                     else "does not count: " + "; ".join(j.verdict) + ".**"), "",
                j.causal_line(), ""]
        if (hist := j.history_line()) is not None:
            out += [hist, ""]
        if (edge := j.agent_edge_line()) is not None:
            out += [edge, ""]
        out += [f"Note: {n}." for n in j.notes] + ([""] if j.notes else [])
        if j.holdout:
            ho = j.holdout["best trial"]
            if j.holdout_counts:
                said = "counts.**"
            elif not j.holdout_verdict:
                said = "passes every rule there, but it did not count on the slots above.**"
            else:
                said = "does not count: " + "; ".join(j.holdout_verdict) + ".**"
            out += [f"Out of sample (the test slots of seed {j.holdout_seed}; the trial and the "
                    "edge parameters chosen above; every rule measured again there):", "",
                    *head, *_rows(j, j.holdout, label), "",
                    f"There its power moves {ho['obs_dependence_db']:.1f} dB across the deciles "
                    "of what it observes.", "", "**Out of sample: " + said, ""]
    return "\n".join(out).rstrip() + "\n"


_BEST_KEYS = ("number", "w1", "energy_fraction", "f1", "feasible_episode_fraction",
              "feasible", "obs_dependence_db", "constant_policy", "outage_farming",
              "artifact_dir")


def judgement_dict(j: Judgement) -> dict[str, Any]:
    """A JSON-ready summary of ``j`` (the judged trial's figures, not all its attributes)."""
    return {
        "study": j.study, "algo": j.algo, "trials": j.trials, "feasible": j.feasible,
        "scenario": j.scenario, "counts": j.counts, "verdict": j.verdict,
        "versus_causal": j.versus_causal,
        "agent_edge": j.agent_edge, "information": j.information,
        "best": None if j.best is None else {k: j.best.get(k) for k in _BEST_KEYS},
        "references": {n: {"param": r.params, "energy_fraction": r.summary["energy_fraction"],
                           "f1": r.summary["f1"],
                           "feasible_episode_fraction": r.summary["feasible_episode_fraction"]}
                       for n, r in j.refs.items()},
        "holdout_seed": j.holdout_seed,
        "holdout": {n: {k: s[k] for k in ("energy_fraction", "f1", "feasible_episode_fraction",
                                           "feasible", "obs_dependence_db", "constant_policy",
                                           "outage_farming") if k in s}
                    for n, s in j.holdout.items()},
        "notes": j.notes,
        "holdout_verdict": j.holdout_verdict,
        "holdout_counts": j.holdout_counts,
    }

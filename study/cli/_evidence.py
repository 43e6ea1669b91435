"""Commands that read studies back: ``report``, ``evidence``, ``results``, ``compare`` and
``judge``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

from linkadapt.analysis import FIGURE_FORMATS
from linkadapt.study.core import LinkadaptError

from ._args import EVIDENCE_STORAGE, eta_printer, storage_arg


def cmd_report(a: argparse.Namespace) -> int:
    from linkadapt.analysis import ReportError, format_summary
    from linkadapt.study.evidence import write_study_report
    from linkadapt.study.storage import open_storage

    formats = tuple(x.strip().lower() for x in a.format.split(",") if x.strip())
    bad = [f for f in formats if f not in FIGURE_FORMATS] or ([] if formats else [a.format])
    if bad:  # before any storage is read: a typo costs nothing
        raise LinkadaptError(f"--format {', '.join(bad)}: not a figure format (choose from "
                             f"{', '.join(FIGURE_FORMATS)})")
    open_storage(a.storage, create=False)  # a missing storage fails here, in one line
    try:
        res = write_study_report(a.storage, studies=a.studies or None, out_dir=a.out,
                                 formats=formats)
    except ReportError as e:
        raise LinkadaptError(str(e)) from None
    print(format_summary(res.fronts.summary))
    missing = res.missing_artifacts
    if missing:
        print(f"\n{len(missing)} trial(s) have missing artifacts (listed in REPORT.md)")
    print(f"\nreport written to {a.out}")
    return 0


def cmd_results(a: argparse.Namespace) -> int:
    if a.robustness_episodes < 0:
        raise LinkadaptError("--robustness-episodes must be >= 0")
    if a.plan == "scenarios":
        from linkadapt.study.evidence import write_scenarios

        # the edge-on-test diagnostic: docs/scenarios.md is `rejudge`'s (chosen on validation)
        out = a.out or "results/diagnostics/scenarios-edge-on-test.md"
        done = write_scenarios(a.storage, out, robustness_episodes=a.robustness_episodes,
                               progress=eta_printer())
        trained = sum(bool(r.learners) for r in done)
        print(f"edge-on-test diagnostic written to {out} ({trained} of {len(done)} scenarios "
              "trained; every parameter chosen on the test slots themselves: the verdicts are "
              "`linkadapt rejudge`'s docs/scenarios.md)")
        return 0
    from linkadapt.study.evidence import write_results

    out = a.out or "docs/results.md"
    write_results(a.storage, out, a.results)
    print(f"results written to {out}")
    return 0


def cmd_evidence(a: argparse.Namespace) -> int:
    from linkadapt.study.evidence import run_evidence
    from linkadapt.study.evidence._plan import plan_progress, plan_studies, progress_lines

    only = tuple(a.only or ())
    if a.list:
        studies = plan_studies(a.storage, a.results, a.plan, only, a.part)
        print("\n".join(progress_lines(plan_progress(a.storage, studies))))
        return 0
    run_evidence(a.storage, a.results, a.part, a.plan, only, progress=eta_printer())
    return 0


def _finite(x: Any) -> Any:
    """NaN and infinities as null, everywhere in ``x`` (strict JSON)."""
    import math

    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    return x


def cmd_compare(a: argparse.Namespace) -> int:

    from linkadapt.analysis import comparison_markdown
    from linkadapt.study.evidence import compare_studies

    c = compare_studies(a.storage, a.studies, None if a.edge == "none" else a.edge)
    if a.json:
        print(json.dumps(_finite(dataclasses.asdict(c)), allow_nan=False))
        return 0
    text = comparison_markdown(c)
    if len(c.fronts) == 2:
        text += (f"\n\n{c.fronts[1].study} / {c.fronts[0].study}: training steps "
                 f"{c.ratio('training_steps'):.3f}×, HV {c.ratio('hv'):.4f}×"
                 + (f", HV in box {c.ratio('hv_box'):.4f}×" if c.box is not None else ""))
    print(text)
    if a.out:
        _write_generated(a.out, ["compare", "--storage", a.storage,
                                 *[x for s in a.studies for x in ("--study", s)],
                                 "--edge", a.edge], text)
    return 0


def _write_generated(out: str, argv: list[str], text: str) -> None:
    """``text`` to ``out``, under a comment naming the command that wrote it (password
    redacted), the date and the machine."""
    import platform
    import time

    from linkadapt.study.storage import redact

    cmd = " ".join(["linkadapt", *(redact(x) for x in argv)])
    Path(out).write_text(f"<!-- written by `{cmd} --out {out}` on {time.strftime('%Y-%m-%d')}, "
                         f"{platform.machine()}; do not edit -->\n\n{text}\n")
    print(f"written to {out}", file=sys.stderr)


def cmd_judge(a: argparse.Namespace) -> int:
    from linkadapt.study.evidence import judge_studies, judgement_dict, judgement_markdown

    if a.out and a.json:
        raise LinkadaptError("--out writes the Markdown; it cannot be combined with --json")
    if a.out and not Path(a.out).resolve().parent.is_dir():
        raise LinkadaptError(f"--out {a.out}: its folder does not exist")
    say = eta_printer()
    js = judge_studies(a.storage, a.studies, None if a.no_holdout else a.holdout_seed,
                       progress=None if a.json else say)
    if a.json:
        print(json.dumps(_finite([judgement_dict(j) for j in js]), allow_nan=False))
        return 0
    text = judgement_markdown(js)
    print(text, end="")
    if a.out:
        holdout = ["--no-holdout"] if a.no_holdout else ["--holdout-seed", str(a.holdout_seed)]
        _write_generated(a.out, ["judge", "--storage", a.storage,
                                 *[x for s in a.studies or () for x in ("--study", s)],
                                 *holdout], text.rstrip())
    return 0


def add_report(sub: argparse._SubParsersAction) -> None:
    rp = sub.add_parser("report", help="Pareto fronts, CDFs and CSV tables of the studies")
    storage_arg(rp)
    rp.add_argument("--studies", nargs="*", default=None,
                    help="studies to include (default: every study)")
    rp.add_argument("--out", default="results/report",
                    help="output folder (default: %(default)s)")
    rp.add_argument("--format", default="png",
                    help="comma-separated figure formats: " + ",".join(FIGURE_FORMATS)
                         + " (default: %(default)s)")
    rp.set_defaults(func=cmd_report)


def add_evidence(sub: argparse._SubParsersAction) -> None:
    from linkadapt.study.evidence._plan import PLANS, plan_description

    ev = sub.add_parser("evidence", help="train the studies of an evidence plan (resumable)")
    storage_arg(ev, EVIDENCE_STORAGE, "storage of the evidence studies")
    ev.add_argument("--results", default="results/evidence",
                    help="artifact root (default: %(default)s)")
    ev.add_argument("--part", default="1/1",
                    help="K/N: run the K-th of N interleaved shares (one process per core)")
    ev.add_argument("--plan", default="formulation", metavar="NAME|FILE.toml",
                    help="a built-in plan (" + "; ".join(
                        f"{name}: {plan_description(name)}" for name in PLANS)
                    + ") or a plan file of your own (docs/extending.md; default: %(default)s)")
    ev.add_argument("--only", action="append", metavar="PATTERN",
                    help="run only the plan's studies whose name or label matches this shell "
                         "pattern ('sac-sbx-h10f-*', '*/block'); repeatable")
    ev.add_argument("--list", action="store_true",
                    help="print each selected study's progress in the storage; train nothing")
    ev.set_defaults(func=cmd_evidence)
    from ._store import add_store_commands

    add_store_commands(ev, type(ev))


def add_results(sub: argparse._SubParsersAction) -> None:
    rs = sub.add_parser("results", help="docs/results.md from the evidence studies")
    storage_arg(rs, EVIDENCE_STORAGE, "storage of the evidence studies")
    rs.add_argument("--results", default="results/evidence", help="their artifact root")
    rs.add_argument("--plan", default="formulation", choices=["formulation", "scenarios"],
                    help="which plan's evidence: formulation (docs/results.md) or scenarios "
                         "(the edge-on-test diagnostic, every parameter chosen on the test "
                         "slots; the verdicts are `rejudge`'s; default: %(default)s)")
    rs.add_argument("--out", default=None,
                    help="output (default: docs/results.md, or "
                         "results/diagnostics/scenarios-edge-on-test.md)")
    rs.add_argument("--robustness-episodes", type=int, default=0, metavar="N",
                    help="with --plan scenarios: also the robustness matrix of the judged "
                         "policies, on N test episodes per scenario (default: 0, none)")
    rs.set_defaults(func=cmd_results)


def add_compare(sub: argparse._SubParsersAction) -> None:
    cp = sub.add_parser("compare", help="fronts of studies on the same test slots, with the "
                        "training steps each cost (e.g. --agent per-trial vs conditioned)")
    storage_arg(cp)
    cp.add_argument("--study", dest="studies", action="append", required=True,
                    help="a study to compare (give two or more)")
    cp.add_argument("--edge", default="fbl-la",
                    help="reference whose feasibility edge bounds the HV box, or 'none' "
                         "(default: %(default)s)")
    cp.add_argument("--json", action="store_true", help="machine-readable output")
    cp.add_argument("--out", default=None, help="also write the Markdown to this file")
    cp.set_defaults(func=cmd_compare)


def add_judge(sub: argparse._SubParsersAction) -> None:
    from linkadapt.study.evidence import HOLDOUT_SEED

    jd = sub.add_parser("judge", help="does a study's best learned policy count? feasible, "
                        "beats const and fbl-la at their edges, acts on its observation; the "
                        "genie beside it, and the same on unseen slots")
    storage_arg(jd)
    jd.add_argument("--study", dest="studies", action="append", default=None,
                    help="a learner study to judge (repeatable; default: every learner study)")
    jd.add_argument("--holdout-seed", type=int, default=HOLDOUT_SEED,
                    help="study seed of the second, unseen test set (default: %(default)s)")
    jd.add_argument("--no-holdout", action="store_true", help="skip the second test set")
    jd.add_argument("--json", action="store_true", help="machine-readable output")
    jd.add_argument("--out", default=None, help="also write the Markdown to this file")
    jd.set_defaults(func=cmd_judge)


def cmd_robustness(a: argparse.Namespace) -> int:
    from linkadapt.study.evidence import matrix_markdown, robustness_matrix
    from linkadapt.study.evidence._robustness import ROBUSTNESS_REFS

    say = eta_printer()
    refs = a.reference if a.reference is not None else ROBUSTNESS_REFS
    cells = robustness_matrix(refs, a.model, a.formulation, a.scenario or None, a.episodes,
                              a.seed, a.storage, say)
    if a.json:
        print(json.dumps([dataclasses.asdict(c) for c in cells], allow_nan=False))
    else:
        print(matrix_markdown(cells))
    return 0


def add_robustness(sub: argparse._SubParsersAction) -> None:
    from linkadapt.envs import FORMULATIONS

    rb = sub.add_parser("robustness", help="each policy chosen on one scenario, run unchanged on "
                        "every scenario of the suite (energy / feasible share per cell)")
    rb.add_argument("--reference", action="append", default=None,
                    help="a reference, at its edge on each training scenario (repeatable; "
                         "default: fbl-la, causal and causal-h)")
    rb.add_argument("--model", action="append", default=[], metavar="PATH",
                    help="a trial folder: its policy on every scenario (repeatable)")
    rb.add_argument("--scenario", action="append", default=None, metavar="NAME",
                    help="scenarios of the matrix (repeatable; default: the whole suite)")
    rb.add_argument("--formulation", default="aligned", choices=list(FORMULATIONS),
                    help="formulation of the references (default: %(default)s)")
    rb.add_argument("--episodes", type=int, default=200,
                    help="test episodes per cell (default: %(default)s)")
    rb.add_argument("--seed", type=int, default=0, help="study seed of the test slots "
                    "(default: %(default)s)")
    rb.add_argument("--storage", default=None, help="storage of the models' studies, to check "
                    "their SHA-256 (default: the one each trial.json names)")
    rb.add_argument("--json", action="store_true", help="machine-readable output")
    rb.set_defaults(func=cmd_robustness)


def cmd_rejudge(a: argparse.Namespace) -> int:
    from linkadapt.study.evidence._rejudge import rejudge, write_scenarios_doc
    from linkadapt.study.storage import open_storage

    if a.limit is not None and a.limit < 0:
        raise LinkadaptError("--limit must be >= 0")
    open_storage(a.storage, create=False)  # a missing storage fails here, in one line
    if not a.doc_only:
        done, _ = rejudge(a.storage, a.results, a.judged, labels=a.label or None,
                          limit=a.limit, progress=eta_printer())
        print(f"{len(done)} policies judged into {a.judged}")
    out = write_scenarios_doc(a.storage, a.results, a.judged, a.out)
    print(f"verdicts written to {out} and {out.with_suffix('.csv')}")
    return 0


def add_rejudge(sub: argparse._SubParsersAction) -> None:
    rj = sub.add_parser("rejudge", help="every landed seed study and reference: parameters "
                        "chosen on validation, reported on two test sets (docs/scenarios.md)")
    storage_arg(rj, "sqlite:///results/scenarios/scenarios.db", "storage of the seed studies")
    rj.add_argument("--results", default="results/scenarios",
                    help="their artifact root (default: %(default)s)")
    rj.add_argument("--judged", default="results/scenarios/judged",
                    help="where each judged policy's file goes (default: %(default)s)")
    rj.add_argument("--out", default="docs/scenarios.md",
                    help="the verdicts' Markdown; the CSV goes beside it (default: %(default)s)")
    rj.add_argument("--label", action="append", metavar="LEARNER",
                    help="judge only these learners' seeds (repeatable; references always)")
    rj.add_argument("--limit", type=int, default=None, metavar="N",
                    help="judge at most N policies, then write the doc")
    rj.add_argument("--doc-only", action="store_true",
                    help="judge nothing: write the doc from the judged files")
    rj.set_defaults(func=cmd_rejudge)

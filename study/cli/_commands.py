"""``linkadapt run | status | report | demo``, generated from the library's dataclasses."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import typing
from pathlib import Path
from typing import Any

from linkadapt.study.core import LinkadaptError, table

_SKIP = {"scenario", "progress"}
_ALIASES = {"results": ["--artifacts"], "w1": [], "storage": []}


def _arg_type(tp: Any) -> type:
    args = [a for a in typing.get_args(tp) if a is not type(None)]
    return args[0] if args else tp


def _algo_choices() -> list[str]:
    from linkadapt.study.agents import ALGORITHMS

    return list(ALGORITHMS)


def _preset_choices() -> list[str]:
    from linkadapt.study.run import PRESETS

    return list(PRESETS)


def _sampler_choices() -> list[str]:
    from linkadapt.study.run import SAMPLERS

    return list(SAMPLERS)


def _space_choices() -> list[str]:
    from linkadapt.study.agents import SPACES

    return list(SPACES)


def _agent_choices() -> list[str]:
    from linkadapt.study.run import AGENTS

    return list(AGENTS)


#: Options whose values are a closed list, shown by ``--help`` and checked by argparse.
_CHOICES = {"algo": _algo_choices, "preset": _preset_choices, "sampler": _sampler_choices,
            "space": _space_choices, "agent": _agent_choices}


def add_study_config_args(p: argparse.ArgumentParser) -> None:
    """One flag per ``StudyConfig`` field, with its type, default and documentation."""
    from linkadapt.study.run import StudyConfig

    hints = typing.get_type_hints(StudyConfig)
    for f in dataclasses.fields(StudyConfig):
        if f.name in _SKIP:
            continue
        flags = [f"--{f.name.replace('_', '-')}", *_ALIASES.get(f.name, [])]
        default = f.default
        doc = f.metadata["doc"]
        if "default" not in doc:  # a doc that explains its default is not told it twice
            doc += f" (default: {default})"
        kw: dict[str, Any] = {}
        if f.name in _CHOICES:  # listed, and checked by StudyConfig.validate (its own message)
            kw["metavar"] = "{" + ",".join(_CHOICES[f.name]()) + "}"
        p.add_argument(*flags, dest=f.name, type=_arg_type(hints[f.name]), default=default,
                       help=doc, **kw)


def add_scenario_args(p: argparse.ArgumentParser) -> None:
    """``--formulation NAME`` (the base scenario) and ``--set KEY=VALUE`` overrides on top."""
    from linkadapt.envs import FORMULATIONS

    p.add_argument("--formulation", default="paper", choices=list(FORMULATIONS),
                   help="base scenario: paper (eq. 11, as published) or aligned "
                        "(docs/model.md); --set overrides apply on top (default: paper)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario setting (see `linkadapt scenario`)")


def _study_config(a: argparse.Namespace) -> Any:
    from linkadapt.envs import formulation
    from linkadapt.study.run import StudyConfig

    kw = {f.name: getattr(a, f.name) for f in dataclasses.fields(StudyConfig)
          if f.name not in _SKIP}
    return StudyConfig(scenario=formulation(a.formulation).with_overrides(a.sets),
                       progress=not a.no_progress, **kw)


def cmd_run(a: argparse.Namespace) -> int:
    from linkadapt.study.run import run_study
    from linkadapt.study.storage import redact

    cfg = _study_config(a)
    res = run_study(cfg)
    c = res.counts
    line = (f"study {res.name} ({redact(cfg.storage)}): {c['complete']}/{cfg.target} complete, "
            f"{c['feasible']} feasible, {c['fail']} failed, {c['surplus']} surplus")
    print(line)
    if res.interrupted:
        print("interrupted: finished trials are kept; run the same command to resume",
              file=sys.stderr)
        return 130
    return 0


def cmd_status(a: argparse.Namespace) -> int:
    from linkadapt.study.evidence import study_status, verify_study

    if a.verify:
        problems = verify_study(a.storage, a.study)
        if a.json:
            print(json.dumps(problems, allow_nan=False))
        for p in problems if not a.json else []:
            print(f"{p['study']} trial {p['number']}: {p['problem']}")
        if problems:
            raise LinkadaptError(
                f"{len(problems)} stored result(s) disagree with their trial's metrics.json"
            )
        if not a.json:
            print("verified: every complete trial's stored objectives and constraint equal its "
                  "metrics.json")
        return 0
    rows = study_status(a.storage, a.study)
    if a.json:
        print(json.dumps(rows, default=float))
        return 0
    if not rows:
        print("no studies")
        return 0
    print(table(rows, ["study", "algo", "preset", "complete", "running", "failed", "surplus",
                       "feasible"]))
    for r in rows:
        if r["best"]:
            print(f"\n{r['study']}: best feasible trade-offs (non-dominated, by energy)")
            print(table(r["best"], ["number", "f1", "energy_fraction", "param", "value"]))
    return 0


def cmd_report(a: argparse.Namespace) -> int:
    from linkadapt.analysis import ReportError, format_summary
    from linkadapt.study.evidence import write_study_report
    from linkadapt.study.storage import open_storage

    storage = open_storage(a.storage, create=False)
    formats = tuple(x.strip() for x in a.format.split(",") if x.strip())
    try:
        res = write_study_report(storage, studies=a.studies or None, out_dir=a.out,
                                 formats=formats)
    except ReportError as e:
        raise LinkadaptError(str(e)) from None
    print(format_summary(res.fronts.summary))
    missing = res.missing_artifacts
    if missing:
        print(f"\n{len(missing)} trial(s) have missing artifacts (listed in REPORT.md)")
    print(f"\nreport written to {a.out}")
    return 0


def cmd_demo(a: argparse.Namespace) -> int:
    from linkadapt.analysis import format_summary
    from linkadapt.study.evidence import run_demo

    res = run_demo(a.storage, a.results, a.jobs, a.out, progress=not a.no_progress)
    print(format_summary(res.fronts.summary))
    print(f"\nreport: {res.report_md}")
    return 0


def cmd_delete(a: argparse.Namespace) -> int:
    import optuna

    from linkadapt.study.storage import open_storage, redact, with_retries

    storage = open_storage(a.storage, create=False)
    names = {s.study_name for s in optuna.get_all_study_summaries(storage)}
    if a.study not in names:  # any study may be deleted, linkadapt's or not
        raise LinkadaptError(f"no study '{a.study}' in {redact(a.storage)}")
    if not a.yes:
        if not sys.stdin.isatty():
            raise LinkadaptError("refusing to delete without confirmation: add --yes")
        answer = input(f"delete study '{a.study}' and all its trials from "
                       f"{redact(a.storage)}? [y/N] ")
        if answer.strip().lower() not in ("y", "yes"):
            print("not deleted")
            return 1
    with_retries(lambda: optuna.delete_study(study_name=a.study, storage=storage))
    print(f"deleted study '{a.study}' from {redact(a.storage)} (its artifact folder, if any, "
          "is left in place)")
    return 0


def cmd_results(a: argparse.Namespace) -> int:
    from linkadapt.study.evidence import write_results

    write_results(a.storage, a.out, a.results)
    print(f"results written to {a.out}")
    return 0


def cmd_evidence(a: argparse.Namespace) -> int:
    from linkadapt.study.evidence import run_evidence

    run_evidence(a.storage, a.results, a.part)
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
    import dataclasses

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
    import time

    from linkadapt.study.evidence import judge_studies, judgement_dict, judgement_markdown

    if a.out and a.json:
        raise LinkadaptError("--out writes the Markdown; it cannot be combined with --json")
    if a.out and not Path(a.out).resolve().parent.is_dir():
        raise LinkadaptError(f"--out {a.out}: its folder does not exist")
    t0 = time.monotonic()

    def say(step: int, steps: int, what: str) -> None:
        spent = time.monotonic() - t0
        eta = f", ETA {spent / step * (steps - step):.0f} s" if step else ""
        print(f"[{step + 1}/{steps}, {spent:.0f} s{eta}] {what}", file=sys.stderr, flush=True)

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


def cmd_dashboard(a: argparse.Namespace) -> int:
    from linkadapt.study.evidence import serve

    serve(a.storage, a.results, a.host, a.port)
    return 0


EVIDENCE_STORAGE = "sqlite:///results/evidence.db"


def register(sub: argparse._SubParsersAction) -> None:
    """Add the study commands to the ``linkadapt`` parser."""
    _register_study_commands(sub)
    _register_evidence_commands(sub)
    _register_tool_commands(sub)


def _storage(p: argparse.ArgumentParser, default: str | None = None,
             what: str = "storage URL") -> None:
    from linkadapt.study.storage import DEFAULT_STORAGE

    p.add_argument("--storage", default=default or DEFAULT_STORAGE,
                   help=what + " (default: %(default)s)")


def _register_study_commands(sub: argparse._SubParsersAction) -> None:
    run = sub.add_parser("run", help="run or resume a study (Algorithm 1)")
    add_study_config_args(run)
    add_scenario_args(run)
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.set_defaults(func=cmd_run)

    st = sub.add_parser("status", help="trials by state and best trade-offs of each study")
    _storage(st)
    st.add_argument("--study", default=None, help="one study (default: every study)")
    st.add_argument("--json", action="store_true", help="machine-readable output")
    st.add_argument("--verify", action="store_true",
                    help="check that every complete trial's stored objectives and constraint "
                         "equal its metrics.json (exit 2 on any mismatch)")
    st.set_defaults(func=cmd_status)

    rp = sub.add_parser("report", help="Pareto fronts, CDFs and CSV tables of the studies")
    _storage(rp)
    rp.add_argument("--studies", nargs="*", default=None,
                    help="studies to include (default: every study)")
    rp.add_argument("--out", default="results/report",
                    help="output folder (default: %(default)s)")
    rp.add_argument("--format", default="png",
                    help="comma-separated figure formats: png,pdf (default: %(default)s)")
    rp.set_defaults(func=cmd_report)

    de = sub.add_parser("delete", help="remove a study and its trials from a storage")
    _storage(de)
    de.add_argument("--study", required=True, help="name of the study to delete")
    de.add_argument("--yes", action="store_true", help="do not ask for confirmation")
    de.set_defaults(func=cmd_delete)


def _register_tool_commands(sub: argparse._SubParsersAction) -> None:
    from linkadapt.study.evidence import HOLDOUT_SEED

    cp = sub.add_parser("compare", help="fronts of studies on the same test slots, with the "
                        "training steps each cost (e.g. --agent per-trial vs conditioned)")
    _storage(cp)
    cp.add_argument("--study", dest="studies", action="append", required=True,
                    help="a study to compare (give two or more)")
    cp.add_argument("--edge", default="fbl-la",
                    help="reference whose feasibility edge bounds the HV box, or 'none' "
                         "(default: %(default)s)")
    cp.add_argument("--json", action="store_true", help="machine-readable output")
    cp.add_argument("--out", default=None, help="also write the Markdown to this file")
    cp.set_defaults(func=cmd_compare)

    jd = sub.add_parser("judge", help="does a study's best learned policy count? feasible, "
                        "beats const and fbl-la at their edges, acts on its observation; the "
                        "genie beside it, and the same on unseen slots")
    _storage(jd)
    jd.add_argument("--study", dest="studies", action="append", default=None,
                    help="a learner study to judge (repeatable; default: every learner study)")
    jd.add_argument("--holdout-seed", type=int, default=HOLDOUT_SEED,
                    help="study seed of the second, unseen test set (default: %(default)s)")
    jd.add_argument("--no-holdout", action="store_true", help="skip the second test set")
    jd.add_argument("--json", action="store_true", help="machine-readable output")
    jd.add_argument("--out", default=None, help="also write the Markdown to this file")
    jd.set_defaults(func=cmd_judge)

    db = sub.add_parser("dashboard", help="optuna-dashboard over the storage, feasible trials "
                        "as best trials (pip install optuna-dashboard)")
    _storage(db)
    db.add_argument("--results", default="results",
                    help="artifact root; its .artifacts/ is the artifact store (default: "
                         "%(default)s)")
    db.add_argument("--host", default="127.0.0.1", help="address to listen on (default: "
                    "%(default)s)")
    db.add_argument("--port", type=int, default=8080, help="port (default: %(default)s)")
    db.set_defaults(func=cmd_dashboard)

    dm = sub.add_parser("demo", help="quick studies of sac, ql and the references, then a report")
    _storage(dm)
    dm.add_argument("--results", default="results",
                    help="artifact root (default: %(default)s)")
    dm.add_argument("--jobs", type=int, default=2,
                    help="worker processes per study (default: %(default)s)")
    dm.add_argument("--out", default="results/report",
                    help="report folder (default: %(default)s)")
    dm.add_argument("--no-progress", action="store_true", help="no progress bars")
    dm.set_defaults(func=cmd_demo)


def _register_evidence_commands(sub: argparse._SubParsersAction) -> None:
    ev = sub.add_parser("evidence", help="train the studies behind docs/results.md (resumable)")
    _storage(ev, EVIDENCE_STORAGE, "storage of the evidence studies")
    ev.add_argument("--results", default="results/evidence",
                    help="artifact root (default: %(default)s)")
    ev.add_argument("--part", default="1/1",
                    help="K/N: run the K-th of N interleaved shares (one process per core)")
    ev.set_defaults(func=cmd_evidence)

    rs = sub.add_parser("results", help="docs/results.md from the evidence studies")
    _storage(rs, EVIDENCE_STORAGE, "storage of the evidence studies")
    rs.add_argument("--results", default="results/evidence", help="their artifact root")
    rs.add_argument("--out", default="docs/results.md", help="output (default: %(default)s)")
    rs.set_defaults(func=cmd_results)

"""Commands on studies: ``run``, ``status``, ``delete`` and ``demo``.
"""

from __future__ import annotations

import argparse
import json
import sys

from linkadapt.study.core import LinkadaptError, table

from ._args import add_scenario_args, add_study_config_args, storage_arg, study_config


def cmd_run(a: argparse.Namespace) -> int:
    from linkadapt.study.run import run_study
    from linkadapt.study.storage import redact

    cfg = study_config(a)
    res = run_study(cfg)
    c = res.counts
    line = (f"study {res.name} ({redact(cfg.storage)}): {c['complete']}/{cfg.target} complete, "
            f"{c['feasible']} feasible, {c['fail']} failed, {c['surplus']} surplus"
            + (f", {c['pruned']} pruned" if c.get("pruned") else ""))
    print(line)
    for d in res.dropped:  # never silently: these configurations are not in the study
        print(f"configuration {d.describe()}; it is not re-queued again")
    if res.interrupted:
        print("interrupted: finished trials are kept; run the same command to resume",
              file=sys.stderr)
        return 130
    if res.timed_out and c["complete"] < cfg.target:
        print(f"stopped at --timeout {cfg.timeout:g} s: run the same command to carry on",
              file=sys.stderr)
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
    print(table([{**r, "dropped": len(r["dropped"])} for r in rows],
                ["study", "algo", "preset", "complete", "running", "failed", "surplus",
                 "pruned", "feasible", "dropped"]))
    for r in rows:
        for d in r["dropped"]:
            print(f"{r['study']}: configuration {d['text']}")
    for r in rows:
        if r["best"]:
            print(f"\n{r['study']}: best feasible trade-offs (non-dominated, by energy)")
            print(table(r["best"], ["number", "f1", "energy_fraction", "param", "value"]))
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

    from linkadapt.study.storage import open_storage, redact, running_workers, with_retries

    storage = open_storage(a.storage, create=False)
    names = {s.study_name for s in optuna.get_all_study_summaries(storage)}
    if a.study not in names:  # any study may be deleted, linkadapt's or not
        raise LinkadaptError(f"no study '{a.study}' in {redact(a.storage)}")
    live = running_workers(optuna.load_study(study_name=a.study, storage=storage))
    if live and not a.force:
        who = ", ".join(sorted(set(live))[:3]) + (", ..." if len(set(live)) > 3 else "")
        raise LinkadaptError(
            f"study '{a.study}' has {len(live)} trial(s) running (worker {who}): stop that run "
            "first, or add --force (the run then stops, and its trials in flight are lost)")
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


def add_run(sub: argparse._SubParsersAction) -> None:
    run = sub.add_parser("run", help="run or resume a study (Algorithm 1)")
    add_study_config_args(run)
    add_scenario_args(run)
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.set_defaults(func=cmd_run)


def add_status(sub: argparse._SubParsersAction) -> None:
    st = sub.add_parser("status", help="trials by state and best trade-offs of each study")
    storage_arg(st)
    st.add_argument("--study", default=None, help="one study (default: every study)")
    st.add_argument("--json", action="store_true", help="machine-readable output")
    st.add_argument("--verify", action="store_true",
                    help="check that every complete trial's stored objectives and constraint "
                         "equal its metrics.json (exit 2 on any mismatch)")
    st.set_defaults(func=cmd_status)


#: Columns of ``linkadapt trials`` by default (``--columns`` names any of the trials table's).
TRIAL_COLUMNS = ("study", "number", "state", "w1", "param", "param_value", "f1",
                 "energy_fraction", "feasible", "feasible_episode_fraction")


def cmd_trials(a: argparse.Namespace) -> int:
    """Every trial of the studies, one row each, as a table, CSV or JSON (``optuna trials -f``)."""
    import math

    from linkadapt.analysis import ReportError
    from linkadapt.study.evidence import load_trials

    try:
        df = load_trials(a.storage, a.studies or None)
    except ReportError as e:
        raise LinkadaptError(str(e)) from None
    cols = [c.strip() for c in a.columns.split(",") if c.strip()] if a.columns \
        else list(TRIAL_COLUMNS)
    unknown = [c for c in cols if c not in df.columns]
    if unknown:
        raise LinkadaptError(f"no column {', '.join(unknown)} in the trials table (it has: "
                             f"{', '.join(df.columns)})")
    df = df[cols]
    if a.format == "csv":
        sys.stdout.write(df.to_csv(index=False))
        return 0
    records = [{k: (None if isinstance(v, float) and not math.isfinite(v) else
                    v.item() if hasattr(v, "item") else v) for k, v in r.items()}
               for r in df.to_dict("records")]
    if a.format == "json":
        print(json.dumps(records, allow_nan=False, default=str))
    else:
        print(table(records, cols) if records else "no trials")
    return 0


def add_trials(sub: argparse._SubParsersAction) -> None:
    tr = sub.add_parser("trials", help="every trial of the studies, as a table, CSV or JSON")
    storage_arg(tr)
    tr.add_argument("--study", dest="studies", action="append", default=[],
                    help="a study (repeat; default: every study)")
    tr.add_argument("--format", "-f", default="table", choices=["table", "csv", "json"],
                    help="output format (default: %(default)s)")
    tr.add_argument("--columns", default=None,
                    help="comma-separated columns of the trials table (default: "
                         + ",".join(TRIAL_COLUMNS) + ")")
    tr.set_defaults(func=cmd_trials)


def add_delete(sub: argparse._SubParsersAction) -> None:
    de = sub.add_parser("delete", help="remove a study and its trials from a storage")
    storage_arg(de)
    de.add_argument("--study", required=True, help="name of the study to delete")
    de.add_argument("--force", action="store_true",
                    help="delete even while trials run (their run stops; default: refuse)")
    de.add_argument("--yes", action="store_true", help="do not ask for confirmation")
    de.set_defaults(func=cmd_delete)


def add_demo(sub: argparse._SubParsersAction) -> None:
    dm = sub.add_parser("demo", help="quick studies of sac, ql and the references, then a report")
    storage_arg(dm)
    dm.add_argument("--results", default="results",
                    help="artifact root (default: %(default)s)")
    dm.add_argument("--jobs", type=int, default=2,
                    help="worker processes per study (default: %(default)s)")
    dm.add_argument("--out", default="results/report",
                    help="report folder (default: %(default)s)")
    dm.add_argument("--no-progress", action="store_true", help="no progress bars")
    dm.set_defaults(func=cmd_demo)

"""Commands that need no study: ``evaluate`` (a reference or a saved model), ``scenario``
(every setting), and ``dashboard``.
"""

from __future__ import annotations

import argparse
import json
import sys

from linkadapt.study.core import key_value_table

from ._args import add_scenario_args, storage_arg


def cmd_dashboard(a: argparse.Namespace) -> int:
    from linkadapt.study.evidence import serve

    serve(a.storage, a.results, a.host, a.port)
    return 0


def cmd_evaluate(a: argparse.Namespace) -> int:
    from linkadapt.study.evidence import (
        EvalRequest,
        evaluate,
        parse_params,
        scenario_from_cli,
    )

    req = EvalRequest(
        policy=a.policy, params=parse_params(a.param), model=a.model, episodes=a.episodes,
        seed=a.seed, scenario=scenario_from_cli(a.sets, a.steps, a.formulation, a.scenario),
        overrides=tuple(a.sets) + ((f"episode_slots={a.steps}",) if a.steps is not None else ()),
        storage=a.storage, trust_model=a.trust_model, scenario_name=a.scenario,
    )
    _, out = evaluate(req)
    if a.json:
        print(json.dumps(out, allow_nan=False))
    else:
        shown = {k: v for k, v in out.items() if k not in ("params",)}
        used = " ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                        for k, v in (out.get("params") or {}).items())
        print(key_value_table(shown, title=f"evaluate {out['policy']} {used}".rstrip()))
        if a.policy and not out["feasible"]:
            _infeasible_hint(a.policy, out.get("params") or {})
    return 0


def _infeasible_hint(policy: str, params: dict) -> None:
    """A reference run infeasible (often at a default parameter): say which way to move."""
    from linkadapt.envs import SWEEP_PARAMS

    sweep = SWEEP_PARAMS.get(policy)
    if sweep is None or sweep.name not in params:
        return
    print(f"note: {policy} at {sweep.name}={params[sweep.name]:g} is infeasible on these "
          f"episodes; feasibility rises with {sweep.name} (range {sweep.low:g} to "
          f"{sweep.high:g}): try --param {sweep.name}=..., or see its feasibility edge in "
          "`linkadapt judge`", file=sys.stderr)


def cmd_scenario(a: argparse.Namespace) -> int:
    from linkadapt.envs import field_docs
    from linkadapt.study.evidence import scenario_from_cli

    cfg = scenario_from_cli(a.sets, None, a.formulation, a.scenario)
    if a.json:
        print(cfg.to_json())
        return 0
    if a.markdown:
        print(scenario_markdown(cfg))
        return 0
    docs = field_docs()
    width = max(map(len, docs))
    # every field, the sparse ones (stored only when set, e.g. obs_history) included
    for k in docs:
        v = getattr(cfg, k)
        print(f"{k.ljust(width)}  {str(v).ljust(10)}  {docs[k]}")
    print()
    print(suite_text())
    return 0


def suite_text() -> str:
    """The scenario suite as ``linkadapt scenario`` lists it: name, meaning, what it sets."""
    from linkadapt.envs import SCENARIOS

    width = max(map(len, SCENARIOS))
    lines = ["named scenarios (--scenario NAME; a learned result is stated per scenario):"]
    for s in SCENARIOS.values():
        sets = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                         for k, v in s.overrides.items()) or "no change"
        lines.append(f"  {s.name.ljust(width)}  {s.meaning} [{sets}]")
    return "\n".join(lines)


def scenario_markdown(cfg: object | None = None) -> str:
    """Every field of ``ScenarioConfig`` (sparse ones included) with ``cfg``'s value and its
    meaning: the settings table of docs/cli.md, generated from the dataclass."""
    import dataclasses

    from linkadapt.envs import ScenarioConfig, field_docs

    cfg = cfg or ScenarioConfig()
    docs = field_docs()
    rows = ["| setting | default | meaning |", "|---|---|---|"]
    rows += [f"| `{f.name}` | `{getattr(cfg, f.name)}` | {docs[f.name]} |"
             for f in dataclasses.fields(ScenarioConfig)]
    return "\n".join(rows)


def add_evaluate(sub: argparse._SubParsersAction) -> None:
    from linkadapt.envs import REFERENCE_POLICIES

    ev = sub.add_parser("evaluate", help="test a reference policy or a saved model")
    src = ev.add_mutually_exclusive_group(required=True)
    src.add_argument("--policy", choices=list(REFERENCE_POLICIES), help="a reference policy")
    src.add_argument("--model", metavar="PATH",
                     help="a trial's model file or folder, or a study's shared-agent folder")
    ev.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                    help="a reference's parameter, e.g. margin_db=10 (repeatable)")
    ev.add_argument("--episodes", type=int, default=1000,
                    help="test episodes (default: %(default)s)")
    ev.add_argument("--steps", type=int, default=None,
                    help="slots per episode S (default: the scenario's)")
    ev.add_argument("--seed", type=int, default=0,
                    help="seed of the test episodes (default: %(default)s, a study's test set)")
    ev.add_argument("--json", action="store_true", help="one line of strict JSON")
    ev.add_argument("--storage", default=None,
                    help="storage of the model's study, to check the model's SHA-256 "
                         "(default: the one its trial.json names)")
    ev.add_argument("--trust-model", action="store_true",
                    help="load a model whose hash cannot be checked: model files are code "
                         "(SB3 unpickles them), so only from a trusted source")
    add_scenario_args(ev, model=True)
    ev.set_defaults(func=cmd_evaluate)


def add_scenario(sub: argparse._SubParsersAction) -> None:
    sc = sub.add_parser("scenario", help="list every scenario setting with its default")
    sc.add_argument("--json", action="store_true", help="machine-readable output")
    sc.add_argument("--markdown", action="store_true", help="the settings table of docs/cli.md")
    add_scenario_args(sc)
    sc.set_defaults(func=cmd_scenario)


def add_dashboard(sub: argparse._SubParsersAction) -> None:
    db = sub.add_parser("dashboard", help="optuna-dashboard over the storage, feasible trials "
                        "as best trials (pip install optuna-dashboard)")
    storage_arg(db)
    db.add_argument("--results", default="results",
                    help="artifact root; its .artifacts/ is the artifact store (default: "
                         "%(default)s)")
    db.add_argument("--host", default="127.0.0.1", help="address to listen on (default: "
                    "%(default)s)")
    db.add_argument("--port", type=int, default=8080, help="port (default: %(default)s)")
    db.set_defaults(func=cmd_dashboard)

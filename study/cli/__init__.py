"""``linkadapt`` command line: a thin layer over the library APIs of envs, study and analysis.

Every user error ends in one line on stderr and a non-zero exit; set ``LINKADAPT_DEBUG=1`` to
see the traceback of an unexpected one.
"""

from __future__ import annotations

import os

# One BLAS/torch thread per process: with two workers on two cores more would oversubscribe.
for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import signal  # noqa: E402
import sys  # noqa: E402
from collections.abc import Sequence  # noqa: E402

from linkadapt.study.core import (  # noqa: E402
    LinkadaptError,
    key_value_table,  # noqa: E402
    one_line,
)

from ._commands import add_scenario_args  # noqa: E402


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, like every other user error
        raise LinkadaptError(message)


def _cmd_evaluate(a: argparse.Namespace) -> int:
    from linkadapt.study.evidence import (
        EvalRequest,
        evaluate,
        parse_params,
        scenario_from_cli,
    )

    req = EvalRequest(
        policy=a.policy, params=parse_params(a.param), model=a.model, episodes=a.episodes,
        seed=a.seed, scenario=scenario_from_cli(a.sets, a.steps, a.formulation),
        overrides=tuple(a.sets) + ((f"episode_slots={a.steps}",) if a.steps is not None else ()),
        storage=a.storage, trust_model=a.trust_model,
    )
    _, out = evaluate(req)
    if a.json:
        print(json.dumps(out, allow_nan=False))
    else:
        shown = {k: v for k, v in out.items() if k not in ("params",)}
        print(key_value_table(shown, title=f"evaluate {out['policy']} {req.params or ''}"))
    return 0


def _cmd_scenario(a: argparse.Namespace) -> int:
    from linkadapt.envs import field_docs, formulation

    cfg = formulation(a.formulation).with_overrides(a.sets)
    if a.json:
        print(cfg.to_json())
        return 0
    if a.markdown:
        print(scenario_markdown(cfg))
        return 0
    docs = field_docs()
    width = max(map(len, docs))
    for k, v in cfg.to_dict().items():
        print(f"{k.ljust(width)}  {str(v).ljust(10)}  {docs[k]}")
    return 0


def scenario_markdown(cfg: object | None = None) -> str:
    """The README's scenario table, generated from ``ScenarioConfig``."""
    from linkadapt.envs import ScenarioConfig, field_docs

    cfg = cfg or ScenarioConfig()
    docs = field_docs()
    rows = ["| setting | default | meaning |", "|---|---|---|"]
    rows += [f"| `{k}` | `{v}` | {docs[k]} |" for k, v in cfg.to_dict().items()]
    return "\n".join(rows)


def build_parser() -> argparse.ArgumentParser:
    from linkadapt.envs import REFERENCE_POLICIES
    from linkadapt.study.core import __version__

    p = _Parser(prog="linkadapt", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"linkadapt {__version__}")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=_Parser)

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
    add_scenario_args(ev)
    ev.set_defaults(func=_cmd_evaluate)

    sc = sub.add_parser("scenario", help="list every scenario setting with its default")
    sc.add_argument("--json", action="store_true", help="machine-readable output")
    sc.add_argument("--markdown", action="store_true", help="the README table")
    add_scenario_args(sc)
    sc.set_defaults(func=_cmd_scenario)

    from ._commands import register

    register(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    from linkadapt.envs import ConfigError
    from linkadapt.study.storage import redact

    def _terminate(signum: int, frame: object) -> None:  # a scheduler's stop, like Ctrl-C
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _terminate)
    try:
        from linkadapt.study.run import quiet_worker_process

        quiet_worker_process()  # the CLI's own process: no Optuna INFO lines or warnings
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except (LinkadaptError, ConfigError) as e:
        print(f"linkadapt: error: {one_line(redact(str(e)))}", file=sys.stderr)
        return getattr(e, "exit_code", 2)
    except KeyboardInterrupt:
        print("linkadapt: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # never a traceback for the user; the cause in one line
        if os.environ.get("LINKADAPT_DEBUG"):
            raise
        msg = str(e).splitlines()[0] if str(e) else ""
        print(f"linkadapt: error: {type(e).__name__}: {one_line(redact(msg))}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())

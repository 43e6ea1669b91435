"""The options shared by commands, generated from the library's dataclasses: one flag per
``StudyConfig`` field, the scenario's ``--formulation`` and ``--set``, and ``--storage``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import typing
from typing import Any

_SKIP = {"scenario", "progress", "hyperparams"}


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


def _pruner_choices() -> list[str]:
    from linkadapt.study.run import PRUNERS

    return list(PRUNERS)


def _w1_scale_choices() -> list[str]:
    from linkadapt.envs import W1_SCALES

    return list(W1_SCALES)


def _backend_choices() -> list[str]:
    from linkadapt.study.agents import BACKENDS

    return list(BACKENDS)


#: Options whose values are a closed list, shown by ``--help`` and checked by argparse.
_CHOICES = {"algo": _algo_choices, "preset": _preset_choices, "sampler": _sampler_choices,
            "space": _space_choices, "agent": _agent_choices, "backend": _backend_choices,
            "pruner": _pruner_choices, "w1_scale": _w1_scale_choices}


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
    hp = next(f for f in dataclasses.fields(StudyConfig) if f.name == "hyperparams")
    p.add_argument("--hyperparams", dest="hyperparams", action="append", default=[],
                   metavar="KEY=VALUE", help=hp.metadata["doc"])


def add_scenario_args(p: argparse.ArgumentParser, model: bool = False) -> None:
    """``--formulation NAME`` (the base scenario), ``--scenario NAME`` (the channel of the
    suite) and ``--set KEY=VALUE`` overrides on top."""
    from linkadapt.envs import FORMULATIONS, SCENARIOS

    p.add_argument("--formulation", default="paper", choices=list(FORMULATIONS),
                   help="base scenario: paper (eq. 11, as published) or aligned "
                        "(docs/model.md); --set overrides apply on top (default: paper)")
    own = "; a model: its trial's own" if model else ""
    p.add_argument("--scenario", default=None, metavar="NAME",
                   help="the channel, one of the suite: " + ", ".join(SCENARIOS)
                        + f" (see `linkadapt scenario`; default: block{own})")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario setting (see `linkadapt scenario`)")


def study_config(a: argparse.Namespace) -> Any:
    from linkadapt.study.evidence import scenario_from_cli
    from linkadapt.study.run import StudyConfig

    kw = {f.name: getattr(a, f.name) for f in dataclasses.fields(StudyConfig)
          if f.name not in _SKIP}
    return StudyConfig(scenario=scenario_from_cli(a.sets, None, a.formulation, a.scenario),
                       progress=not a.no_progress, hyperparams=tuple(a.hyperparams), **kw)


EVIDENCE_STORAGE = "sqlite:///results/evidence.db"


def storage_arg(p: argparse.ArgumentParser, default: str | None = None,
             what: str = "storage URL") -> None:
    from linkadapt.study.storage import DEFAULT_STORAGE

    p.add_argument("--storage", default=default or DEFAULT_STORAGE,
                   help=what + " (default: %(default)s)")


def eta_printer() -> Any:
    """``say(step, steps, what)`` for long library calls: the step, the time spent and an ETA
    on stderr. A new count (``steps`` changes, or step 0 again) restarts the clock."""
    import time

    state = {"t0": time.monotonic(), "steps": -1}

    def say(step: int, steps: int, what: str) -> None:
        if step == 0 or steps != state["steps"]:
            state["t0"], state["steps"] = time.monotonic(), steps
        spent = time.monotonic() - state["t0"]
        eta = f", ETA {spent / step * (steps - step):.0f} s" if step else ""
        print(f"[{step + 1}/{steps}, {spent:.0f} s{eta}] {what}", file=sys.stderr, flush=True)

    return say

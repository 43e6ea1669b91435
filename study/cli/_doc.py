"""docs/cli.md, generated from the parser and from ``ScenarioConfig``.

The reference is derived, never written by hand, so it cannot drift from the code: the test
suite regenerates it and compares (``python -m linkadapt.study.cli._doc > docs/cli.md``, or
``make docs``, rewrites it). Options are rendered as tables, not as argparse's usage text,
whose line breaks depend on the terminal's width.
"""

from __future__ import annotations

import argparse

_HEAD = """# Command-line reference

Generated from the `linkadapt` parser and from `envs.ScenarioConfig` by `make docs`
(`python -m linkadapt.study.cli._doc`); the test suite checks that this file is current.
What the commands do, and how they fit together, is in [usage.md](usage.md); running on many
machines is in [distributed.md](distributed.md).

Every user error is one line on stderr and a non-zero exit (2 for bad input); set
`LINKADAPT_DEBUG=1` to see the traceback of an unexpected one.
"""


def _cell(text: str) -> str:
    return " ".join(text.split()).replace("|", "\\|")


def _option_names(action: argparse.Action) -> str:
    if not action.option_strings:
        return f"`{action.metavar or action.dest}`"
    names = ", ".join(f"`{s}`" for s in action.option_strings)
    if action.nargs == 0:
        return names
    metavar = action.metavar or (
        "{" + ",".join(map(str, action.choices)) + "}" if action.choices else action.dest.upper())
    return f"{names} `{metavar}`"


def _help(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    # argparse's own expansion of %(default)s and friends, so the text equals --help's
    text = parser._get_formatter()._expand_help(action) if action.help else ""
    if action.choices and not action.option_strings:
        text = f"one of {', '.join(map(str, action.choices))}. {text}"
    return _cell(text)


def _command_section(name: str, summary: str, parser: argparse.ArgumentParser) -> list[str]:
    out = [f"## `linkadapt {name}`", "", _cell(summary) + ".", ""]
    rows = [a for a in parser._actions
            if not isinstance(a, argparse._HelpAction) and a.help != argparse.SUPPRESS]
    if rows:
        out += ["| option | meaning |", "|---|---|"]
        out += [f"| {_option_names(a)} | {_help(parser, a)} |" for a in rows]
        out.append("")
    return out


def _subcommands(parser: argparse.ArgumentParser) -> list[tuple[str, str, argparse.ArgumentParser]]:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    helps = {a.dest: a.help or "" for a in sub._choices_actions}
    return [(name, helps.get(name, ""), p) for name, p in sub.choices.items()]


def cli_markdown() -> str:
    """The whole of docs/cli.md."""
    from . import build_parser
    from ._tools import scenario_markdown, suite_text

    parser = build_parser()
    out = [_HEAD, "## Commands", ""]
    cmds = _subcommands(parser)
    out += [f"- [`{n}`](#linkadapt-{n}): {_cell(h)}" for n, h, _ in cmds] + [""]
    for name, summary, sub in cmds:
        out += _command_section(name, summary, sub)
        if any(isinstance(a, argparse._SubParsersAction) for a in sub._actions):
            for sub_name, sub_summary, nested in _subcommands(sub):  # evidence actors, ...
                out += _command_section(f"{name} {sub_name}", sub_summary, nested)
    out += ["## Scenario settings (`--set key=value`)", "",
            "Every setting is a field of the frozen `envs.ScenarioConfig`; `--set key=value` "
            "overrides one on every command that simulates, and `linkadapt scenario` lists "
            "them with a scenario's values. Settings marked in the code as sparse are stored "
            "with a study only when they differ from their default, so a study made before "
            "the setting existed resumes unchanged.", "",
            scenario_markdown(), "", "## Named scenarios (`--scenario NAME`)", "", "```",
            suite_text(), "```", ""]
    return "\n".join(out)


if __name__ == "__main__":
    print(cli_markdown(), end="")

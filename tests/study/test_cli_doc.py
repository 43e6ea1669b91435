"""docs/cli.md is generated from the parser; the README is a front door that links onward."""

from __future__ import annotations

import re
from pathlib import Path

from linkadapt.study.cli import build_parser
from linkadapt.study.cli._doc import cli_markdown

ROOT = Path(__file__).resolve().parents[2]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def test_docs_cli_md_is_current() -> None:
    # make docs rewrites it; a changed option or help text must be regenerated
    assert (ROOT / "docs" / "cli.md").read_text() == cli_markdown(), "run `make docs`"


def test_every_command_and_option_is_in_the_reference() -> None:
    text = cli_markdown()
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, p in sub.choices.items():
        section = text.split(f"## `linkadapt {name}`", 1)[1].split("\n## ", 1)[0]
        for action in p._actions:
            for opt in action.option_strings:
                if opt not in ("-h", "--help"):
                    assert f"`{opt}`" in section, (name, opt)


def test_the_reference_does_not_depend_on_the_terminal_width(monkeypatch) -> None:
    monkeypatch.setenv("COLUMNS", "40")
    narrow = cli_markdown()
    monkeypatch.setenv("COLUMNS", "300")
    assert cli_markdown() == narrow


def test_readme_is_a_front_door() -> None:
    readme = (ROOT / "README.md").read_text()
    assert len(readme.encode()) <= 12 * 1024
    for doc in ("usage", "cli", "model", "scenarios", "distributed", "benchmarks", "extending"):
        assert f"docs/{doc}.md" in readme, doc


def test_every_relative_link_in_the_docs_resolves() -> None:
    broken = []
    for doc in DOCS:
        for target in re.findall(r"\]\(([^)\s]+)\)", doc.read_text()):
            if re.match(r"[a-z]+:", target) or target.startswith("#"):
                continue
            if not (doc.parent / target.split("#", 1)[0]).exists():
                broken.append(f"{doc.name}: {target}")
    assert not broken, broken

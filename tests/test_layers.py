"""The house's layering, read from the code's imports: every import runs down the floors.

Floors, lowest first: ``linkadapt.envs`` < ``linkadapt.analysis`` < the rooms of
``linkadapt.study`` (core < storage < artifacts < agents < run < evidence < cli). A module may
import its own room and any room below it, never one above (that would be an upward arrow, and
with it a possible circle); inside a room, the modules' own imports form no circle.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FLOORS = ["envs", "analysis", "study.core", "study.storage", "study.artifacts", "study.agents",
          "study.run", "study.evidence", "study.cli", "study", "facade"]


def _room(module: str) -> str:
    """``linkadapt.study.run._worker`` → ``study.run``; the facade is its own top floor."""
    parts = module.split(".")[1:]
    if not parts or parts[0] == "study" and parts[1:2] == ["_linkadapt"]:
        return "facade"
    if parts[0] == "study" and len(parts) > 1 and not parts[1].startswith("_"):
        return f"study.{parts[1]}"
    return parts[0]


def _modules() -> dict[str, Path]:
    out = {}
    for top in ("envs", "analysis", "study"):
        for p in (ROOT / top).rglob("*.py"):
            rel = p.relative_to(ROOT).with_suffix("").parts
            if rel[-1] == "__init__":
                rel = rel[:-1]
            out["linkadapt." + ".".join(rel)] = p
    out["linkadapt"] = out.pop("linkadapt.study._linkadapt")
    return out


def _imports(name: str, path: Path) -> set[str]:
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("linkadapt")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.startswith("linkadapt"):
                found.add(mod)
                found |= {f"{mod}.{a.name}" for a in node.names}
    return found


def test_every_import_runs_down_the_floors() -> None:
    mods = _modules()
    up = []
    for name, path in mods.items():
        here = FLOORS.index(_room(name))
        for target in _imports(name, path):
            if target not in mods:
                continue
            there = FLOORS.index(_room(target))
            if there > here:
                up.append(f"{name} -> {target}")
    assert up == []


def test_no_circle_between_modules() -> None:
    mods = _modules()
    graph = defaultdict(set)
    for name, path in mods.items():
        for target in _imports(name, path):
            # a package's __init__ re-exports its modules: an edge into the package is an
            # edge into the module that defines the name, so follow the modules alone
            if target in mods and target != name and not mods[target].name == "__init__.py":
                graph[name].add(target)
    state: dict[str, int] = {}
    circles = []

    def visit(n: str, stack: list[str]) -> None:
        state[n] = 1
        for m in graph[n]:
            if state.get(m) == 1:
                circles.append(" -> ".join(stack[stack.index(m):] + [m]))
            elif m not in state:
                visit(m, stack + [m])
        state[n] = 2

    for n in list(graph):
        if n not in state:
            visit(n, [n])
    assert circles == []

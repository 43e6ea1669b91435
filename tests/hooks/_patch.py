"""Patch one attribute of a module for a test process, refusing a name the module lacks, so a
renamed or moved function fails the test loudly instead of leaving the patch unused."""

from __future__ import annotations

from collections.abc import Callable
from types import ModuleType
from typing import Any


def patch(module: ModuleType, name: str, make: Callable[[Any], Any]) -> None:
    """Replace ``module.name`` by ``make(original)``."""
    if not hasattr(module, name):
        raise AttributeError(f"{module.__name__} has no {name}: the test hook is out of date")
    setattr(module, name, make(getattr(module, name)))

"""The installed distribution's version (one place: pyproject.toml)."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("linkadapt")
except PackageNotFoundError:  # run from a checkout that was never installed
    __version__ = "0+unknown"

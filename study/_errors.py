"""User-facing errors: each carries a one-line message; the CLI prints it and exits non-zero."""

from __future__ import annotations


class LinkadaptError(Exception):
    """A problem with the user's input or environment, reported in one line (exit code 2)."""

    exit_code = 2

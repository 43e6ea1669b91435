"""User-facing errors: each carries a one-line message; the CLI prints it and exits non-zero."""

from __future__ import annotations


class LinkadaptError(Exception):
    """A problem with the user's input or environment, reported in one line (exit code 2)."""

    exit_code = 2


def one_line(text: str) -> str:
    """``text`` as one printable line: control characters (a newline in a ``--study`` or
    ``--set`` value, say) are shown escaped, so no input can forge a second line."""
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in str(text))


def has_control(text: str) -> bool:
    return any(not ch.isprintable() for ch in text)


class TrialError(RuntimeError):
    """A trial failed for a reason worth storing (diverged agent, NaN parameters, …)."""


class PrunedTraining(Exception):
    """Raised inside training by the validation callback when ``--pruner`` says so; the worker
    stores the validation runs so far and tells Optuna the trial is PRUNED."""

    def __init__(self, step: int, runs: list[list[float]]) -> None:
        super().__init__(f"pruned at step {step}: dominated by more than half of the "
                         "completed trials validated there")
        self.step, self.runs = step, runs

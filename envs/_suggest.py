"""The closest of a few known names to a mistyped one, for one-line refusals."""

from __future__ import annotations

from collections.abc import Iterable


def _distance(a: str, b: str) -> int:
    """Edit distance with adjacent transpositions (optimal string alignment): ``ddgp`` is one
    edit from ``ddpg``, as a slip of the fingers is."""
    prev2: list[int] = []
    prev = list(range(len(b) + 1))
    for i, ca in enumerate(a, 1):
        cur = [i] + [0] * len(b)
        for j, cb in enumerate(b, 1):
            cur[j] = min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (ca != cb))
            if i > 1 and j > 1 and ca == b[j - 2] and a[i - 2] == cb:
                cur[j] = min(cur[j], prev2[j - 2] + 1)
        prev2, prev = prev, cur
    return prev[-1]


def closest_name(name: str, known: Iterable[str]) -> str | None:
    """The known name a few edits from ``name`` (case aside), else the one known name it
    begins (``strong`` for ``strong-inr``), else None: a third of its letters at most, so that
    a different word (``rayleigh``) is not offered a name it merely shares letters with."""
    typed, names = name.lower(), list(known)
    best = min(((_distance(typed, k.lower()), k) for k in names), default=None)
    if best is not None and best[0] <= max(1, len(typed) // 3):
        return best[1]
    started = [k for k in names if len(typed) >= 3 and k.lower().startswith(typed)]
    return started[0] if len(started) == 1 else None


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """``"; did you mean 'X'?"`` for the closest known name, or nothing."""
    close = closest_name(name, known)
    return f"; did you mean '{close}'?" if close is not None else ""

"""How a study's progress is shown: a tqdm bar on a terminal, plain periodic lines elsewhere
(a log file, CI, a terminal of 0 columns), both from one :class:`Snapshot` at a time, with
the remaining time of :class:`Eta`.

The clock is a parameter everywhere (``time.monotonic`` by default), so what is shown at
which moment is tested without waiting."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, TextIO

from tqdm import tqdm

Clock = Callable[[], float]


@dataclass(frozen=True)
class Snapshot:
    """What the display shows at one moment: the work done (steps, or trials for studies
    that train nothing) and the trials by state, read together."""

    n: int
    total: int
    complete: int
    target: int
    feasible: int
    running: int
    failed: int

    def counts(self) -> str:
        return (f"trials={min(self.complete, self.target)}/{self.target}, "
                f"feasible={self.feasible}, running={self.running}, failed={self.failed}")


class Eta:
    """Remaining seconds, from the work done since the first update and the time it took.

    Work comes in bursts (a trial trains, then tests and writes without a step), so a rate
    measured over any window rises and falls with them, and an ETA taken from it rose by a
    fifth between two redraws. The one shown here never rises: a new estimate above the last
    one shown means a pause, not more work, and the last one is kept."""

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self._start: tuple[float, int] | None = None
        self.shown: float | None = None

    def update(self, done: int, total: int) -> float | None:
        now = self.clock()
        if done >= total:
            self.shown = 0.0
        elif self._start is None:
            self._start = (now, done)
        elif done > self._start[1] and now > self._start[0]:
            t0, d0 = self._start
            fresh = (total - done) * (now - t0) / (done - d0)
            self.shown = fresh if self.shown is None else min(fresh, self.shown)
        return self.shown


def fmt_eta(seconds: float | None) -> str:
    return "?" if seconds is None else tqdm.format_interval(round(seconds))


class Display(Protocol):
    def show(self, s: Snapshot, eta: float | None, final: bool = False) -> None: ...

    def close(self) -> None: ...


class _Bar(tqdm):  # type: ignore[misc]
    """tqdm with the remaining time given from outside (``eta_text``)."""

    eta_text = "?"

    @property
    def format_dict(self) -> dict[str, Any]:
        return {**super().format_dict, "eta_text": self.eta_text}


_BAR = "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} [{elapsed}<{eta_text}{postfix}]"


class BarDisplay:
    """A tqdm bar, drawn once at every ``show``: its counts and its postfix are set
    together, then drawn, so they never disagree (the bar once read 1/3 with
    ``trials=0/3``). tqdm's own rate is not shown: it is a moving average of the bursts that
    made its ETA rise."""

    def __init__(self, stream: TextIO, desc: str, unit: str, s: Snapshot, clock: Clock
                 ) -> None:
        self.bar = _Bar(total=s.total, initial=s.n, desc=desc, unit=unit,
                        unit_scale=unit == "step", dynamic_ncols=True, file=stream,
                        postfix=s.counts(),
                        bar_format=_BAR, mininterval=float("inf"))  # drawn by show alone
        self.bar._time = clock  # tqdm's own clock, for its elapsed time
        self.bar.start_t = self.bar.last_print_t = clock()

    def show(self, s: Snapshot, eta: float | None, final: bool = False) -> None:
        self.bar.eta_text = fmt_eta(eta)
        self.bar.set_postfix_str(s.counts(), refresh=False)
        if s.n > self.bar.n:
            self.bar.update(s.n - self.bar.n)
        self.bar.refresh()

    def close(self) -> None:
        self.bar.close()


class LineDisplay:
    """One plain line every ``period`` seconds, and the last one at the end: what a log
    file or a terminal without columns can show (tqdm's carriage returns draw nothing
    there)."""

    def __init__(self, stream: TextIO, desc: str, unit: str, clock: Clock,
                 period: float = 30.0) -> None:
        self.stream, self.desc, self.unit, self.clock = stream, desc, unit, clock
        self.period, self.t0 = period, clock()
        self._last: float | None = None

    def show(self, s: Snapshot, eta: float | None, final: bool = False) -> None:
        now = self.clock()
        if not final and self._last is not None and now - self._last < self.period:
            return
        self._last = now
        pct = 100 * s.n / s.total if s.total else 100.0
        self.stream.write(
            f"{self.desc}: {s.n:,}/{s.total:,} {self.unit}s ({pct:.0f}%), "
            f"{tqdm.format_interval(now - self.t0)} elapsed, eta {fmt_eta(eta)}; "
            f"{s.counts()}\n")
        self.stream.flush()

    def close(self) -> None:
        pass


def draws_a_bar(stream: TextIO) -> bool:
    """Whether ``stream`` is a terminal that reports its size: tqdm draws nothing on one of
    0 columns, nor on one of 0 rows (a pty whose size nobody set)."""
    try:
        fd = stream.fileno()
        if not os.isatty(fd):
            return False
        size = os.get_terminal_size(fd)
    except (AttributeError, OSError, ValueError):
        return False
    return size.columns > 0 and size.lines > 0


def make_display(stream: TextIO, desc: str, unit: str, first: Snapshot, clock: Clock
                 ) -> Display:
    """A bar on a terminal with a size, plain lines on anything else."""
    if draws_a_bar(stream):
        return BarDisplay(stream, desc, unit, first, clock)
    return LineDisplay(stream, desc, unit, clock)

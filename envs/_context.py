"""``causal-ctx``: ``causal`` conditioned on causal contexts of its own past (docs/model.md §3.3).

``causal`` reads one thing, the bin of the last pilot g_{t−1}; ``causal-h`` adds one bit, the
change one period P earlier. ``causal-ctx`` generalises both: per bin of g_{t−1} and per value
of a few context features a transmitter computes from its own past pilots, it plays the
candidate (give up, or fbl-la's inversion backed off by μ_j) that minimises e + λ·p, fitted on
training episodes only and with one price λ bisected to the feasibility edge (the Lagrangian of
the whole rule, as in ``_causal``). The features (:class:`Contexts`):

- **phase**: how many of the last K periods had a pilot change at this slot's phase (between
  x_{t−1−qP} and x_{t−qP}, q = 1..K; a period not yet seen counts as changed). K = 1 is
  ``causal-h``'s bit. Under block fading with back-to-back messages every change recurs with
  period P, so "no change at this phase" says g_t = g_{t−1}, and over several periods it says
  which of the processes (the channel's blocks, each interferer's messages) change here.
- **jump**: the size |x_{t−P} − x_{t−1−P}| [dB] of the change at this phase one period ago,
  in J quantile bins (and one for "no change there, or not seen yet"): the process that
  changed there (the channel's block, or which interferer's message) changes here again, and
  the size of its last move says how far g_t may land from g_{t−1}.
- **level**: the running level of the episode, the mean of its pilots so far [dB], in L
  quantile bins: the episode's mean INR is drawn once per episode (SPEC §1), so the level
  says how far g_{t−1} lies from where this episode's g usually is.

``level_window`` W limits the level to the mean of the last W + 1 pilots, as a learner with
``obs_history`` = W sees them (its window starts full of the pre-episode pilot; so does this
rule's); 0 reads the whole episode so far. Each setting has an information set
(``_information``), so a learner is set against the rule that saw what it saw.

With every feature off the rule is ``causal`` exactly, and with only K = 1 it is ``causal-h``
exactly: the same training pairs, bins, candidates and table (tested).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from ._batch import TRAIN_STREAM, draw_gains, episode_seeds
from ._causal import CausalTable, _fit_key, change_tol_db, fit_table, observed_db, quantile_edges
from ._config import ConfigError, ScenarioConfig
from ._link import change_period, changed

#: Training episodes causal, causal-h and causal-ctx are fitted on by default: doubling them
#: moves each edge energy by less than 2 % on every block-fading scenario
#: (tests/envs/test_context.py, docs/model.md §3.3).
FIT_EPISODES = 8000


@dataclass(frozen=True)
class Contexts:
    """The context features causal-ctx conditions on besides the bin of g_{t−1}.

    All zero is ``causal``; ``phase_periods=1`` alone is ``causal-h``.
    """

    phase_periods: int = 0  # K: periods whose change at this phase is counted (0: off)
    jump_bins: int = 0  # J: quantile bins of the change at this phase a period ago [dB] (0: off)
    level_bins: int = 0  # L: quantile bins of the running level [dB] (0: off)
    level_window: int = 0  # W: the level is the mean of the last W + 1 pilots (0: the episode)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ConfigError(f"causal-ctx: {f.name} must be an integer >= 0, got {v!r}")

    @property
    def contexts(self) -> int:
        """C: the number of context values (the table has C blocks of bins)."""
        return ((self.phase_periods + 1) * (self.jump_bins + 1 if self.jump_bins else 1)
                * max(1, self.level_bins))

    def depth(self, period: int) -> int:
        """Pilots the rule keeps: x_{t−1}, …, x_{t−depth}."""
        return max(self.phase_periods * period, period * bool(self.jump_bins),
                   self.level_window) + 1


#: The named settings, each an information set of a learner (``_information``): ``past``
#: reads statistics of the whole episode so far (a learner with ``obs_change_periods`` and
#: ``obs_level``, or a recurrent one, sees them); ``h10f`` only what 11 pilots hold (the
#: history learner's ``obs_history=10`` with the flag). Their bins were chosen on validation
#: episodes of the four block-fading scenarios, never on test (docs/model.md §3.3).
CTX_SETTINGS: dict[str, Contexts] = {
    "past": Contexts(phase_periods=2, jump_bins=6, level_bins=3),
    "h10f": Contexts(phase_periods=1, jump_bins=6, level_bins=3, level_window=10),
}
DEFAULT_SETTING = "past"
_FIELDS = ("phase_periods", "jump_bins", "level_bins", "level_window")


def context_setting(params: dict) -> Contexts:
    """The contexts of causal-ctx's parameters: the named ``setting`` (``past`` by default),
    with any of its fields given explicitly over it."""
    name = params.get("setting") or DEFAULT_SETTING
    if name not in CTX_SETTINGS:
        raise ConfigError(f"causal-ctx: unknown setting '{name}' (choose from "
                          f"{', '.join(CTX_SETTINGS)})")
    base = CTX_SETTINGS[name]
    return Contexts(**{f: (int(params[f]) if params.get(f) is not None else getattr(base, f))
                       for f in _FIELDS})


class ContextTracker:
    """The context features of B episodes, one slot at a time: the streaming kernel that the
    fit runs over training pilots and the policy over what it observes (the same numbers).

    ``push(x)`` takes the pilots x_{t−1} [dB] (B,) observed for slot t and returns (phase
    count (B,) int in 0..K, the size of the change at this phase a period ago [dB] (B,), NaN
    where there was none or it is not seen yet, the level [dB] (B,)).
    """

    def __init__(self, ctx: Contexts, period: int, tol_db: float, n: int) -> None:
        self.ctx, self.period, self.tol = ctx, int(period), float(tol_db)
        self.seen = np.full((n, ctx.depth(self.period)), np.nan)  # newest first
        self.first = np.full(n, np.nan)  # the pre-episode pilot: the level window's fill
        self.total = np.zeros(n)
        self.count = 0

    def push(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c, p = self.ctx, self.period
        x = np.asarray(x, dtype=float)
        if self.count == 0:
            self.first = x
        self.seen = np.concatenate([x[:, None], self.seen[:, :-1]], axis=1)
        self.total = self.total + x
        self.count += 1
        phase = np.zeros(x.shape[0], dtype=np.int64)
        for q in range(1, c.phase_periods + 1):  # NaN (not seen yet) counts as changed
            phase += changed(self.seen[:, q * p - 1], self.seen[:, q * p], self.tol)
        jump = np.full(x.shape[0], np.nan)
        if c.jump_bins:
            d = np.abs(self.seen[:, p - 1] - self.seen[:, p])
            jump = np.where(d > self.tol, d, np.nan)  # NaN: held, or not seen (NaN > tol)
        if c.level_window:
            last = self.seen[:, : c.level_window + 1]
            level = np.where(np.isnan(last), self.first[:, None], last).mean(axis=1)
        else:
            level = self.total / self.count
        return phase, jump, level


class ContextTable(NamedTuple):
    """A fitted causal-ctx rule: the table and the feature bins it was fitted with."""

    table: CausalTable
    contexts: Contexts
    jump_edges: np.ndarray  # (J − 1,) interior edges of the change's size [dB]
    level_edges: np.ndarray  # (L − 1,) interior edges of the running level [dB]
    tol_db: float  # the move above which the pilot counts as changed


def context_index(ct: ContextTable, phase: np.ndarray, jump: np.ndarray,
                  level: np.ndarray) -> np.ndarray:
    """Context value c = phase + (K + 1)·(jump bin + (J + 1)·level bin), in 0..C − 1; the
    jump bin is J where no change was seen."""
    c = ct.contexts
    out = np.asarray(phase, dtype=np.int64)
    stride = c.phase_periods + 1
    if c.jump_bins:
        jb = np.where(np.isnan(jump), c.jump_bins,
                      np.searchsorted(ct.jump_edges, np.nan_to_num(jump), side="right"))
        out = out + stride * jb
        stride *= c.jump_bins + 1
    if c.level_bins:
        out = out + stride * np.searchsorted(ct.level_edges, level, side="right")
    return out


def _features(cfg: ScenarioConfig, x: np.ndarray, ctx: Contexts, period: int,
              tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(phase, jump, level) of every slot j ≥ 1 of pilots ``x`` (E, S + 1): (E, S) each."""
    tr = ContextTracker(ctx, period, tol, x.shape[0])
    cols = [tr.push(x[:, j]) for j in range(x.shape[1] - 1)]
    return tuple(np.stack([c[i] for c in cols], axis=1) for i in range(3))  # type: ignore


def fit_context(cfg: ScenarioConfig, ctx: Contexts, episodes: int = FIT_EPISODES,
                bins: int = 16, step_db: float = 0.25, seed: int = 0,
                jump_db: float = 0.0) -> ContextTable:
    """causal-ctx's table of ``cfg``'s scenario, fitted on ``episodes`` training episodes
    (``TRAIN_STREAM``); cached per (physics, contexts, episodes, bins, step, seed, jump_db)."""
    if episodes < 1 or bins < 1 or not step_db > 0 or not jump_db >= 0:
        raise ConfigError(f"causal-ctx: need episodes >= 1, bins >= 1, step_db > 0, "
                          f"jump_db >= 0; got {episodes}, {bins}, {step_db}, {jump_db}")
    period = change_period(cfg)
    if ctx.depth(period) > cfg.episode_slots:
        raise ConfigError(f"causal-ctx: its contexts read {ctx.depth(period)} pilots, more "
                          f"than an episode's {cfg.episode_slots}")
    return _fit_ctx(_fit_key(cfg), ctx, int(episodes), int(bins), float(step_db), int(seed),
                    float(jump_db))


@lru_cache(maxsize=32)
def _fit_ctx(cfg: ScenarioConfig, ctx: Contexts, episodes: int, bins: int, step_db: float,
             seed: int, jump_db: float) -> ContextTable:
    gains = draw_gains(cfg, episode_seeds(seed, episodes, stream=TRAIN_STREAM))
    x = observed_db(cfg, gains)
    tol = change_tol_db(cfg, jump_db)
    period = change_period(cfg)
    phase, jump, level = _features(cfg, x, ctx, period, tol)
    jumps = jump[~np.isnan(jump)]
    jump_edges = (quantile_edges(jumps, ctx.jump_bins) if ctx.jump_bins and jumps.size
                  else np.zeros(0))
    level_edges = quantile_edges(level.ravel(), ctx.level_bins) if ctx.level_bins else np.zeros(0)
    ct = ContextTable(None, ctx, jump_edges, level_edges, tol)  # type: ignore[arg-type]
    c = context_index(ct, phase, jump, level).ravel()
    # the fewest context blocks the index can reach: causal's table when every feature is off
    table = fit_table(cfg, x[:, :-1].ravel(), gains[:, 1:].ravel(), c, ctx.contexts, bins,
                      step_db, episodes, period if ctx.phase_periods else 0)
    for arr in (jump_edges, level_edges):
        arr.setflags(write=False)
    return ct._replace(table=table)


def clear_fit_cache() -> None:
    """Forget every cached fit (for timing a fit from scratch: bench/context_fit.py)."""
    _fit_ctx.cache_clear()

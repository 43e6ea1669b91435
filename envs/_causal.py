"""``causal``: the best stationary rule of the aligned learners' information (docs/model.md §3.1).

It sees what an aligned learner sees — the last slot's pilot g_{t−1} (or, under
``obs_signal='sinr'``, the SINR ρ_{t−1}, from which it recovers g_{t−1} = ρ_{t−1}/ζ_{t−1} with its
own last power, as fbl-la does) — and nothing of the current slot. Its rule is a table fitted on
**training** episodes only (the ``TRAIN_STREAM`` seeds). The observed g_{t−1} (in dB, clipped as
the observation clips it) falls in one of B quantile bins. In bin b the rule either gives up
(least energy, ζ_min·m_min) or plays fbl-la's inversion with its own back-off μ_j:

    ζ_j(g_{t−1}) = clip(ρ_req(M_max)·10^{μ_j/10} / g_{t−1}, ζ_min, ζ_max),  m = M_max,

with ρ_req the FBL inversion (paper eq. 3), μ_j raised by a rounding guard (``rounding_db``).
For each bin and candidate the table holds the empirical outage probability
p_bj = P(ρ_req(m_j)/g_t > ζ_j | b) and the mean energy fraction
e_bj = E[ζ_j·m_j | b]/(ζ_max·M_max). At the price λ = 10^(price_db/10) the rule plays, in bin
b, the j minimising e_bj + λ·p_bj: the stationary rule of least mean energy for its mean
outage rate (a Lagrangian relaxation). Along a row e rises and p falls, so a larger λ never
picks a cheaper candidate: with a gain observation every slot's power rises with λ, so does
feasibility, and ``feasibility_edge`` bisects ``price_db`` exactly as it bisects fbl-la's margin.

``causal-h`` adds one bit of history, which a frame-synchronous transmitter has for free: did the
pilot change one period P earlier, between g_{t−1−P} and g_{t−P}? Under block fading with
back-to-back messages every process of g (the channel's blocks, each interferer's messages)
changes at fixed phases modulo P = lcm(coherence, l), so "no change one period ago" says that g_t
= g_{t−1}: in about half the slots of the paper's scenario. The table is fitted per
(context, bin) on the same training pairs, and one price λ serves both contexts (the Lagrangian
of the whole). Where the structure is weaker (random interferer gaps, Gauss–Markov fading) the
context's statistics say so, and the rule falls back towards ``causal``.

Why a back-off per bin rather than one power per bin: with bins B → ∞ both families hold every
stationary rule of g_{t−1}, but with the data of a few hundred episodes a power per bin cannot
follow g inside a bin (measured on the aligned paper scenario, 200 test episodes: 0.071 of MR's
energy at its edge with 32 bins against 0.031 with back-offs; docs/model.md §3.1).
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from ._batch import TRAIN_STREAM, draw_gains, episode_seeds
from ._config import ScenarioConfig
from ._link import LinkConstants, link_constants

# the change context's kernels live with the observation's (obs_change_flag uses them too)
from ._link import change_period as change_period
from ._link import changed as changed
from ._link import rounding_db as rounding_db
from ._scenarios import PHYSICS_FIELDS

#: Fields the fitted table reads besides the physics: the observation clip and the blocklength
#: rule. Any other field (reward, ω1, observed signal, ...) shares the same table.
_FIT_FIELDS = PHYSICS_FIELDS | {"obs_low_db", "obs_high_db", "blocklength"}


class CausalTable(NamedTuple):
    """The fitted rule of one scenario: B bins of the observed g_{t−1} × 1 + C candidates.

    With contexts (``contexts`` = C > 1) the rows are C·(len(edges_db) + 1): row
    c·(len(edges_db) + 1) + b for context c and bin b. causal-h has C = 2 (c = 1: the pilot
    changed one period ago, or it is not known yet); causal-ctx numbers its own (``_context``).

    Candidate 0 gives up (``give_up`` = (ζ, m)); candidate j ≥ 1 backs off by
    ``margin_db[j − 1]``. Along a row energy rises and outage falls (weakly). Arrays are
    read-only: the table is cached and shared.
    """

    edges_db: np.ndarray  # (B − 1,) interior bin edges of the observed g_{t−1} [dB]
    margin_db: np.ndarray  # (C,) candidate back-offs μ_j [dB], ascending
    give_up: tuple[float, float]  # (ζ, m) of candidate 0: ζ_min and the least blocklength
    energy: np.ndarray  # (B, 1 + C) e_bj, mean energy fraction of candidate j in bin b
    outage: np.ndarray  # (B, 1 + C) p_bj, empirical outage probability of candidate j in bin b
    counts: np.ndarray  # (B,) training pairs in each bin
    episodes: int  # training episodes it was fitted on
    period: int = 0  # P of the change context (causal-h); 0: none, and rows are bins only
    contexts: int = 1  # C: context blocks of rows (2 for causal-h; causal-ctx's product)


def observed_db(cfg: ScenarioConfig, gain: np.ndarray) -> np.ndarray:
    """g in dB, clipped to the observation's range [obs_low_db, obs_high_db]; shape of ``gain``.

    The bin coordinate: what the observation column says about g (below the clip the pilot
    tells nothing more).
    """
    db = 10.0 * np.log10(np.maximum(np.asarray(gain, dtype=float), 1e-300))
    return np.clip(db, cfg.obs_low_db, cfg.obs_high_db)


def period_context(x_db: np.ndarray, period: int, tol_db: float) -> np.ndarray:
    """(E, S) context of each slot from the observed pilots ``x_db`` (E, S + 1) [dB].

    Slot j ≥ 1 observes x_{j−1}; its context is ``changed(x_{j−P}, x_{j−1−P}, tol_db)``, 1
    while j − 1 − P < 0 (the policy has not seen a whole period yet).
    """
    e, s1 = x_db.shape
    out = np.ones((e, s1 - 1), dtype=bool)
    i = np.arange(period, s1 - 1)  # pair i: observed x_i, current g_{i+1}
    if i.size:
        out[:, i] = changed(x_db[:, i + 1 - period], x_db[:, i - period], tol_db)
    return out


def training_pairs(
    cfg: ScenarioConfig, episodes: int, seed: int = 0, period: int = 0, jump_db: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(observed g_{t−1} [dB], g_t, context) of every slot of ``episodes`` training episodes,
    (E·S,) each; the context is that of ``period_context`` at tolerance
    ``change_tol_db(cfg, jump_db)`` (all 0 when ``period`` is 0).

    The episodes are those of the training stream (``episode_seeds(seed, episodes,
    TRAIN_STREAM)``), drawn by the simulator's own kernel; slot 0 is the pilot before slot 1.
    """
    gains = draw_gains(cfg, episode_seeds(seed, episodes, stream=TRAIN_STREAM))
    x = observed_db(cfg, gains)
    ctx = (period_context(x, period, change_tol_db(cfg, jump_db)) if period > 0
           else np.zeros((gains.shape[0], gains.shape[1] - 1), dtype=bool))
    return x[:, :-1].ravel(), gains[:, 1:].ravel(), ctx.ravel()


def quantile_edges(x: np.ndarray, bins: int) -> np.ndarray:
    """Interior edges of ``bins`` equal-count bins of ``x`` (duplicates merged), ascending.

    Equal counts give every bin's estimates the same sample size, and put the bins where the
    observation actually lies (its informative range), whatever the scenario.
    """
    return np.unique(np.quantile(x, np.linspace(0.0, 1.0, bins + 1)[1:-1]))


def bin_index(edges_db: np.ndarray, x_db: np.ndarray) -> np.ndarray:
    """Bin of each observed value: b = #{edges ≤ x}, in 0..len(edges)."""
    return np.searchsorted(edges_db, x_db, side="right")


def margin_grid(cfg: ScenarioConfig, step_db: float) -> np.ndarray:
    """Back-offs μ_j [dB] from −(ζ_max/ζ_min) to +(ζ_max/ζ_min) in dB: every power in
    [ζ_min, ζ_max] is reachable from any observed g."""
    span = cfg.zeta_max_db - cfg.zeta_min_db
    return np.linspace(-span, span, 2 * int(round(span / step_db)) + 1)


def give_up_action(k: LinkConstants) -> tuple[float, float]:
    """(ζ_min, m_min), the least energy; (ζ_min, M_max) when m is fixed."""
    c = k.cfg
    return float(c.zeta_min), float(c.m_max if k.fixed_m else c.m_min)


def change_tol_db(cfg: ScenarioConfig, jump_db: float = 0.0) -> float:
    """The move [dB] above which ``causal-h`` calls the pilot changed: ``jump_db``, at least
    :func:`rounding_db`. Under block fading any move is a change (0, the default); under
    Gauss–Markov fading the channel moves every slot, and only a jump above what fading moves
    in one slot marks a new interfering message (docs/model.md §3.2)."""
    return max(float(jump_db), rounding_db(cfg))


def backed_off_power(k: LinkConstants, x_db: np.ndarray, margin_db: np.ndarray) -> np.ndarray:
    """ζ = clip(ρ_req(M_max)·10^{(μ+δ)/10}/g, ζ_min, ζ_max) for observed g = 10^{x/10}; broadcasts.

    fbl-la's inversion at M_max with back-off μ (``least_energy`` under ``blocklength='max'``),
    δ = :func:`rounding_db`.
    """
    mu = np.asarray(margin_db) + rounding_db(k.cfg)
    inv = k.rho_req[-1] * 10.0 ** ((mu - np.asarray(x_db)) / 10.0)
    return np.clip(inv, k.zeta_min, k.zeta_max)


def margin_outage_counts(
    k: LinkConstants, bins: np.ndarray, x_db: np.ndarray, gain: np.ndarray,
    margins: np.ndarray, n_bins: int,
) -> np.ndarray:
    """(B, C) training pairs of bin b in outage at back-off μ_j: ζ_j(x) < ρ_req(M_max)/g_t.

    ζ_j(x) rises with j, so pair i is in outage for the first pos_i back-offs,
    pos_i = #{j: ζ_j(x_i) < ρ_req/g_i}: C when even ζ_max falls short, 0 when ζ_min suffices,
    else #{μ_j < μ*_i} with μ*_i the back-off that exactly meets it. The pairs of bin b in
    outage at j are those with pos > j: a reversed cumulative histogram.
    """
    need = k.rho_req[-1] / np.maximum(gain, 1e-300)  # least ζ meeting ε_th in slot t
    # μ*, the back-off with ζ(x) = need exactly (δ of rounding_db included)
    exact = 10.0 * np.log10(need) + x_db - 10.0 * np.log10(k.rho_req[-1]) - rounding_db(k.cfg)
    c = margins.size
    pos = np.searchsorted(margins, exact, side="left")
    pos = np.where(need > k.zeta_max, c, np.where(need <= k.zeta_min, 0, pos))
    hist = np.bincount(bins * (c + 1) + pos, minlength=n_bins * (c + 1)).reshape(n_bins, c + 1)
    above = np.cumsum(hist[:, ::-1], axis=1)[:, ::-1]  # above[b, j] = #{pos ≥ j}
    return above[:, 1:]


def margin_energy(
    k: LinkConstants, bins: np.ndarray, x_db: np.ndarray, margins: np.ndarray, n_bins: int
) -> np.ndarray:
    """(B, C) mean energy fraction ζ_j(x)·M_max/E_max over the pairs of each bin.

    Per bin, with the inverses a = ρ_req/g sorted, ζ_j = clip(a·c_j) is ζ_min below
    ζ_min/c_j, ζ_max above ζ_max/c_j and c_j·a between: two ``searchsorted`` and a prefix sum.
    """
    cj = 10.0 ** ((margins + rounding_db(k.cfg)) / 10.0)
    inv = k.rho_req[-1] * 10.0 ** (-x_db / 10.0)
    out = np.zeros((n_bins, margins.size))
    for b in np.unique(bins):
        a = np.sort(inv[bins == b])
        lo = np.searchsorted(a, k.zeta_min / cj, side="left")
        hi = np.searchsorted(a, k.zeta_max / cj, side="right")
        csum = np.concatenate([[0.0], np.cumsum(a)])
        total = k.zeta_min * lo + k.zeta_max * (a.size - hi) + cj * (csum[hi] - csum[lo])
        out[b] = total / a.size
    return out * k.m_max / k.e_max


def give_up_outage_counts(
    k: LinkConstants, bins: np.ndarray, gain: np.ndarray, n_bins: int
) -> np.ndarray:
    """(B,) training pairs of each bin in outage when giving up: ρ_req(m)/g_t > ζ_min."""
    zeta, m = give_up_action(k)
    lost = k.rho_req[int(m) - k.cfg.m_min] / np.maximum(gain, 1e-300) > zeta
    return np.bincount(bins[lost], minlength=n_bins)


def _fit_key(cfg: ScenarioConfig) -> ScenarioConfig:
    """``cfg`` with every field the fit does not read at its default (the cache key)."""
    keep = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg) if f.name in _FIT_FIELDS}
    return ScenarioConfig(**keep)


def fit_causal(
    cfg: ScenarioConfig, episodes: int = 200, bins: int = 16, step_db: float = 0.25, seed: int = 0,
    period: int = 0, jump_db: float = 0.0,
) -> CausalTable:
    """The causal table of ``cfg``'s scenario, fitted on ``episodes`` training episodes;
    with ``period`` P > 0, per change context too (``causal-h``, a change being a move above
    ``change_tol_db(cfg, jump_db)``).

    Cached per (physics of ``cfg``, episodes, bins, step_db, seed, period, jump_db): a
    bisection over the price reuses it, and no test seed enters it.
    """
    if episodes < 1 or bins < 1 or not step_db > 0 or period < 0 or not jump_db >= 0:
        raise ValueError(f"causal: need episodes >= 1, bins >= 1, step_db > 0, period >= 0, "
                         f"jump_db >= 0; got {episodes}, {bins}, {step_db}, {period}, {jump_db}")
    return _fit(_fit_key(cfg), int(episodes), int(bins), float(step_db), int(seed), int(period),
                float(jump_db))


@lru_cache(maxsize=64)
def _fit(cfg: ScenarioConfig, episodes: int, bins: int, step_db: float, seed: int,
         period: int, jump_db: float = 0.0) -> CausalTable:
    x, g, ctx = training_pairs(cfg, episodes, seed, period, jump_db)
    return fit_table(cfg, x, g, ctx.astype(np.int64), 2 if period > 0 else 1, bins, step_db,
                     episodes, period)


def fit_table(cfg: ScenarioConfig, x: np.ndarray, g: np.ndarray, ctx: np.ndarray,
              contexts: int, bins: int, step_db: float, episodes: int,
              period: int = 0) -> CausalTable:
    """The table of training pairs (observed g_{t−1} [dB] ``x``, g_t ``g``, context ``ctx`` in
    0..``contexts`` − 1), (N,) each: B quantile bins of ``x`` per context, every candidate's
    empirical outage probability and mean energy per row (read-only arrays)."""
    k = link_constants(cfg)
    edges = quantile_edges(x, bins)
    per = edges.size + 1
    nb = per * contexts
    b = bin_index(edges, x) + per * ctx
    margins = margin_grid(cfg, step_db)
    give = give_up_action(k)
    counts = np.bincount(b, minlength=nb)
    lost = np.column_stack([give_up_outage_counts(k, b, g, nb),
                            margin_outage_counts(k, b, x, g, margins, nb)])
    energy = np.column_stack([np.full(nb, give[0] * give[1] / cfg.e_max),
                              margin_energy(k, b, x, margins, nb)])
    outage = lost / np.maximum(counts, 1)[:, None]
    table = CausalTable(edges, margins, give, energy, outage, counts, episodes, period, contexts)
    for arr in (edges, margins, energy, outage, counts):
        arr.setflags(write=False)
    return table


def choose(table: CausalTable, price_db: float) -> np.ndarray:
    """(B,) candidate of each bin: argmin_j e_bj + λ·p_bj with λ = 10^(price_db/10).

    Ties go to the cheaper candidate (the first). A bin no training pair fell in keeps the
    largest back-off (it has no evidence that anything less is safe).
    """
    lam = 10.0 ** (price_db / 10.0)
    pick = np.argmin(table.energy + lam * table.outage, axis=1)
    return np.where(table.counts > 0, pick, table.margin_db.size)


def causal_action(
    k: LinkConstants, table: CausalTable, choice: np.ndarray, x_db: np.ndarray,
    context: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(ζ, m) of observed g_{t−1} values ``x_db`` (B,) [dB] under the per-row ``choice``;
    ``context`` (B,) in 0..C − 1 for a table with C > 1 contexts."""
    row = bin_index(table.edges_db, x_db)
    if table.contexts > 1:
        row = row + (table.edges_db.size + 1) * np.asarray(context, dtype=np.int64)
    j = choice[row]
    margin = table.margin_db[np.maximum(j - 1, 0)]
    zeta = np.where(j == 0, table.give_up[0], backed_off_power(k, x_db, margin))
    m = np.where(j == 0, table.give_up[1], float(k.cfg.m_max))
    return zeta, m

"""One slot of the link: action mapping, outage, run length, energy, reward and observation.

These kernels are the only implementation of the slot dynamics. ``InXLinkEnv`` calls them on
Python scalars, the batched simulator on arrays of shape (E,), so both are identical slot for
slot (arithmetic is IEEE either way, and numpy/scipy ufuncs run the same loop on a scalar as on
each element of an array). Shapes of the array wrappers: ``action`` (B, 2) in [−1, 1]; every
per-link quantity (B,).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ._config import ScenarioConfig
from ._fbl import fbl_scale, outage_kernel, required_sinr_table
from ._ops import ARRAY, Ops


class LinkConstants(NamedTuple):
    """Constants derived once from a :class:`ScenarioConfig` (kept off the per-step path)."""

    cfg: ScenarioConfig
    zeta_min: float
    zeta_max: float
    e_min: float
    e_max: float
    ee_low: float  # b / E_max
    ee_high: float  # b / E_min
    rho_req: np.ndarray  # least SINR meeting ε_th for m = m_min..M_max (decreasing)
    # ---- plain-float copies of the settings the slot kernels read (no attribute chains) ----
    bits: float = 50.0
    fbl_scale: float = 1.0  # factor on the Q argument (1, or ln 2 for fbl='paper')
    eps_th: float = 1e-5
    burst_th: int = 2
    db_power: bool = False  # power_scale == 'db'
    zeta_span: float = 0.0  # ζ_max − ζ_min (linear)
    zeta_db_min: float = 0.0
    zeta_db_span: float = 0.0
    m_min: float = 0.0
    m_span: float = 0.0  # M_max − m_min
    energy_mode: str = "paper"
    aligned: bool = False  # reward == 'aligned': every outage is charged λ
    fixed_m: bool = False  # blocklength == 'max': m = M_max whatever the action
    m_max: float = 1000.0
    obs_gain: bool = False  # obs_signal == 'gain'
    obs_low_db: float = -30.0
    obs_high_db: float = 50.0
    obs_span_db: float = 80.0
    run_cap: int = 10
    history: int = 0  # k, obs_history: past slots in the observation
    hist_actions: bool = False  # obs_history_actions
    hist_outages: bool = False  # obs_history_outages
    change_period: int = 0  # P of the change context (0: neither flag nor share column)
    change_flag: bool = False  # obs_change_flag's column
    change_periods: int = 0  # K of obs_change_periods (0: no share column)
    level: bool = False  # obs_level's column
    change_tol: float = 0.0  # its tolerance in the scaled observation: 2·rounding_db/span
    energy_req: np.ndarray | None = None  # ρ_req(m)·m, the least ζ·m·g per blocklength
    # Sparse table, row l: argmin of energy_req on [i, i + 2^l); None when energy_req falls
    # strictly with m (fbl='normal'), where the argmin of any range is its last index.
    energy_argmin: np.ndarray | None = None
    energy_level: np.ndarray | None = None  # ⌊log2 L⌋ for L = 0..len(rho_req) (0 at L = 0)


def _argmin_table(values: np.ndarray) -> np.ndarray:
    """Sparse table for range-argmin queries: row l holds argmin over [i, i + 2^l) (clamped)."""
    n = values.size
    rows = [np.arange(n)]
    span = 1
    while 2 * span <= n:
        prev = rows[-1]
        right = prev[np.minimum(np.arange(n) + span, n - 1)]
        rows.append(np.where(values[right] < values[prev], right, prev))
        span *= 2
    return np.stack(rows)


def link_constants(cfg: ScenarioConfig) -> LinkConstants:
    b = cfg.packet_bits
    rho_req = required_sinr_table(cfg.eps_th, cfg.m_min, cfg.m_max, b, cfg.fbl)
    energy_req = rho_req * np.arange(cfg.m_min, cfg.m_max + 1)
    decreasing = bool(np.all(np.diff(energy_req) < 0))
    lengths = np.arange(energy_req.size + 1)
    level = np.zeros(lengths.size, dtype=np.int64)
    level[1:] = [int(x).bit_length() - 1 for x in lengths[1:]]
    return LinkConstants(
        cfg,
        cfg.zeta_min,
        cfg.zeta_max,
        cfg.e_min,
        cfg.e_max,
        b / cfg.e_max,
        b / cfg.e_min,
        rho_req,
        bits=float(b),
        fbl_scale=fbl_scale(cfg.fbl),
        eps_th=float(cfg.eps_th),
        burst_th=int(cfg.burst_th),
        db_power=cfg.power_scale == "db",
        zeta_span=cfg.zeta_max - cfg.zeta_min,
        zeta_db_min=float(cfg.zeta_min_db),
        zeta_db_span=float(cfg.zeta_max_db - cfg.zeta_min_db),
        m_min=float(cfg.m_min),
        m_span=float(cfg.m_max - cfg.m_min),
        energy_mode=cfg.energy_reward,
        aligned=cfg.reward == "aligned",
        fixed_m=cfg.blocklength == "max",
        m_max=float(cfg.m_max),
        obs_gain=cfg.obs_signal == "gain",
        obs_low_db=float(cfg.obs_low_db),
        obs_high_db=float(cfg.obs_high_db),
        obs_span_db=float(cfg.obs_high_db - cfg.obs_low_db),
        run_cap=int(cfg.run_length_cap),
        history=int(cfg.obs_history),
        hist_actions=bool(cfg.obs_history_actions),
        hist_outages=bool(cfg.obs_history_outages),
        change_period=(change_period(cfg) if cfg.obs_change_flag or cfg.obs_change_periods
                       else 0),
        change_flag=bool(cfg.obs_change_flag),
        change_periods=int(cfg.obs_change_periods),
        level=bool(cfg.obs_level),
        change_tol=2.0 * rounding_db(cfg) / (cfg.obs_high_db - cfg.obs_low_db),
        energy_req=energy_req,
        energy_argmin=None if decreasing else _argmin_table(energy_req),
        energy_level=level,
    )


# ---- slot kernels -------------------------------------------------------------------------
# Each kernel below takes numpy arrays of shape (B,) with ``ops=ARRAY``, or Python floats/ints
# with ``ops=SCALAR`` (see ``_ops``), and otherwise uses only arithmetic operators.
# ``InXLinkEnv`` runs them on scalars (a numpy call on a shape-(1,) array costs ~1 µs), the
# batched simulator on arrays of shape (E,): the same code, hence the same numbers slot for slot.


def _clip1(x, ops: Ops):
    return ops.minimum(ops.maximum(x, -1.0), 1.0)


def physical_kernel(k: LinkConstants, a0, a1, ops: Ops = ARRAY):
    """(ζ, m) of action components ``a0`` (power) and ``a1`` (blocklength), each in [−1, 1]."""
    u = 0.5 * (_clip1(a0, ops) + 1.0)
    if k.db_power:
        zeta = ops.exp10((k.zeta_db_min + u * k.zeta_db_span) / 10.0)
    else:
        zeta = k.zeta_min + u * k.zeta_span
    if k.fixed_m:  # 1-D action: a1 is ignored
        return zeta, k.m_max + 0.0 * zeta
    m = ops.rint(k.m_min + 0.5 * (_clip1(a1, ops) + 1.0) * k.m_span)
    return zeta, m


def _columns(action: np.ndarray) -> tuple[np.ndarray, np.ndarray | float]:
    """(a0, a1) of a (B, 2) or (B, 1) action; a 1-D action's a1 is M_max (ignored anyway)."""
    a = np.asarray(action, dtype=float)
    return a[:, 0], (a[:, 1] if a.shape[1] > 1 else 1.0)


def action_to_physical(k: LinkConstants, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Map a (B, 2) or (B, 1) action in [−1, 1] to transmit SNR ζ (linear) and integer m."""
    a0, a1 = _columns(action)
    zeta, m = physical_kernel(k, a0, a1)
    return zeta, np.broadcast_to(m, zeta.shape).astype(float)


def physical_to_action(k: LinkConstants, zeta: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Inverse of :func:`action_to_physical`, shape (B, 2); ζ is clipped to [ζ_min, ζ_max]."""
    zeta = np.minimum(np.maximum(zeta, k.zeta_min), k.zeta_max)
    m = np.asarray(m, dtype=float)
    out = np.empty(zeta.shape + (2,))
    if k.db_power:
        out[..., 0] = 2.0 * (10.0 * np.log10(zeta) - k.zeta_db_min) / k.zeta_db_span - 1.0
    else:
        out[..., 0] = 2.0 * (zeta - k.zeta_min) / k.zeta_span - 1.0
    out[..., 1] = 2.0 * (m - k.m_min) / max(k.m_span, 1.0) - 1.0
    return np.minimum(np.maximum(out, -1.0, out=out), 1.0, out=out)


def energy_reward(k: LinkConstants, energy: np.ndarray, ops: Ops = ARRAY) -> np.ndarray:
    """Normalised energy term of eq. (11), in [0, 1] (1 at E_min)."""
    mode = k.energy_mode
    if mode == "paper":  # min-max normalised EE = b/E over [b/E_max, b/E_min]
        return (k.bits / energy - k.ee_low) / (k.ee_high - k.ee_low)
    if mode == "linear":
        return 1.0 - (energy - k.e_min) / (k.e_max - k.e_min)
    return 1.0 - ops.log(energy / k.e_min) / np.log(k.e_max / k.e_min)


class SlotResult(NamedTuple):
    zeta: np.ndarray
    m: np.ndarray
    sinr: np.ndarray
    eps: np.ndarray
    outage: np.ndarray
    run: np.ndarray  # C_t, length of the outage run ending at t (0 on success)
    energy: np.ndarray  # E_t = ζ_t·m_t (eq. 5)
    reward: np.ndarray  # r_t (eq. 11)


def slot_kernel(
    k: LinkConstants, a0, a1, gain, run, w1: float, price: float = 0.0, ops: Ops = ARRAY
) -> SlotResult:
    """One slot: action components ``a0``, ``a1``, gain g_t and run C_{t−1}, arrays or scalars.

    ``price`` is λ, the charge of any outage under ``reward='aligned'`` (docs/model.md §5):
    r_t = −ω1·(λ·1{outage} + 1{C_t > L_th}) + ω2·ê(E_t), so ω1 keeps its meaning (the weight
    of the reliability side) and availability enters the return. Under ``paper`` it is
    eq. (11), which charges only runs longer than L_th.
    """
    zeta, m = physical_kernel(k, a0, a1, ops)
    rho = zeta * gain
    eps = outage_kernel(rho, m, k.bits, k.fbl_scale, ops)
    outage = eps > k.eps_th
    new_run = (run + 1) * outage  # C_t = (C_{t−1} + 1)·1{outage}
    energy = zeta * m
    reward = -w1 * (new_run > k.burst_th) + (1.0 - w1) * energy_reward(k, energy, ops)
    if k.aligned:
        reward = reward - (w1 * price) * outage
    return SlotResult(zeta, m, rho, eps, outage, new_run, energy, reward)


def link_step(
    k: LinkConstants, action: np.ndarray, gain: np.ndarray, run: np.ndarray, w1: float,
    price: float = 0.0,
) -> SlotResult:
    """Apply ``action`` (B, 2) or (B, 1) in a slot with gain g_t (B,) after outage run C_{t−1}."""
    a0, a1 = _columns(action)
    return slot_kernel(k, a0, a1, gain, run, w1, price)


def dual_update(price: float, outage_rate: float, budget: float, lr: float) -> float:
    """One step of projected dual ascent on λ: λ ← max(0, λ + lr·(outage rate − β)).

    The Lagrangian relaxation of "mean outage rate ≤ β" (RCPO, Tessler et al. 2019): λ rises
    while the last training episode had more outages than the budget, and falls otherwise.
    """
    return max(0.0, price + lr * (outage_rate - budget))


def observation_features(
    k: LinkConstants, sinr, gain, prev0, prev1, run, ops: Ops = ARRAY
) -> list:
    """The observation's columns (scalars or (B,) arrays), in float64, before the float32 cast.

    Column 0: last slot's SINR (or g) in dB, clipped to [obs_low_db, obs_high_db] and scaled to
    [−1, 1]; then optionally the previous action (``prev0``, and ``prev1`` unless the action is
    1-D, clipped) and the run length scaled by ``run_length_cap``.
    """
    sig = gain if k.obs_gain else sinr
    db = 10.0 * ops.log10(ops.maximum(sig, 1e-300))  # floored: no log10(0) warning to silence
    lo = k.obs_low_db
    cols = [2.0 * (ops.minimum(ops.maximum(db, lo), k.obs_high_db) - lo) / k.obs_span_db - 1.0]
    c = k.cfg
    if c.obs_prev_action:
        cols.append(_clip1(prev0, ops))
        if not k.fixed_m:
            cols.append(_clip1(prev1, ops))
    if c.obs_run_length:
        cols.append(2.0 * (ops.minimum(run, k.run_cap) / k.run_cap) - 1.0)
    return cols


# ---- the change context (docs/model.md §3.2): periodic changes of g -----------------------


def change_period(cfg: ScenarioConfig) -> int:
    """P [slots]: the period at which every change of g recurs under block fading with
    back-to-back messages, lcm(coherence, l); l under Gauss–Markov fading (the interference's
    part). Frame timing a synchronous transmitter knows."""
    if cfg.fading == "block":
        return math.lcm(int(cfg.coherence_slots), int(cfg.message_slots))
    return int(cfg.message_slots)


def rounding_db(cfg: ScenarioConfig) -> float:
    """δ [dB]: 16× the worst float32 rounding of the observation (fbl-la's guard, ``_quant``).

    Every back-off is raised by δ, so that a zero back-off on an unchanged channel meets ε_th
    in the table and on the air alike, instead of landing either side of it by rounding.
    """
    return (cfg.obs_high_db - cfg.obs_low_db) * 2.0**-21


def changed(newer_db: np.ndarray, older_db: np.ndarray, tol_db: float) -> np.ndarray:
    """Context 1 where the pilot moved by more than ``tol_db`` (or either is unknown, NaN), 0
    where it held; the kernel of ``causal-h``'s fit, its policy and ``obs_change_flag``.

    The tolerance is ``rounding_db`` (16× the observation's float32 rounding): a new message of
    a weak interferer can move g by less than 1e-3 dB, so any coarser test misses changes.
    """
    return ~(np.abs(np.asarray(newer_db) - np.asarray(older_db)) <= tol_db)


# ---- observation history (docs/model.md §1) -------------------------------------------------
# The history window is a list of R·k columns, like ``observation_features``' list: R quantities
# (the signal feature, each clipped action component, the outage flag), each with its k lags
# newest first, quantity-major. A column is a (B,) array in the batched simulator and a Python
# scalar in the env; a push only moves references (no column is ever written in place), so the
# same code is cheap for both.


def history_values(k: LinkConstants, sig, a0, a1, run, ops: Ops = ARRAY) -> list:
    """The R values one slot adds to the history (scalars or (B,) arrays).

    ``sig`` is the slot's signal feature (column 0's value, in [−1, 1]); ``a0``, ``a1`` its
    action components, clipped (``a1`` dropped for a 1-D action); the outage flag is
    1{C_t > 0}: slot t failed exactly when the outage run ending at it is not empty.
    """
    vals = [sig]
    if k.hist_actions:
        vals.append(_clip1(a0, ops))
        if not k.fixed_m:
            vals.append(_clip1(a1, ops))
    if k.hist_outages:
        vals.append(1.0 * (run > 0))
    return vals


def start_history(k: LinkConstants, vals: list) -> list:
    """The window (R·k columns) at reset: every lag holds the pre-episode slot's ``vals``.

    The slots before the episode are taken to be the pre-episode pilot at ζ_max (and M_max) in
    the same gain, without outage: column 0's reset rule (SPEC §1) applied to each past slot.
    """
    return [v for v in vals for _ in range(k.history)]


def push_history(k: LinkConstants, window: list, vals: list) -> list:
    """The window one slot later: ``vals`` become lag 1, each quantity's oldest lag drops out."""
    h = k.history
    out: list = []
    for r, v in enumerate(vals):
        out.append(v)
        out.extend(window[r * h : r * h + h - 1])
    return out


def change_flag(k: LinkConstants, signal: list, done: int):
    """``obs_change_flag``'s column: 1 where the signal changed one period P earlier.

    ``signal`` is [x_{t−1}, x_{t−2}, …] of the observation acted on in slot t (column 0, then
    the history's signal lags; scaled floats, scalars or (B,) arrays), ``done`` the slots
    already played (t − 1). x_{t−P} and x_{t−1−P} are ``signal[P−1]`` and ``signal[P]``; the
    second is the pre-episode pilot's copy until P slots were played, so the flag says 1 there
    ("not known"), as ``causal-h``'s context does.
    """
    p = k.change_period
    if done < p:
        return 1.0
    return 1.0 * changed(signal[p - 1], signal[p], k.change_tol)


def change_share(k: LinkConstants, signal: list, done: int):
    """``obs_change_periods``' column: the share of the last K periods whose signal changed at
    this slot's phase, 2·n/K − 1 with n = #{q ≤ K: x_{t−qP} ≠ x_{t−1−qP}} (a period not yet
    seen counts as changed, as :func:`change_flag`'s "not known"). ``signal`` is
    [x_{t−1}, x_{t−2}, …] with at least K·P + 1 entries; ``done`` as in :func:`change_flag`.
    The kernel of ``causal-ctx``'s phase context (``_causal.phase_counts``)."""
    p, n = k.change_period, 0.0
    for q in range(1, k.change_periods + 1):
        n = n + (1.0 if done < q * p else 1.0 * changed(signal[q * p - 1], signal[q * p],
                                                         k.change_tol))
    return 2.0 * n / k.change_periods - 1.0


def _context_step(k: LinkConstants, out: list, x, lags: list | None, level: tuple | None,
                  done: int) -> tuple[list | None, tuple | None]:
    """Append the change and level columns of signal ``x`` to ``out``; the next state.

    ``lags`` holds the signal's last max(1, K)·P values before ``x`` (None at reset, where
    the pre-episode pilot fills them, the history's reset rule); ``level`` (Σx, n) of every
    signal of the episode before ``x`` (None at reset)."""
    if k.change_period:
        fresh = lags is None
        if fresh:
            lags = [x] * (k.change_period * max(1, k.change_periods))
        sig = [x, *lags]
        if k.change_flag:
            out.append(change_flag(k, sig, done))
        if k.change_periods:
            out.append(change_share(k, sig, done))
        lags = lags if fresh else sig[:-1]
    if k.level:  # a running sum: the same float64 additions in the env and the simulator
        level = (x, 1) if level is None else (level[0] + x, level[1] + 1)
        out.append(level[0] / level[1])
    return lags, level


def observation_step(
    k: LinkConstants, cols: list, a0, a1, run, window: list | None, ops: Ops = ARRAY,
    done: int = 0,
) -> tuple[list, list | None]:
    """(every observation column, the window for the next slot) of one slot.

    ``cols`` are the slot's present columns (:func:`observation_features`), ``a0``, ``a1`` its
    action components and ``run`` C_t, all scalars (``ops=SCALAR``) or (B,) arrays. The history
    columns follow the present ones: the signal of slots t−2 … t−1−k (for the observation acted
    on in slot t), then per action component the same k slots, then their outage flags.
    ``window`` holds the slots before this one; None at reset, where the pre-episode pilot
    fills it (the pilot is also the slot before the pilot, so the next window is the same).
    ``done``: slots already played, for the change columns (:func:`change_flag`,
    :func:`change_share`); with a change or level column the window is a triple (history
    columns or None, the signal's lags, the running level's state), :func:`_context_step`'s.
    """
    if k.change_period or k.level:
        hist, lags, level = window if window is not None else (None, None, None)
        out, hist = _history_step(k, cols, a0, a1, run, hist, ops)
        lags, level = _context_step(k, out, cols[0], lags, level, done)
        return out, (hist, lags, level)
    return _history_step(k, cols, a0, a1, run, window, ops)


def _history_step(k: LinkConstants, cols: list, a0, a1, run, window: list | None,
                  ops: Ops) -> tuple[list, list | None]:
    """The history columns' part of :func:`observation_step`."""
    if not k.history:
        return cols, None
    vals = history_values(k, cols[0], a0, a1, run, ops)
    if window is None:
        window = start_history(k, vals)
        return cols + window, window
    return cols + window, push_history(k, window, vals)


def stack_columns(cols: list) -> np.ndarray:
    """Observation (B, len(cols)) float32 from a list of (B,) float64 columns."""
    obs = np.empty((np.shape(cols[0])[0], len(cols)), dtype=np.float32)
    for j, col in enumerate(cols):
        obs[:, j] = col  # float64 → float32, rounded to nearest (as astype)
    return obs


def observe_history(
    k: LinkConstants,
    sinr: np.ndarray,
    gain: np.ndarray,
    prev_action: np.ndarray,
    run: np.ndarray,
    window: list | None,
    done: int = 0,
) -> tuple[np.ndarray, list | None]:
    """(observation (B, obs_dim) float32, the window for the next slot) after a slot.

    ``sinr``, ``gain``, ``run`` (B,) and ``prev_action`` (B, A) are the slot's; ``window``
    (R·k columns of shape (B,)) holds the slots before it, None at reset and always None
    without history; ``done`` the slots played so far (0 at reset).
    """
    p0, p1 = _columns(prev_action)
    cols = observation_features(k, sinr, gain, p0, p1, run)
    cols, window = observation_step(k, cols, p0, p1, run, window, done=done)
    return stack_columns(cols), window


def observe(
    k: LinkConstants,
    sinr: np.ndarray,
    gain: np.ndarray,
    prev_action: np.ndarray,
    run: np.ndarray,
) -> np.ndarray:
    """Observation (B, obs_dim) float32: last slot's SINR (or g) in dB, clipped, scaled to [−1, 1].

    Optional extras (docs/model.md §1): the previous action (2 columns) and the run length scaled by
    ``run_length_cap``. With ``obs_history`` the history columns hold this slot in every lag (the
    reset rule); a run over an episode keeps its window with :func:`observe_history`.
    """
    return observe_history(k, sinr, gain, prev_action, run, None)[0]


def decode_signal(k: LinkConstants, obs: np.ndarray) -> np.ndarray:
    """Invert :func:`observe`'s first column to the observed SINR or gain (linear), shape (B,).

    Reads column 0 alone, so it works whatever columns follow (previous action, run length,
    history, an appended ω1).
    """
    c = k.cfg
    db = c.obs_low_db + 0.5 * (obs[:, 0].astype(float) + 1.0) * (c.obs_high_db - c.obs_low_db)
    return 10.0 ** (db / 10.0)


PILOT_ACTION = np.array([1.0, 1.0])  # the pilot before an episode: ζ_max (and M_max)

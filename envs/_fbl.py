"""Finite-blocklength (FBL) outage model — paper eq. (3), docs/model.md §1 "Outage probability".

All functions are pure and vectorised: arguments broadcast as numpy arrays. The kernel
:func:`outage_kernel` also runs on plain Python floats (with ``ops=SCALAR``, see ``_ops``), so
the per-step environment and the batched simulator run the same code.

Units: ``sinr`` ρ is linear (not dB); ``blocklength`` m in channel uses; ``bits`` b in bits.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from ._ops import ARRAY, Ops

Formula = Literal["normal", "paper"]

_LN2 = math.log(2.0)

#: SINR floor of the kernel. Below it ε is exactly 1.0 in floating point for any blocklength
#: below 1e190 (the Q argument is < −1e90), and V(ρ) stays far from 0, so no division by zero,
#: overflow or NaN can arise — without an ``np.errstate`` context on the hot path.
SINR_FLOOR = 1e-200


def fbl_scale(formula: Formula) -> float:
    """Factor on the Q argument: 1 for ``normal``, ln 2 for the paper's eq. (3) as printed."""
    if formula == "normal":
        return 1.0
    if formula == "paper":
        return _LN2  # eq. (3) as printed: an extra ln 2 (docs/model.md §1: units converted twice)
    raise ValueError(f"unknown FBL formula '{formula}' (normal or paper)")


def neg_q_argument(sinr, blocklength, bits: float, scale: float, ops: Ops = ARRAY):
    """−x, where ε = Q(x) = ndtr(−x), for ρ > 0 (ρ is floored at :data:`SINR_FLOOR`).

    x = (C − b/m)·sqrt(m/V) with C = log2(1+ρ) and V = (log2 e)²·(1 − (1+ρ)⁻²); the log2 e
    factors cancel, so x = (ln(1+ρ) − b·ln2/m)·sqrt(m/(1 − (1+ρ)⁻²)). ``log1p``/``expm1`` keep
    C and V accurate at small ρ, where 1 − (1+ρ)⁻² would cancel to 0.
    """
    lp = ops.log1p(ops.maximum(sinr, SINR_FLOOR))
    disp = -ops.expm1(-2.0 * lp)  # 1 − (1+ρ)⁻² = V / (log2 e)²
    x = (bits * _LN2 / blocklength - lp) * ops.sqrt(blocklength / disp)
    return x * scale if scale != 1.0 else x


def outage_kernel(sinr, blocklength, bits: float, scale: float, ops: Ops = ARRAY):
    """ε = Q(x) = ndtr(−x) on arrays (or scalars with ``ops=SCALAR``): the hot path."""
    return ops.ndtr(neg_q_argument(sinr, blocklength, bits, scale, ops))


def outage_probability(
    sinr: np.ndarray | float,
    blocklength: np.ndarray | float,
    bits: float = 50,
    formula: Formula = "normal",
) -> np.ndarray:
    """Block error probability ε of ``bits`` sent in ``blocklength`` channel uses at SINR ``sinr``.

    ε = Q((C(ρ) − b/m)/sqrt(V(ρ)/m)) (``normal``), or eq. (3) of the paper with its extra ln 2
    (``paper``). ε = 1 for ρ ≤ 0. Q is computed as ``ndtr(-x)``, which stays accurate (no
    cancellation to a wrong 0 or 1) far into both tails. Returns an array of the broadcast shape.
    """
    sinr = np.asarray(sinr, dtype=float)
    m = np.asarray(blocklength, dtype=float)
    eps = outage_kernel(sinr, m, bits, fbl_scale(formula))
    return np.where(sinr > 0.0, eps, 1.0)


def required_sinr(
    eps: float,
    blocklength: np.ndarray | float,
    bits: float = 50,
    formula: Formula = "normal",
    iters: int = 80,
) -> np.ndarray:
    """Least SINR ρ (linear) with ``outage_probability(ρ, m) <= eps``: the FBL inversion.

    ε is strictly decreasing in ρ, so a vectorised bisection on log ρ is exact to float
    precision after ``iters`` halvings of [1e-12, 1e12]. Each step tests the kernel that decides
    an outage itself, and the result is the upper end of the bracket, so it always meets ``eps``.
    """
    if not 0.0 < eps < 1.0:
        raise ValueError("eps must lie in (0, 1)")
    scale = fbl_scale(formula)
    m = np.asarray(blocklength, dtype=float)
    lo = np.full(m.shape, np.log(1e-12))
    hi = np.full(m.shape, np.log(1e12))
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        ok = outage_kernel(np.exp(mid), m, bits, scale) <= eps  # the very test of an outage
        hi = np.where(ok, mid, hi)
        lo = np.where(ok, lo, mid)
    return np.exp(hi)


def required_sinr_table(
    eps: float, m_min: int, m_max: int, bits: float = 50, formula: Formula = "normal"
) -> np.ndarray:
    """``required_sinr`` for every integer blocklength m_min..m_max; shape (m_max − m_min + 1,).

    Decreasing in m. Reference policies look the inversion up here instead of re-solving it.
    """
    return required_sinr(eps, np.arange(m_min, m_max + 1), bits, formula)

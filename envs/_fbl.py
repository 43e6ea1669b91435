"""Finite-blocklength (FBL) outage model — paper eq. (3), SPEC §1 "Outage probability".

All functions are pure and vectorised: arguments broadcast as numpy arrays.

Units: ``sinr`` ρ is linear (not dB); ``blocklength`` m in channel uses; ``bits`` b in bits.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy.special import ndtr, ndtri

Formula = Literal["normal", "paper"]

_LOG2E = 1.0 / np.log(2.0)


def _q_argument(sinr: np.ndarray, blocklength: np.ndarray, bits: float, formula: Formula):
    """Argument x of ε = Q(x); only valid where ρ > 0."""
    rho = np.maximum(sinr, np.finfo(float).tiny)
    # log1p/expm1 keep C and V accurate at small ρ, where 1 − (1+ρ)⁻² would cancel to 0.
    lp = np.log1p(rho)
    cap = lp * _LOG2E  # C(ρ) = log2(1 + ρ) [bits]
    disp = (_LOG2E**2) * -np.expm1(-2.0 * lp)  # V(ρ) = (log2 e)² (1 − (1+ρ)⁻²) [bits²]
    x = (cap - bits / blocklength) * np.sqrt(blocklength / disp)
    if formula == "paper":
        x = x * np.log(2.0)  # eq. (3) as printed: an extra ln 2 (SPEC: "units converted twice")
    elif formula != "normal":
        raise ValueError(f"unknown FBL formula '{formula}' (normal or paper)")
    return x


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
    with np.errstate(divide="ignore", invalid="ignore"):
        eps = ndtr(-_q_argument(sinr, m, bits, formula))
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
    precision after ``iters`` halvings of [1e-12, 1e12]. The result is nudged to the upper end
    of the bracket, so it always meets ``eps``.
    """
    if not 0.0 < eps < 1.0:
        raise ValueError("eps must lie in (0, 1)")
    m = np.asarray(blocklength, dtype=float)
    lo = np.full(m.shape, np.log(1e-12))
    hi = np.full(m.shape, np.log(1e12))
    target = -ndtri(eps)  # ε <= eps  ⇔  x >= Q⁻¹(eps)
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        ok = _q_argument(np.exp(mid), m, bits, formula) >= target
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

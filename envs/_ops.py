"""Elementwise primitives of the slot kernels, for numpy arrays and for Python scalars.

The slot kernels (``_fbl.outage_kernel``, ``_link.slot_kernel``, ...) are written once against
one of these two tables. ``ARRAY`` is numpy itself (the batched simulator, shape (E,)).
``SCALAR`` is for the per-step environment, where a numpy call on a one-element array costs
about 1 µs: comparisons and min/max are plain Python, ``sqrt`` is ``math.sqrt`` (both are the
correctly rounded IEEE square root), and every transcendental function still calls the numpy /
scipy ufunc — on a scalar it runs the same loop as on each element of an array, so both paths
give the same bits.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from scipy.special import ndtr


class Ops(NamedTuple):
    maximum: Any  # maximum(x, c) with c a constant; NaN in x propagates
    minimum: Any
    log1p: Any
    expm1: Any
    sqrt: Any
    ndtr: Any
    rint: Any  # round half to even
    log10: Any
    log: Any
    exp10: Any  # 10 ** x


def _exp10(x):
    return np.power(10.0, x)


ARRAY = Ops(np.maximum, np.minimum, np.log1p, np.expm1, np.sqrt, ndtr, np.rint, np.log10,
            np.log, _exp10)


def _smax(x, c):
    return c if x < c else x  # NaN < c is False: NaN propagates, as in np.maximum


def _smin(x, c):
    return c if x > c else x


def _scalar(f):
    def g(x):
        return float(f(x))

    g.__name__ = f"scalar_{getattr(f, '__name__', 'ufunc')}"
    return g


def _srint(x):
    return float(round(x)) if math.isfinite(x) else x  # round(): half to even, like np.rint


SCALAR = Ops(_smax, _smin, _scalar(np.log1p), _scalar(np.expm1), math.sqrt, _scalar(ndtr),
             _srint, _scalar(np.log10), _scalar(np.log), _scalar(_exp10))

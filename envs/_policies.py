"""Reference policies (SPEC §3): mr, ra, genie, fbl-la, olla.

A policy maps a batch of observations (B, obs_dim) to a batch of actions (B, 2) in [−1, 1]².
It is reset with the batch size before each batch of episodes. Only ``genie`` (``oracle = True``)
is handed the current slot's gain g_t; every other policy sees the observation alone and
remembers its own previous actions, as a real transmitter would.
"""

from __future__ import annotations

import inspect
from typing import Any, Protocol

import numpy as np

from ._config import ScenarioConfig
from ._fbl import outage_probability
from ._link import (
    LinkConstants,
    action_to_physical,
    decode_signal,
    link_constants,
    physical_to_action,
)


class Policy(Protocol):
    oracle: bool

    def reset(self, n: int) -> None: ...

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray: ...


def least_energy(k: LinkConstants, gain: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-ζ·m choice (ζ, m) meeting ε_th at gain g; MR where nothing meets it.

    ζ·ρ_req(m)·m falls with m, so m = M_max with the least sufficient ζ is optimal unless ζ_min
    binds; then ζ = ζ_min with the shortest m whose ρ_req(m) ≤ ζ_min·g is cheaper.
    """
    c = k.cfg
    g = np.maximum(np.asarray(gain, dtype=float), 1e-300)
    # (1 + 1e-9): the action round trip may lose an ulp; never land just short of ε_th.
    zeta = k.rho_req[-1] / g * (1.0 + 1e-9)
    m = np.full(g.shape, float(c.m_max))
    floor = zeta < k.zeta_min
    if np.any(floor):
        x = k.zeta_min * g[floor] / (1.0 + 1e-9)
        idx = np.searchsorted(-k.rho_req, -x, side="left")  # first m with ρ_req(m) ≤ x
        m[floor] = c.m_min + np.minimum(idx, k.rho_req.size - 1)
        zeta[floor] = k.zeta_min
    hopeless = zeta > k.zeta_max
    zeta[hopeless] = k.zeta_max
    m[hopeless] = c.m_max
    return zeta, m


def _to_action(k: LinkConstants, zeta: np.ndarray, m: np.ndarray) -> np.ndarray:
    return physical_to_action(k, zeta, m)


class MaxResource:
    """MR: ζ_max and M_max in every slot — the reliability bound."""

    oracle = False

    def __init__(self, cfg: ScenarioConfig) -> None:
        self.cfg = cfg

    def reset(self, n: int) -> None:
        self._a = np.ones((n, 2))

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray:
        return self._a[: obs.shape[0]]


class RandomAction:
    """RA: uniform random actions from its own generator."""

    oracle = False

    def __init__(self, cfg: ScenarioConfig, seed: int = 0) -> None:
        self.cfg = cfg
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self, n: int) -> None:
        pass

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, size=(obs.shape[0], 2))


class Genie:
    """Knows the current g_t and spends the least ζ·m that meets ε_th (MR when nothing does)."""

    oracle = True

    def __init__(self, cfg: ScenarioConfig) -> None:
        self.cfg = cfg
        self.k = link_constants(cfg)

    def reset(self, n: int) -> None:
        pass

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray:
        if gain is None:
            raise ValueError("genie needs the current gain")
        return _to_action(self.k, *least_energy(self.k, gain))


class _FromLastSlot:
    """Shared state of policies that estimate g from the last slot's observed SINR."""

    oracle = False

    def __init__(self, cfg: ScenarioConfig) -> None:
        self.cfg = cfg
        self.k = link_constants(cfg)

    def reset(self, n: int) -> None:
        self._zeta = np.full(n, self.k.zeta_max)  # the pilot went out at ζ_max
        self._m = np.full(n, float(self.cfg.m_max))
        self._first = True

    def _gain_estimate(self, obs: np.ndarray) -> np.ndarray:
        sig = decode_signal(self.k, obs)
        return sig if self.cfg.obs_signal == "gain" else sig / self._zeta

    def _remember(self, action: np.ndarray) -> np.ndarray:
        self._zeta, self._m = action_to_physical(self.k, action)
        self._first = False
        return action


class FblLinkAdaptation(_FromLastSlot):
    """fbl-la: invert the FBL model on the previous slot's g, backed off by ``margin_db``."""

    def __init__(self, cfg: ScenarioConfig, margin_db: float = 3.0) -> None:
        super().__init__(cfg)
        self.margin_db = float(margin_db)

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray:
        g = self._gain_estimate(obs) * 10.0 ** (-self.margin_db / 10.0)
        return self._remember(_to_action(self.k, *least_energy(self.k, g)))


class OuterLoop(_FromLastSlot):
    """olla: fbl-la whose margin rises by Δup on an outage and falls by Δup·ε/(1−ε) otherwise.

    The outage of the last slot is recomputed from its observed SINR and the transmitter's own
    (ζ, m) — the ACK/NACK a real link gets.
    """

    def __init__(
        self, cfg: ScenarioConfig, step_up_db: float = 1.0, init_margin_db: float = 0.0
    ) -> None:
        super().__init__(cfg)
        self.step_up_db = float(step_up_db)
        self.init_margin_db = float(init_margin_db)
        e = cfg.eps_th
        self.step_down_db = self.step_up_db * e / (1.0 - e)

    def reset(self, n: int) -> None:
        super().reset(n)
        self.margin = np.full(n, self.init_margin_db)

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray:
        g_last = self._gain_estimate(obs)
        if not self._first:
            c = self.cfg
            eps = outage_probability(g_last * self._zeta, self._m, c.packet_bits, c.fbl)
            self.margin = np.where(
                eps > c.eps_th, self.margin + self.step_up_db, self.margin - self.step_down_db
            )
        g = g_last * 10.0 ** (-self.margin / 10.0)
        return self._remember(_to_action(self.k, *least_energy(self.k, g)))


REFERENCE_POLICIES: dict[str, type] = {
    "mr": MaxResource,
    "ra": RandomAction,
    "genie": Genie,
    "fbl-la": FblLinkAdaptation,
    "olla": OuterLoop,
}

#: The parameter each reference sweeps where learners sweep ω1, with its default search range.
SWEEP_PARAMS: dict[str, tuple[str, float, float] | None] = {
    "mr": None,
    "ra": None,
    "genie": None,
    "fbl-la": ("margin_db", -3.0, 15.0),
    "olla": ("step_up_db", 0.01, 3.0),
}


def make_reference(name: str, cfg: ScenarioConfig, **params: Any) -> Policy:
    """Build a reference policy by name; unknown names and parameters raise ValueError."""
    if name not in REFERENCE_POLICIES:
        raise ValueError(
            f"unknown policy '{name}' (choose from {', '.join(REFERENCE_POLICIES)})"
        )
    cls = REFERENCE_POLICIES[name]
    allowed = set(inspect.signature(cls).parameters) - {"cfg"}
    bad = set(params) - allowed
    if bad:
        raise ValueError(
            f"policy '{name}' has no parameter {', '.join(sorted(bad))}"
            + (f" (it takes {', '.join(sorted(allowed))})" if allowed else " (it takes none)")
        )
    return cls(cfg, **params)

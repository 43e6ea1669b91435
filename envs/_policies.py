"""Reference policies (docs/model.md §3): mr, ra, genie, fbl-la, olla, const, causal, causal-h.

A policy maps a batch of observations (B, obs_dim) to a batch of actions (B, 2) in [−1, 1]².
It is reset with the batch size before each batch of episodes. Only ``genie`` (``oracle = True``)
is handed the current slot's gain g_t; every other policy sees the observation alone and
remembers its own previous actions, as a real transmitter would.
"""

from __future__ import annotations

import numpy as np

from ._causal import (
    causal_action,
    change_period,
    change_tol_db,
    changed,
    choose,
    fit_causal,
    observed_db,
)
from ._config import ScenarioConfig
from ._context import (
    DEFAULT_SETTING,
    FIT_EPISODES,
    ContextTracker,
    context_index,
    context_setting,
    fit_context,
)
from ._fbl import outage_probability
from ._link import (
    LinkConstants,
    action_to_physical,
    decode_signal,
    link_constants,
    physical_to_action,
)

#: Safety factor on the genie's SINR: the action round trip may lose an ulp of ζ; never land
#: just short of ε_th.
_SAFETY = 1.0 + 1e-9


def least_energy(
    k: LinkConstants, gain: np.ndarray, hopeless: str = "mr"
) -> tuple[np.ndarray, np.ndarray]:
    """Least-ζ·m choice (ζ, m) meeting ε_th at gain g; where nothing meets it, MR (ζ_max, M_max)
    with ``hopeless='mr'``, or the least energy (ζ_min, m_min) with ``hopeless='min'``.

    Under ``blocklength='max'`` m is M_max and ζ = max(ρ_req(M_max)/g, ζ_min).

    With ρ_req(m) the least SINR at blocklength m (decreasing in m), the cost of m is
    E(m) = m·max(ρ_req(m)/g, ζ_min), feasible when ρ_req(m)/g ≤ ζ_max. Let ``hi`` be the first
    m with ρ_req(m)/g ≤ ζ_min: from there ζ_min binds and E = ζ_min·m grows, so ``hi`` is the best
    of them. Below it E = ρ_req(m)·m/g, minimised by a range-argmin of ρ_req(m)·m over the
    feasible m < ``hi`` (a sparse table, exact for any shape of ρ_req(m)·m: under
    ``fbl='normal'`` it falls with m so the answer is m = hi − 1, under ``fbl='paper'`` it does
    not). The cheaper of the two wins.
    """
    c = k.cfg
    g = np.maximum(np.asarray(gain, dtype=float), 1e-300) / _SAFETY
    shape = g.shape
    g = g.ravel()
    if k.fixed_m:
        zeta = np.maximum(k.rho_req[-1] / g, k.zeta_min)
        lost = zeta > k.zeta_max
        zeta = np.where(lost, k.zeta_min if hopeless == "min" else k.zeta_max, zeta)
        return zeta.reshape(shape), np.full(shape, float(c.m_max))
    neg_req = -k.rho_req  # increasing
    n = neg_req.size
    lo = np.searchsorted(neg_req, -k.zeta_max * g)  # first m with ρ_req ≤ ζ_max·g
    hi = np.searchsorted(neg_req, -k.zeta_min * g)  # first m with ρ_req ≤ ζ_min·g (lo ≤ hi)
    # Candidate B: least ρ_req(m)·m over m in [lo, hi), valid when lo < hi.
    if k.energy_argmin is None:  # ρ_req(m)·m falls with m: the argmin is the last one, hi − 1
        best = np.maximum(hi - 1, 0)
    else:
        length = np.maximum(hi - lo, 1)
        level = k.energy_level[length]  # ⌊log2 length⌋
        table = k.energy_argmin.ravel()
        i1 = table[level * n + np.minimum(lo, n - 1)]
        i2 = table[level * n + np.maximum(hi - (1 << level), 0)]
        best = np.where(k.energy_req[i2] < k.energy_req[i1], i2, i1)
    # Candidate A: ζ_min at blocklength hi, valid when hi < n. B wins if A is invalid or dearer.
    use_b = (hi > lo) & ((hi == n) | (k.energy_req[best] / g < k.zeta_min * (c.m_min + hi)))
    zeta = np.where(use_b, k.rho_req[best] / g, k.zeta_min)
    m = (np.where(use_b, best, np.minimum(hi, n - 1)) + c.m_min).astype(float)
    # Nothing feasible (lo = hi = n): then use_b is False and m = M_max already; ζ = ζ_max.
    lost = lo >= n
    if hopeless == "min":  # the outage happens anyway: spend the least energy on it
        zeta = np.where(lost, k.zeta_min, zeta)
        m = np.where(lost, float(c.m_min), m)
    else:
        zeta = np.where(lost, k.zeta_max, zeta)
    return zeta.reshape(shape), m.reshape(shape)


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
    """Knows the current g_t and spends the least ζ·m that meets ε_th.

    In a slot no action can rescue it spends the least energy ζ_min·m_min (the outage happens
    anyway), or MR's with ``genie_hopeless='mr'``. This is the limit of both objectives.
    """

    oracle = True

    def __init__(self, cfg: ScenarioConfig) -> None:
        self.cfg = cfg
        self.k = link_constants(cfg)

    def reset(self, n: int) -> None:
        pass

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray:
        if gain is None:
            raise ValueError("genie needs the current gain")
        return physical_to_action(
            self.k, *least_energy(self.k, gain, self.cfg.genie_hopeless)
        )


class _FromLastSlot:
    """Shared state of policies that estimate g from the last slot's observed SINR."""

    oracle = False

    def __init__(self, cfg: ScenarioConfig) -> None:
        self.cfg = cfg
        self.k = link_constants(cfg)
        span = cfg.obs_high_db - cfg.obs_low_db  # float32 rounding: ≤ span/2·2^-24 dB
        self._quant = 10.0 ** (span * 2.0**-21 / 10.0)

    def reset(self, n: int) -> None:
        self._zeta = np.full(n, self.k.zeta_max)  # the pilot went out at ζ_max
        self._m = np.full(n, float(self.cfg.m_max))
        self._first = True

    def _gain_estimate(self, obs: np.ndarray) -> np.ndarray:
        sig = decode_signal(self.k, obs)
        return sig if self.cfg.obs_signal == "gain" else sig / self._zeta

    def _plan(self, g: np.ndarray, margin_db) -> np.ndarray:
        """Action for the least energy meeting ε_th at estimate ``g`` backed off by ``margin_db``.

        The observation is float32: the decoded g may be off by a few 1e-7 (relative). A back-off
        of 16× the worst rounding keeps a zero margin from landing a hair short of ε_th when the
        channel did not change since the last slot.
        """
        g = g * 10.0 ** (-np.asarray(margin_db) / 10.0) / self._quant
        return self._remember(physical_to_action(self.k, *least_energy(self.k, g)))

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
        return self._plan(self._gain_estimate(obs), self.margin_db)


class OuterLoop(_FromLastSlot):
    """olla: fbl-la whose margin rises by Δup on an outage and falls by Δup·β/(1−β) otherwise.

    β is the outage budget the availability target allows (``outage_budget``, a share of
    1 − A_th), so the margin settles where the outage rate is β. With β = ε_th (1e-5) the step
    down would be nil and the margin would only ratchet up. The outage of the last slot is
    recomputed from its observed SINR and the transmitter's own (ζ, m): the ACK/NACK a real
    link gets.
    """

    def __init__(
        self, cfg: ScenarioConfig, step_up_db: float = 1.0, init_margin_db: float = 0.0
    ) -> None:
        super().__init__(cfg)
        if not step_up_db > 0:
            raise ValueError(f"olla: step_up_db must be > 0, got {step_up_db}")
        self.step_up_db = float(step_up_db)
        self.init_margin_db = float(init_margin_db)
        beta = cfg.outage_budget
        self.step_down_db = self.step_up_db * beta / (1.0 - beta)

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
        return self._plan(g_last, self.margin)


class ConstantAction:
    """const: the same transmit SNR ``power_db`` [dB] and blocklength ``blocklength`` always.

    The best constant action (a sweep of ``power_db`` at M_max, the energy-optimal blocklength)
    is the bar a learner must clear to count as adaptive.
    """

    oracle = False

    def __init__(
        self, cfg: ScenarioConfig, power_db: float = 0.0, blocklength: float | None = None
    ) -> None:
        self.cfg = cfg
        self.k = link_constants(cfg)
        self.power_db = float(power_db)
        self.blocklength = float(cfg.m_max if blocklength is None else blocklength)
        if not cfg.m_min <= self.blocklength <= cfg.m_max:
            raise ValueError(
                f"const: blocklength must lie in [{cfg.m_min}, {cfg.m_max}], got {blocklength}"
            )

    def reset(self, n: int) -> None:
        z = np.full(n, 10.0 ** (self.power_db / 10.0))
        self._a = physical_to_action(self.k, z, np.full(n, self.blocklength))

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray:
        return self._a[: obs.shape[0]]


class CausalPolicy(_FromLastSlot):
    """causal: the best stationary rule of the last slot's g (docs/model.md §3.1, ``_causal``).

    In the bin of its estimate of g_{t−1} (the pilot, or ρ_{t−1}/ζ_{t−1} from its own last
    power under ``obs_signal='sinr'``) it gives up or backs fbl-la's inversion off by the bin's
    margin, whichever minimises e_bj + λ·p_bj in the table fitted on ``episodes`` training
    episodes, λ = 10^(``price_db``/10). Vectorised over the batch; the fit is cached per
    scenario, so building one per price costs nothing.
    """

    #: P of the change context its table is fitted with (0: none; causal-h sets one)
    period = 0
    jump_db = 0.0

    def __init__(
        self, cfg: ScenarioConfig, price_db: float = 0.0, episodes: int = 200, bins: int = 16,
        seed: int = 0,
    ) -> None:
        super().__init__(cfg)
        self.price_db = float(price_db)
        self.table = fit_causal(cfg, episodes, bins, seed=seed, period=self.period,
                                jump_db=self.jump_db)
        self.choice = choose(self.table, self.price_db)

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray:
        """Action (B, action_dim) for observations (B, obs_dim); never looks at ``gain``."""
        x = observed_db(self.cfg, self._gain_estimate(obs))
        zeta, m = causal_action(self.k, self.table, self.choice, x)
        return self._remember(physical_to_action(self.k, zeta, m))[:, : self.cfg.action_dim]

class CausalHistoryPolicy(CausalPolicy):
    """causal-h: ``causal`` with one bit of its own pilot history (docs/model.md §3.1).

    It remembers the last P + 1 pilots it observed (P = ``period``, by default
    ``change_period``: lcm(coherence, l) under block fading) and reads the table of
    (context, bin), the context being whether the pilot changed one period ago — when it did
    not, g_t = g_{t−1} under periodic blocks and messages. Fitted on training episodes only,
    as ``causal``; it needs no history in the observation (it keeps its own).
    """

    def __init__(
        self, cfg: ScenarioConfig, price_db: float = 0.0, episodes: int = 200, bins: int = 16,
        seed: int = 0, period: int = 0, jump_db: float = 0.0,
    ) -> None:
        self.period = int(period) if period else change_period(cfg)
        self.jump_db = float(jump_db)
        super().__init__(cfg, price_db, episodes, bins, seed)

    def reset(self, n: int) -> None:
        super().reset(n)
        self._seen = np.full((n, self.period + 1), np.nan)  # newest first: x_{t−1}, x_{t−2}, …

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray:
        x = observed_db(self.cfg, self._gain_estimate(obs))
        self._seen = np.concatenate([x[:, None], self._seen[:, :-1]], axis=1)
        p = self.period  # x_{t−P} and x_{t−1−P}: columns P − 1 and P
        ctx = changed(self._seen[:, p - 1], self._seen[:, p], change_tol_db(self.cfg, self.jump_db))
        zeta, m = causal_action(self.k, self.table, self.choice, x, ctx)
        return self._remember(physical_to_action(self.k, zeta, m))[:, : self.cfg.action_dim]


class CausalContextPolicy(CausalPolicy):
    """causal-ctx: ``causal`` per context of its own past pilots (docs/model.md §3.3,
    ``_context``): the phase of past changes over ``phase_periods`` periods, the size of the
    change at this phase a period ago (``jump_bins`` bins) and the running level
    (``level_bins`` bins, of the last ``level_window`` + 1 pilots, 0: the episode). Fitted
    on ``episodes`` training episodes; one price λ = 10^(``price_db``/10).

    ``setting`` names the defaults of those four (``CTX_SETTINGS``: ``past``, the statistics
    of the whole episode so far, or ``h10f``, what 11 pilots hold); a field given overrides
    its setting's. All four at 0 is ``causal``, ``phase_periods=1`` alone ``causal-h``."""

    def __init__(
        self, cfg: ScenarioConfig, price_db: float = 0.0, episodes: int = FIT_EPISODES,
        bins: int = 16, seed: int = 0, setting: str = DEFAULT_SETTING,
        phase_periods: int | None = None, jump_bins: int | None = None,
        level_bins: int | None = None, level_window: int | None = None, jump_db: float = 0.0,
    ) -> None:
        _FromLastSlot.__init__(self, cfg)
        self.price_db = float(price_db)
        self.contexts = context_setting({
            "setting": setting, "phase_periods": phase_periods, "jump_bins": jump_bins,
            "level_bins": level_bins, "level_window": level_window})
        self.fitted = fit_context(cfg, self.contexts, episodes, bins, seed=seed,
                                  jump_db=jump_db)
        self.table = self.fitted.table
        self.choice = choose(self.table, self.price_db)

    def reset(self, n: int) -> None:
        super().reset(n)
        self._tracker = ContextTracker(self.contexts, change_period(self.cfg),
                                       self.fitted.tol_db, n)

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray:
        x = observed_db(self.cfg, self._gain_estimate(obs))
        ctx = context_index(self.fitted, *self._tracker.push(x))
        zeta, m = causal_action(self.k, self.table, self.choice, x, ctx)
        return self._remember(physical_to_action(self.k, zeta, m))[:, : self.cfg.action_dim]

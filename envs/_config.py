"""Scenario configuration (docs/model.md §1): one frozen dataclass, the source of every setting.

The CLI's ``--set key=value``, the presets and the metadata stored with a study are all generated
from :class:`ScenarioConfig` — its fields, types, defaults and docstrings — never restated.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import typing
from dataclasses import dataclass, field
from typing import Any, Literal

from ._suggest import did_you_mean


def _f(default: Any, doc: str, **kw: Any) -> Any:
    """A dataclass field carrying its documentation in ``metadata['doc']``."""
    if isinstance(default, list | dict):
        return field(default_factory=lambda: copy.deepcopy(default), metadata={"doc": doc, **kw})
    return field(default=default, metadata={"doc": doc, **kw})


class ConfigError(ValueError):
    """A scenario setting is unknown, malformed or out of range (one-line message)."""


@dataclass(frozen=True)
class ScenarioConfig:
    """Every setting of the in-X subnetwork link scenario (docs/model.md §1, paper Table II).

    Powers are normalised to the noise (σ² = 1), so the transmit SNR ζ = p/σ² is dimensionless;
    energies E = ζ·m are in units of noise energy per channel use × channel uses.
    """

    slot_s: float = _f(1e-4, "mini-slot duration [s] (0.1 ms)")
    episode_slots: int = _f(500, "slots per episode, S in Algorithm 1")
    n_interferers: int = _f(5, "number of interfering subnetworks, N")
    activation: float = _f(1.0, "μ: probability that an idle interferer starts a message per slot")
    message_slots: int = _f(10, "l: message duration of an interferer [slots]")
    inr_low_db: float = _f(-10.0, "lower end of the mean-INR draw U[low, high] [dB]")
    inr_high_db: float = _f(5.0, "upper end of the mean-INR draw U[low, high] [dB]")
    inr_mode: Literal["aggregate", "per_interferer"] = _f(
        "aggregate",
        "aggregate: one mean INR per episode split equally over N; per_interferer: one each",
    )
    fading: Literal["block", "ar1"] = _f(
        "block", "desired-link fading: Rayleigh block or Gauss–Markov AR(1)"
    )
    coherence_slots: int = _f(10, "block-fading coherence [slots] (fading='block')")
    doppler_hz: float = _f(100.0, "maximum Doppler shift f_d [Hz] (fading='ar1')")
    zeta_min_db: float = _f(-20.0, "least transmit SNR ζ_min [dB]")
    zeta_max_db: float = _f(20.0, "largest transmit SNR ζ_max [dB]")
    m_min: int = _f(50, "least blocklength [channel uses]")
    m_max: int = _f(1000, "largest blocklength M_max [channel uses]")
    packet_bits: int = _f(50, "packet size b [bits]")
    eps_th: float = _f(1e-5, "target outage ε_th; slot t is an outage when ε_t > ε_th")
    availability_th: float = _f(0.98, "availability target A_th per episode")
    burst_th: int = _f(2, "consecutive-outage threshold L_th [slots]")
    feasible_fraction: float = _f(0.9, "share of test episodes that must meet A_th (Alg. 1 l.20)")
    w1: float = _f(0.3, "ω1, weight of the outage term in the reward (ω2 = 1 − ω1)")
    fbl: Literal["normal", "paper"] = _f(
        "normal", "FBL formula: consistent normal approximation, or eq. (3) exactly as printed"
    )
    power_scale: Literal["linear", "db"] = _f(
        "linear", "map action[0] onto [ζ_min, ζ_max] linearly in ζ or linearly in dB"
    )
    energy_reward: Literal["paper", "linear", "log"] = _f(
        "paper", "energy term of eq. (11): min-max EE (paper), linear in E, or linear in log E"
    )
    obs_signal: Literal["sinr", "gain"] = _f(
        "sinr", "observed signal: last slot's SINR ρ (paper) or its gain-to-I+N ratio g"
    )
    obs_prev_action: bool = _f(False, "append the previous action to the observation")
    obs_run_length: bool = _f(False, "append the current outage-run length to the observation")
    obs_low_db: float = _f(-30.0, "observation clip, low end [dB]")
    obs_high_db: float = _f(50.0, "observation clip, high end [dB]")
    run_length_cap: int = _f(10, "run length at which the observed run length saturates")
    # ---- observation history (docs/model.md §1); off by default. ``sparse``: stored only
    # when set, so every scenario made before these fields existed keeps its stored form ----
    obs_history: int = _f(
        0,
        "k: append the observed signal of the k slots before the last one (dB, clipped, scaled)",
        sparse=True,
    )
    obs_history_actions: bool = _f(
        False, "append the actions of those k slots (needs obs_prev_action)", sparse=True
    )
    obs_history_outages: bool = _f(
        False, "append the outage flags (0/1) of those k slots (needs obs_run_length)",
        sparse=True,
    )
    obs_change_flag: bool = _f(
        False, "append 1 where the observed signal changed one period P earlier (between slots "
        "t−1−P and t−P; 1 while unknown), 0 where it held: causal-h's context bit "
        "(P = lcm(coherence, l) under block fading, l otherwise; the env keeps the P pilots "
        "it needs, with or without obs_history)",
        sparse=True,
    )
    obs_change_periods: int = _f(
        0, "K: append the share of the last K periods in which the observed signal changed at "
        "this slot's phase (between t−1−qP and t−qP, q = 1..K; unknown counts as changed), "
        "scaled to [−1, 1]: causal-ctx's phase context (K = 1 is obs_change_flag's bit)",
        sparse=True,
    )
    obs_level: bool = _f(
        False, "append the episode's running level: the mean of every observed signal of the "
        "episode so far (column 0's scale, the pre-episode pilot included), causal-ctx's level "
        "context",
        sparse=True,
    )
    ql_bins: int = _f(10, "action grid points per dimension for discrete agents (QL)")
    # ---- the aligned formulation (docs/model.md §5); the defaults are the paper's ----------
    reward: Literal["paper", "aligned"] = _f(
        "paper",
        "paper: eq. (11); aligned: also charges every outage at the price λ (outage_price)",
    )
    outage_price: float = _f(
        20.0, "λ: price of one outage, times ω1, in the aligned reward (start of dual ascent)"
    )
    dual_lr: float = _f(
        0.0, "dual-ascent step on λ per training episode (aligned; 0 keeps λ fixed)"
    )
    outage_budget_share: float = _f(
        0.5, "outage budget β as a share of 1 − A_th: dual ascent and olla steer to it"
    )
    blocklength: Literal["action", "max"] = _f(
        "action", "action: the agent picks m (2-D action); max: m = M_max, 1-D power action"
    )
    genie_hopeless: Literal["min", "mr"] = _f(
        "min", "what genie spends in a slot no action can rescue: least energy, or MR's"
    )

    def __post_init__(self) -> None:
        _validate(self)

    # ---- derived quantities (pure, cheap) ------------------------------------------------
    @property
    def zeta_min(self) -> float:
        return 10.0 ** (self.zeta_min_db / 10.0)

    @property
    def zeta_max(self) -> float:
        return 10.0 ** (self.zeta_max_db / 10.0)

    @property
    def e_min(self) -> float:
        """Least energy per slot, ζ_min·m_min."""
        return self.zeta_min * self.m_min

    @property
    def e_max(self) -> float:
        """Largest energy per slot, ζ_max·M_max (the MR policy)."""
        return self.zeta_max * self.m_max

    @property
    def action_dim(self) -> int:
        """2 (power, blocklength), or 1 (power) when ``blocklength='max'``."""
        return 1 if self.blocklength == "max" else 2

    @property
    def history_width(self) -> int:
        """Values stored per past slot: the signal, its action (A) and its outage flag."""
        return (1 + self.action_dim * int(self.obs_history_actions)
                + int(self.obs_history_outages))

    @property
    def obs_dim(self) -> int:
        """Present columns (signal, previous action, run length), then k × history_width."""
        present = 1 + self.action_dim * int(self.obs_prev_action) + int(self.obs_run_length)
        return (present + self.obs_history * self.history_width + int(self.obs_change_flag)
                + int(self.obs_change_periods > 0) + int(self.obs_level))

    @property
    def outage_budget(self) -> float:
        """β = share·(1 − A_th): the mean outage rate dual ascent and olla steer to."""
        return self.outage_budget_share * (1.0 - self.availability_th)

    # ---- (de)serialisation ----------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Every field, except a ``sparse`` one at its default.

        Studies store this dict and refuse a resume whose dict differs, so a field added later
        (``sparse`` in its metadata) appears only when set: a scenario that does not use it
        serialises exactly as it did before the field existed. ``from_dict`` restores the
        default of a missing field.
        """
        d = dataclasses.asdict(self)
        for f in dataclasses.fields(self):
            if f.metadata.get("sparse") and d[f.name] == f.default:
                del d[f.name]
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ScenarioConfig:
        unknown = set(d) - set(field_names())
        if unknown:
            raise ConfigError(f"unknown scenario key(s): {', '.join(sorted(unknown))}")
        return cls(**d)

    def replace(self, **changes: Any) -> ScenarioConfig:
        return dataclasses.replace(self, **changes)

    def with_overrides(self, items: list[str] | tuple[str, ...]) -> ScenarioConfig:
        """Apply ``key=value`` strings (the CLI's ``--set``), parsed by each field's type."""
        return self.replace(**parse_overrides(items))


#: Named formulations: the scenario settings each one changes from the defaults (the paper's).
#: ``aligned`` (docs/model.md §5) is the formulation whose return a feasible, low-energy link
#: maximises; which ingredients it keeps was decided by the ablation in docs/results.md.
FORMULATIONS: dict[str, dict[str, Any]] = {
    "paper": {},
    "aligned": {
        "reward": "aligned",  # every outage costs λ (availability enters the return)
        "energy_reward": "log",  # linear in log E: each dB of power costs the same
        "obs_signal": "gain",  # last slot's pilot g: does not depend on the agent's own action
        "obs_run_length": True,
        "power_scale": "db",  # efficient powers are not squeezed into 0.07 of the action box
        "blocklength": "max",  # E per unit gain is within 2 % of its least for m >= 300
    },
}


def formulation(name: str) -> ScenarioConfig:
    """The scenario of a named formulation (``paper`` or ``aligned``)."""
    if name not in FORMULATIONS:
        raise ConfigError(f"unknown formulation '{name}' (choose from {', '.join(FORMULATIONS)})")
    return ScenarioConfig(**FORMULATIONS[name])


def field_names() -> list[str]:
    return [f.name for f in dataclasses.fields(ScenarioConfig)]


def field_docs() -> dict[str, str]:
    """Field name → its documentation line (``--help``, the settings table of docs/cli.md)."""
    return {f.name: f.metadata["doc"] for f in dataclasses.fields(ScenarioConfig)}


_HINTS: dict[str, Any] = {}


def _hints() -> dict[str, Any]:
    if not _HINTS:
        _HINTS.update(typing.get_type_hints(ScenarioConfig))
    return _HINTS


def parse_value(key: str, text: str) -> Any:
    """Parse ``text`` as the type of field ``key``; raise :class:`ConfigError` with one line."""
    hints = _hints()
    if key not in hints:
        # one line a terminal shows whole: the closest key, not all of them
        raise ConfigError(f"unknown scenario key '{key}'{did_you_mean(key, field_names())} "
                          "(`linkadapt scenario` lists every setting)")
    tp = hints[key]
    try:
        if typing.get_origin(tp) is Literal:
            choices = typing.get_args(tp)
            if text not in choices:
                raise ConfigError(f"{key} must be one of {', '.join(choices)}, got '{text}'")
            return text
        if tp is bool:
            low = text.strip().lower()
            if low in ("1", "true", "yes", "on"):
                return True
            if low in ("0", "false", "no", "off"):
                return False
            raise ValueError
        if tp is int:
            v = float(text)
            if not math.isfinite(v) or v != int(v):
                raise ValueError
            return int(v)
        v = tp(text)
        if tp is float and not math.isfinite(v):
            raise ConfigError(f"{key} must be a finite number, got '{text}'")
        return v
    except ConfigError:
        raise
    except (TypeError, ValueError):
        name = getattr(tp, "__name__", tp)
        raise ConfigError(f"{key}: cannot parse '{text}' as {name}") from None


def parse_overrides(items: list[str] | tuple[str, ...]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set expects key=value, got '{item}'")
        key, text = item.split("=", 1)
        out[key.strip()] = parse_value(key.strip(), text.strip())
    return out


def _validate(c: ScenarioConfig) -> None:
    hints = _hints()
    for f in dataclasses.fields(c):
        v = getattr(c, f.name)
        tp = hints[f.name]
        if typing.get_origin(tp) is Literal:
            if v not in typing.get_args(tp):
                raise ConfigError(f"{f.name} must be one of {', '.join(typing.get_args(tp))}")
        elif tp is bool:
            if not isinstance(v, bool):
                raise ConfigError(f"{f.name} must be a boolean")
        elif tp is int:
            if isinstance(v, bool) or not isinstance(v, int):
                raise ConfigError(f"{f.name} must be an integer, got {v!r}")
        elif tp is float:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"{f.name} must be a finite number, got {v!r}")

    def need(ok: bool, msg: str) -> None:
        if not ok:
            raise ConfigError(msg)

    need(c.slot_s > 0, "slot_s must be > 0")
    need(c.episode_slots >= 1, "episode_slots must be >= 1")
    need(c.n_interferers >= 0, "n_interferers must be >= 0")
    need(0.0 < c.activation <= 1.0, f"activation μ must lie in (0, 1], got {c.activation}")
    need(c.message_slots >= 1, "message_slots must be >= 1")
    need(c.inr_low_db <= c.inr_high_db, "inr_low_db must be <= inr_high_db")
    need(c.coherence_slots >= 1, "coherence_slots must be >= 1")
    need(c.doppler_hz >= 0, "doppler_hz must be >= 0")
    need(c.zeta_min_db < c.zeta_max_db, "zeta_min_db must be < zeta_max_db (ζ_min > ζ_max?)")
    need(c.m_min >= 1, f"m_min must be a positive blocklength, got {c.m_min}")
    need(c.m_min <= c.m_max, "m_min must be <= m_max")
    need(c.packet_bits >= 1, "packet_bits must be >= 1")
    need(0.0 < c.eps_th < 1.0, "eps_th must lie in (0, 1)")
    need(0.0 < c.availability_th <= 1.0, "availability_th must lie in (0, 1]")
    need(c.burst_th >= 0, "burst_th must be >= 0")
    need(0.0 < c.feasible_fraction <= 1.0, "feasible_fraction must lie in (0, 1]")
    need(0.0 <= c.w1 <= 1.0, f"w1 must lie in [0, 1], got {c.w1}")
    need(c.obs_low_db < c.obs_high_db, "obs_low_db must be < obs_high_db")
    need(c.run_length_cap >= 1, "run_length_cap must be >= 1")
    _validate_history(c)
    need(c.ql_bins >= 2, "ql_bins must be >= 2")
    need(0.0 <= c.outage_price <= 1e6, f"outage_price must lie in [0, 1e6], got {c.outage_price}")
    need(0.0 <= c.dual_lr <= 1e6, f"dual_lr must lie in [0, 1e6], got {c.dual_lr}")
    need(0.0 < c.outage_budget_share <= 1.0,
         f"outage_budget_share must lie in (0, 1], got {c.outage_budget_share}")


def _validate_history(c: ScenarioConfig) -> None:
    """The history extends the present columns back in time, so it needs them."""
    if not 0 <= c.obs_history <= c.episode_slots:
        # Past the episode start every column only repeats the pre-episode pilot.
        raise ConfigError(
            f"obs_history must lie in [0, episode_slots = {c.episode_slots}], got {c.obs_history}"
        )
    if not 0 <= c.obs_change_periods <= c.episode_slots:
        raise ConfigError(f"obs_change_periods must lie in [0, episode_slots = "
                          f"{c.episode_slots}], got {c.obs_change_periods}")
    for flag, needs in (("obs_history_actions", "obs_prev_action"),
                        ("obs_history_outages", "obs_run_length")):
        if getattr(c, flag) and c.obs_history < 1:
            raise ConfigError(f"{flag} needs obs_history >= 1")
        if getattr(c, flag) and not getattr(c, needs):
            raise ConfigError(
                f"{flag} needs {needs}: the last slot's value lives in that column, the "
                "history holds the k slots before it"
            )

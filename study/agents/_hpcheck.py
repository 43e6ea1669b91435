"""What a ``--hyperparams`` value may be: each known key's type and range, checked before a
study is created or loaded, so that a bad value costs one line, not a study of failed trials
locked with it (SB3 would raise deep inside training: an ``AssertionError`` from its schedule,
a ``TypeError`` from torch)."""

from __future__ import annotations

import math
from typing import Any

from linkadapt.study.core import LinkadaptError

# key -> (kind, low, high, low_open): kind is "float", "int" or "bool"
_RULES: dict[str, tuple[str, float, float, bool]] = {
    "learning_rate": ("float", 0.0, 1.0, True), "lr": ("float", 0.0, 1.0, True),
    "gamma": ("float", 0.0, 1.0, False), "tau": ("float", 0.0, 1.0, True),
    "gae_lambda": ("float", 0.0, 1.0, False), "clip_range": ("float", 0.0, 1.0, True),
    "vf_coef": ("float", 0.0, math.inf, False), "max_grad_norm": ("float", 0.0, math.inf, True),
    "action_noise": ("float", 0.0, math.inf, False), "alpha": ("float", 0.0, 1.0, True),
    "target_policy_noise": ("float", 0.0, math.inf, False),
    "target_noise_clip": ("float", 0.0, math.inf, False),
    "eps_final": ("float", 0.0, 1.0, False), "explore_fraction": ("float", 0.0, 1.0, False),
    "rms_prop_eps": ("float", 0.0, math.inf, True),
    "batch_size": ("int", 1, math.inf, False), "buffer_size": ("int", 1, math.inf, False),
    "learning_starts": ("int", 0, math.inf, False), "n_steps": ("int", 1, math.inf, False),
    "n_epochs": ("int", 1, math.inf, False), "train_freq": ("int", 1, math.inf, False),
    "policy_delay": ("int", 1, math.inf, False), "sde_sample_freq": ("int", -1, math.inf, False),
    "target_update_interval": ("int", 1, math.inf, False),
    "stats_window_size": ("int", 1, math.inf, False), "bins": ("int", 2, math.inf, False),
    "sinr_bins": ("int", 2, math.inf, False), "run_states": ("int", 1, math.inf, False),
    "warmup": ("int", 0, math.inf, False), "lstm": ("int", 1, math.inf, False),
    "use_sde": ("bool", 0, 0, False), "use_sde_at_warmup": ("bool", 0, 0, False),
    "normalize_advantage": ("bool", 0, 0, False), "optimize_memory_usage": ("bool", 0, 0, False),
    "use_rms_prop": ("bool", 0, 0, False), "ent_auto": ("bool", 0, 0, False),
}


def _range(low: float, high: float, low_open: bool) -> str:
    hi = "∞)" if math.isinf(high) else f"{high:g}]"
    return f"{'(' if low_open else '['}{low:g}, {hi}"


def _bad(key: str, value: Any, expected: str) -> LinkadaptError:
    return LinkadaptError(f"--hyperparams {key}={value!r}: expected {expected}")


def check_value(key: str, value: Any) -> None:
    """Raise a one-line ``LinkadaptError`` naming the key, the value and what was expected
    when ``value`` cannot work for ``key``; keys without a rule pass."""
    if key == "net":
        if not (isinstance(value, list | tuple) and value
                and all(isinstance(v, int) and not isinstance(v, bool) and v >= 1
                        for v in value)):
            raise _bad(key, value, "a list of layer widths, each an integer >= 1 ([64, 64])")
        return
    if key == "gradient_steps":
        if isinstance(value, bool) or not isinstance(value, int) or not (value >= 1
                                                                         or value == -1):
            raise _bad(key, value, "an integer >= 1, or -1 (as many as steps collected)")
        return
    if key == "ent_coef":
        if isinstance(value, str) and (value == "auto" or value.startswith("auto_")):
            return
        if isinstance(value, bool) or not isinstance(value, int | float) or \
                not math.isfinite(value) or value < 0:
            raise _bad(key, value, "a number >= 0, 'auto' or 'auto_INIT'")
        return
    rule = _RULES.get(key)
    if rule is None:
        return
    kind, low, high, low_open = rule
    if kind == "bool":
        if not isinstance(value, bool):
            raise _bad(key, value, "True or False")
        return
    if kind == "int" and (isinstance(value, bool) or not isinstance(value, int)):
        raise _bad(key, value, f"an integer in {_range(low, high, low_open)}")
    if kind == "float" and (isinstance(value, bool) or not isinstance(value, int | float)):
        raise _bad(key, value, f"a number in {_range(low, high, low_open)}")
    ok = math.isfinite(value) and (value > low if low_open else value >= low) and value <= high
    if not ok:
        raise _bad(key, value, f"{'an integer' if kind == 'int' else 'a number'} in "
                   f"{_range(low, high, low_open)}")

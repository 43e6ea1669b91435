"""Study budgets (SPEC §4 "Presets") as frozen dataclasses; CLI flags are generated from them."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from ._errors import LinkadaptError


@dataclass(frozen=True)
class Preset:
    """The budget of every trial of a study."""

    name: str = field(metadata={"doc": "preset name"})
    trials: int = field(metadata={"doc": "default total number of complete trials (T)"})
    train_episodes: int = field(
        metadata={"doc": "training episodes per trial (50 in the paper: 25,000 slots)"}
    )
    test_episodes: int = field(metadata={"doc": "test episodes per trial, E (1000 in the paper)"})

    def to_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)

    def with_overrides(self, **changes: int | None) -> Preset:
        changes = {k: v for k, v in changes.items() if v is not None}
        for k, v in changes.items():
            if isinstance(v, int) and v < 1:
                raise LinkadaptError(f"--{k.replace('_', '-')} must be >= 1, got {v}")
        return dataclasses.replace(self, **changes)


PRESETS: dict[str, Preset] = {
    "paper": Preset("paper", trials=100, train_episodes=50, test_episodes=1000),
    "quick": Preset("quick", trials=4, train_episodes=2, test_episodes=200),
}

#: Preset fields a user may override from the CLI (``--train-episodes`` …).
OVERRIDABLE = [f for f in dataclasses.fields(Preset) if f.name not in ("name", "trials")]


def get_preset(name: str) -> Preset:
    if name not in PRESETS:
        raise LinkadaptError(f"unknown preset '{name}' (choose from {', '.join(PRESETS)})")
    return PRESETS[name]

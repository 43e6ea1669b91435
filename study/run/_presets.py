"""Study budgets (docs/model.md §4) as frozen dataclasses; CLI flags are generated from them."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from linkadapt.study.core import LinkadaptError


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
    # The aligned formulation's budget (docs/results.md): 100 episodes = 50,000 slots a trial.
    "aligned": Preset("aligned", trials=20, train_episodes=100, test_episodes=1000),
}

def get_preset(name: str) -> Preset:
    if name not in PRESETS:
        raise LinkadaptError(f"unknown preset '{name}' (choose from {', '.join(PRESETS)})")
    return PRESETS[name]

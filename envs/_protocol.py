"""The batched policy protocol every policy follows (references, learners, the genie).

A policy maps a batch of observations (B, obs_dim) to a batch of actions (B, action_dim) in
[−1, 1]. It is reset with the batch size before each batch of episodes. Only an ``oracle``
policy (the genie) is handed the current slot's gain g_t, shape (B,).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Policy(Protocol):
    oracle: bool

    def reset(self, n: int) -> None: ...

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray: ...

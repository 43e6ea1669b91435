"""Batched simulator: E episodes side by side as arrays, slot for slot identical to InXLinkEnv.

Episode i is drawn from :func:`episode_rng` ``(seeds[i])`` — the very generator
``gymnasium.utils.seeding.np_random(seeds[i])`` builds — exactly as
``InXLinkEnv.reset(seed=seeds[i])`` draws it, and every slot goes through the same
``link_step``/``observe_history`` kernels (the history window included), so stepping the env E
times gives the same numbers. Because the channel does not depend on the actions, all policies
tested on the same seeds face the same channel realisations (common random numbers): their
comparison is paired.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _metrics as mx
from ._channel import draw_episodes
from ._config import ScenarioConfig
from ._link import PILOT_ACTION, link_constants, link_step, observe_history
from ._protocol import Policy

#: Spawn keys that keep seed streams apart: test episodes never reuse a training seed.
TRAIN_STREAM = 0x7A1
TEST_STREAM = 0x7E57
#: Validation episodes seen during training (``--eval-freq``): never a test episode.
VALIDATION_STREAM = 0x7A11D


def episode_seeds(seed: int, n: int, stream: int = TEST_STREAM) -> list[int]:
    """``n`` episode seeds derived from ``seed`` for one stream (test by default)."""
    ss = np.random.SeedSequence(seed, spawn_key=(stream,))
    return [int(s) for s in ss.generate_state(n, dtype=np.uint64)]


def train_seed(seed: int, index: int, agent_seed: int = 0) -> int:
    """The training seed of agent ``index`` of a study seeded ``seed``.

    ``agent_seed`` > 0 draws an independent seed for the same (study seed, index): studies that
    differ only there share their test slots (``episode_seeds``) and train on other seeds. With
    0 the spawn key is the one used before ``agent_seed`` existed, so old studies keep theirs.
    """
    key = (TRAIN_STREAM, index) if agent_seed == 0 else (TRAIN_STREAM, index, agent_seed)
    return int(np.random.SeedSequence(seed, spawn_key=key).generate_state(1)[0])


def episode_rng(seed: int) -> np.random.Generator:
    """The generator of an episode seeded with ``seed``.

    ``Generator(PCG64(SeedSequence(seed)))`` is what ``gymnasium.utils.seeding.np_random(seed)``
    returns (and ``InXLinkEnv.reset(seed=seed)`` installs as ``np_random``), built without its
    argument checks and its RandomNumberGenerator subclass (tests check the two are identical).
    """
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))


#: Episodes whose channel is drawn at once (bounds the (E, N, S+1) interferer arrays' memory).
DRAW_CHUNK = 1024


def draw_gains(cfg: ScenarioConfig, seeds: list[int]) -> np.ndarray:
    """g_t of every episode, shape (E, S + 1), drawn as ``InXLinkEnv.reset(seed)`` draws it."""
    parts = [
        draw_episodes(cfg, [episode_rng(s) for s in seeds[i : i + DRAW_CHUNK]]).gain
        for i in range(0, len(seeds), DRAW_CHUNK)
    ]
    return np.concatenate(parts) if parts else np.zeros((0, cfg.episode_slots + 1))


@dataclass(frozen=True)
class SlotArrays:
    """Per-slot arrays, each of shape (E, S)."""

    action: np.ndarray  # (E, S, A): A = 2, or the policy's 1 under blocklength='max'
    zeta: np.ndarray
    blocklength: np.ndarray
    sinr: np.ndarray
    gain: np.ndarray
    eps: np.ndarray
    outage: np.ndarray
    run: np.ndarray
    energy: np.ndarray
    reward: np.ndarray
    obs: np.ndarray  # (E, S, obs_dim): the observation each action was taken on


@dataclass(frozen=True)
class SimResult:
    """One test run: summary (docs/model.md §2), per-episode metrics and burst histogram."""

    summary: dict[str, Any]
    episodes: dict[str, np.ndarray]
    bursts: np.ndarray  # bursts[L] = number of maximal outage runs of length L
    slots: SlotArrays | None = None


def summarize(cfg: ScenarioConfig, outage, run, energy, reward, seeds) -> SimResult:
    """All docs/model.md §2 metrics from per-slot arrays of shape (E, S)."""
    avail = mx.availability(outage)
    ffrac = mx.feasible_episode_fraction(avail, cfg.availability_th)
    ep_reward = mx.mean_reward(reward)
    summary: dict[str, Any] = {
        "energy_fraction": mx.energy_fraction(energy, cfg.e_max),
        "f1": mx.f1(run, cfg.burst_th),
        "f1_slots": int(np.count_nonzero(run > cfg.burst_th)),
        "feasible_episode_fraction": ffrac,
        "feasible": bool(ffrac >= cfg.feasible_fraction),
        "mean_availability": float(np.mean(avail)),
        "mean_unavailability": float(np.mean(1.0 - avail)),
        "unavailability_p90": mx.unavailability_p90(avail),
        "max_consecutive_outages": mx.max_consecutive_outages(run),
        "mean_reward": float(np.mean(ep_reward)),
        "episodes": int(outage.shape[0]),
        "steps": int(outage.shape[1]),
    }
    episodes = {
        "episode": np.arange(outage.shape[0]),
        "seed": np.asarray(seeds, dtype=np.uint64),
        "availability": avail,
        "unavailability": 1.0 - avail,
        "energy_fraction": np.mean(energy, axis=1) / cfg.e_max,
        "mean_reward": ep_reward,
        "max_consecutive_outages": run.max(axis=1) if run.size else np.zeros(0, int),
    }
    return SimResult(summary, episodes, mx.burst_histogram(run))


def simulate(
    policy: Policy,
    config: ScenarioConfig | None = None,
    episodes: int = 1000,
    seed: int = 0,
    *,
    seeds: list[int] | None = None,
    record: bool = False,
) -> SimResult:
    """Run ``policy`` over ``episodes`` test episodes side by side.

    ``seeds`` overrides the episode seeds (default: :func:`episode_seeds` of ``seed``). With
    ``record=True`` the result carries every per-slot array (memory ≈ 90·E·S bytes).
    """
    cfg = config or ScenarioConfig()
    seeds = list(seeds) if seeds is not None else episode_seeds(seed, episodes)
    n, steps = len(seeds), cfg.episode_slots
    k = link_constants(cfg)
    gain = draw_gains(cfg, seeds)
    gain_t = np.ascontiguousarray(gain.T)  # (S + 1, E): slot t is one contiguous row
    run = np.zeros(n, dtype=np.int64)
    outage = np.zeros((steps, n), dtype=bool)
    runs = np.zeros((steps, n), dtype=np.int64)
    energy = np.zeros((steps, n))
    reward = np.zeros((steps, n))
    rec: dict[str, list[np.ndarray]] = {}
    g0 = gain_t[0]
    prev = np.broadcast_to(PILOT_ACTION, (n, 2))
    obs, window = observe_history(k, k.zeta_max * g0, g0, prev, run, None)
    policy.reset(n)
    oracle = bool(getattr(policy, "oracle", False))
    w1, price = cfg.w1, cfg.outage_price  # the test reward prices outages at the start λ
    for t in range(1, steps + 1):
        g = gain_t[t]
        a = np.asarray(policy.act(obs, g if oracle else None), dtype=float)
        s = link_step(k, a, g, run, w1, price)
        run = s.run
        outage[t - 1], runs[t - 1], energy[t - 1], reward[t - 1] = (
            s.outage, s.run, s.energy, s.reward,
        )
        if record:
            for name, val in (("action", a), ("obs", obs), ("zeta", s.zeta),
                              ("blocklength", s.m), ("sinr", s.sinr), ("eps", s.eps)):
                rec.setdefault(name, []).append(val)
        obs, window = observe_history(k, s.sinr, g, a, run, window, t)
    res = summarize(cfg, outage.T, runs.T, energy.T, reward.T, seeds)
    res.summary["seed"] = seed
    if not record:
        return res
    st = {name: np.stack(v, axis=1) for name, v in rec.items()}
    slots = SlotArrays(
        action=st["action"], zeta=st["zeta"], blocklength=st["blocklength"], sinr=st["sinr"],
        gain=gain[:, 1:], eps=st["eps"], outage=outage.T, run=runs.T, energy=energy.T,
        reward=reward.T, obs=st["obs"],
    )
    return SimResult(res.summary, res.episodes, res.bursts, slots)

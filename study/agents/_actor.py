"""Actor-only weights of a trained SB3 or SBX model: what a deterministic replay needs.

A full ``model.zip`` holds critics, target networks and optimizer state (about 250 KB for
torch, 1.1 MB for SBX) and, for SBX, a pickled policy: loading it runs code. A deterministic
replay needs only the actor. Its weights are saved alone, in the framework it runs in:

- torch (SB3, sb3-contrib): the ``state_dict`` of each module a deterministic action goes
  through (:data:`TORCH_MODULES`), with ``torch.save``; read back with ``weights_only=True``,
  so no code runs. The Gaussian's ``log_std`` of A2C/PPO is left out: a deterministic action
  is the Gaussian's mean.
- flax (SBX): the actor's parameters, ``flax.serialization.to_bytes`` (msgpack, arrays only).

They are loaded into the same network class, built from the stored hyperparameters by
``build_model`` (the builder that trained it), and the result acts through the same batched
path (``SB3Policy``) as the model itself: a replay from the actor file equals one from
``model.zip`` bit for bit (tested for every learner). No observation normaliser is used here
(the environment scales its own observation); a recurrent actor's LSTM state shape is stored
and checked.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

from linkadapt.study.core import LinkadaptError

#: The actor file of each backend, beside ``model.zip``.
ACTOR_FILES: dict[str, str] = {"sb3": "actor.pt", "sbx": "actor.msgpack"}
#: Version of the actor files' layout (refused when unknown).
ACTOR_FORMAT = 1
#: The modules of a torch policy that a deterministic action goes through, per learner.
TORCH_MODULES: dict[str, tuple[str, ...]] = {
    "sac": ("actor",), "td3": ("actor",), "ddpg": ("actor",),
    "a2c": ("pi_features_extractor", "mlp_extractor.policy_net", "action_net"),
    "ppo": ("pi_features_extractor", "mlp_extractor.policy_net", "action_net"),
    "ppo-lstm": ("lstm_actor", "pi_features_extractor", "mlp_extractor.policy_net",
                 "action_net"),
}
_OFF_POLICY = ("sac", "td3", "ddpg")


def actor_file_name(hp: dict[str, Any]) -> str:
    """The actor file's name for a learner with hyperparameters ``hp`` (its backend's)."""
    return ACTOR_FILES[str(hp.get("backend", "sb3"))]


def _shapes(policy: Any) -> dict[str, Any]:
    lstm = getattr(policy, "lstm_hidden_state_shape", None)
    return {"obs_shape": list(policy.observation_space.shape),
            "action_shape": list(policy.action_space.shape),
            "lstm_state_shape": list(lstm) if lstm is not None else None}


def actor_bytes(algo: str, model: Any, source_sha256: str = "") -> bytes:
    """The actor file of a trained ``model`` of learner ``algo`` (SB3 or SBX), as bytes.

    ``source_sha256``: the SHA-256 of the ``model.zip`` it was taken from (recorded in it)."""
    policy = model.policy
    meta = {"format": ACTOR_FORMAT, "algo": algo, "source_sha256": source_sha256,
            **_shapes(policy)}
    if getattr(policy, "actor_state", None) is not None:  # SBX: flax parameters
        from flax import serialization

        meta["backend"] = "sbx"
        return serialization.to_bytes({"meta": json.dumps(meta, sort_keys=True),
                                       "params": policy.actor_state.params})
    import torch

    meta["backend"] = "sb3"
    modules = {name: {k: v.detach().clone().contiguous()
                      for k, v in policy.get_submodule(name).state_dict().items()}
               for name in TORCH_MODULES[algo]}
    buf = io.BytesIO()
    torch.save({"meta": meta, "modules": modules}, buf)
    return buf.getvalue()


def actor_shell(algo: str, hp: dict[str, Any], scenario: Any,
                condition: tuple[float, float, str] | None = None) -> Any:
    """An untrained model of ``algo`` with the stored hyperparameters ``hp``, on the
    scenario's spaces (``condition=(low, high, scale)``: an ω1-conditioned agent's, one input
    more). Its replay buffer is one transition long: it never trains."""
    from linkadapt.envs import InXLinkEnv, OmegaConditioned

    from ._sb3 import build_model

    env: Any = InXLinkEnv(scenario)
    if condition is not None:
        env = OmegaConditioned(env, *condition)
    hp = dict(hp)
    if algo in _OFF_POLICY:
        hp["buffer_size"] = 1
    return build_model(algo, env, hp, seed=0, total_steps=8)


def _check_meta(meta: dict[str, Any], algo: str, backend: str, model: Any, path: Path) -> None:
    if meta.get("format") != ACTOR_FORMAT:
        raise LinkadaptError(f"{path}: actor file format {meta.get('format')!r}, this "
                             f"linkadapt reads {ACTOR_FORMAT}")
    want = {"algo": algo, "backend": backend, **_shapes(model.policy)}
    got = {k: meta.get(k) for k in want}
    if got != want:
        raise LinkadaptError(f"{path} holds the actor of {got}, not of the stored learner "
                             f"{want}")


def _load_torch(data: bytes, algo: str, model: Any, path: Path) -> None:
    import torch

    d = torch.load(io.BytesIO(data), weights_only=True)
    _check_meta(d["meta"], algo, "sb3", model, path)
    if set(d["modules"]) != set(TORCH_MODULES[algo]):
        raise LinkadaptError(f"{path} holds modules {sorted(d['modules'])}, not "
                             f"{list(TORCH_MODULES[algo])}")
    for name, state in d["modules"].items():
        model.policy.get_submodule(name).load_state_dict(state, strict=True)


def _load_flax(data: bytes, algo: str, model: Any, path: Path) -> None:
    import jax
    import jax.numpy as jnp
    import numpy as np
    from flax import serialization

    d = serialization.msgpack_restore(data)
    _check_meta(json.loads(d["meta"]), algo, "sbx", model, path)
    state = model.policy.actor_state
    want, tree = jax.tree_util.tree_flatten(state.params)
    got, got_tree = jax.tree_util.tree_flatten(d["params"])
    if got_tree != tree or any(np.shape(a) != np.shape(b) or np.asarray(a).dtype != b.dtype
                               for a, b in zip(got, want, strict=True)):
        raise LinkadaptError(f"{path}: its parameters do not fit the stored learner's actor")
    params = jax.tree_util.tree_unflatten(tree, [jnp.asarray(a) for a in got])
    model.policy.actor_state = state.replace(params=params)


def load_actor(algo: str, hp: dict[str, Any], scenario: Any, data: bytes, path: Path,
               condition: tuple[float, float, str] | None = None) -> Any:
    """The model of ``algo`` rebuilt from ``hp`` with the actor weights ``data`` (the bytes
    of the actor file ``path``, already checked against their stored hash). Raises
    LinkadaptError (one line) on a file that does not fit."""
    backend = str(hp.get("backend", "sb3"))
    model = actor_shell(algo, hp, scenario, condition)
    try:
        (_load_flax if backend == "sbx" else _load_torch)(data, algo, model, path)
    except LinkadaptError:
        raise
    except Exception as e:  # any decoding failure of a damaged file
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise LinkadaptError(f"actor file {path} is corrupt or does not fit ({msg})") from None
    model.policy.set_training_mode(False)
    return model

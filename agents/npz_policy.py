"""A policy saved as plain arrays (``.npz``), flown with numpy alone: the JAX trainer's export.

::

    import agents
    policy = agents.load("ppo-jax")            # or agents.load("runs/ppo-jax/seed_3/policy.npz")
    actions, _ = policy.predict(observations)  # SB3's predict, batched, raw observations

The file holds the actor's layers (``actor/w<i>``, ``actor/b<i>``, ``log_std``), the running
observation statistics the network was trained on (``obs_mean``, ``obs_var``; absent without
normalisation) and a JSON record ``meta``: the activation, the action transform of
:mod:`agents.wrappers`, the frame stack, the clip and epsilon of the normalisation and the env.
The deterministic action is the Gaussian's mean, computed in float64 on the float32 network input
(as :mod:`agents.exact` flies the SB3 agents, so the figures are the same on every machine), then
clipped to [-1, 1], then the action transform. With ``frame_stack > 1`` the recurrent ``state`` is
the stack of the last observations (:func:`agents.inference.stack_frames`, SB3's VecFrameStack).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from agents.inference import check_transform, stack_frames, transforms

#: The ``meta["format"]`` this module reads and writes.
FORMAT = "softland-npz-policy/1"
ACTIVATIONS = {"tanh": np.tanh, "relu": lambda x: np.maximum(x, 0.0)}


class NumpyPolicy:
    """SB3's ``predict(observation, state=None, episode_start=None, deterministic=True)`` for an
    MLP Gaussian actor held as arrays: ``layers`` [(w, b), ...] (w of shape (in, out)), the last
    one giving the action mean."""

    def __init__(
        self,
        layers: list[tuple[np.ndarray, np.ndarray]],
        log_std: np.ndarray,
        meta: dict[str, Any],
        obs_mean: np.ndarray | None = None,
        obs_var: np.ndarray | None = None,
        seed: int | None = None,
    ) -> None:
        if meta.get("format") != FORMAT:
            raise ValueError(f"not a {FORMAT} policy (format {meta.get('format')!r})")
        self.layers = [(np.asarray(w, np.float64), np.asarray(b, np.float64)) for w, b in layers]
        self.log_std = np.asarray(log_std, np.float64)
        self.meta = dict(meta)
        self.activation = ACTIVATIONS[meta.get("activation", "tanh")]
        self.action_transform = check_transform(meta.get("action_transform"))
        self.frame_stack = int(meta.get("frame_stack", 1))
        self.clip_obs = float(meta.get("clip_obs", 10.0))
        self.obs_mean = None if obs_mean is None else np.asarray(obs_mean, np.float64)
        self.obs_std = (
            None
            if obs_var is None
            else np.sqrt(np.asarray(obs_var, np.float64) + float(meta.get("epsilon", 1e-8)))
        )
        self._rng = np.random.default_rng(seed)

    def normalize(self, net_input: np.ndarray) -> np.ndarray:
        """The network's input as in training: float32, normalised and clipped when trained so."""
        x = np.asarray(net_input, dtype=np.float32)
        if self.obs_mean is None:
            return x
        x = (x.astype(np.float64) - self.obs_mean) / self.obs_std
        return np.clip(x, -self.clip_obs, self.clip_obs).astype(np.float32)

    def mean_action(self, net_input: np.ndarray) -> np.ndarray:
        """The Gaussian's mean for a batch of (normalised) network inputs, in float64."""
        x = np.asarray(net_input, dtype=np.float32).astype(np.float64)
        for i, (w, b) in enumerate(self.layers):
            x = x @ w + b
            if i < len(self.layers) - 1:
                x = self.activation(x)
        return x

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        obs = obs.reshape(-1, obs.shape[-1])
        net_input = obs
        if self.frame_stack > 1:  # the recurrent state is the stack, as VecFrameStack builds it
            state = stack_frames(state, obs, episode_start, self.frame_stack)
            net_input = state
        mean = self.mean_action(self.normalize(net_input))
        if not deterministic:
            mean = mean + np.exp(self.log_std) * self._rng.standard_normal(mean.shape)
        actions = np.clip(mean, -1.0, 1.0).astype(np.float32)
        if self.action_transform is not None:
            actions = transforms()[self.action_transform](obs, actions)
        return (actions[0] if single else actions), state


def save_npz(
    path: str | os.PathLike,
    layers: list[tuple[np.ndarray, np.ndarray]],
    log_std: np.ndarray,
    meta: dict[str, Any],
    obs_mean: np.ndarray | None = None,
    obs_var: np.ndarray | None = None,
) -> Path:
    """Write a policy :func:`load_npz` reads back (``meta`` gains ``format``)."""
    path = Path(path)
    arrays: dict[str, np.ndarray] = {"log_std": np.asarray(log_std, np.float32)}
    for i, (w, b) in enumerate(layers):
        arrays[f"actor/w{i}"] = np.asarray(w, np.float32)
        arrays[f"actor/b{i}"] = np.asarray(b, np.float32)
    if obs_mean is not None:
        arrays["obs_mean"] = np.asarray(obs_mean, np.float64)
        arrays["obs_var"] = np.asarray(obs_var, np.float64)
    record = {**meta, "format": FORMAT, "n_layers": len(layers)}
    arrays["meta"] = np.array(json.dumps(record, sort_keys=True))
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:  # np.savez on a name would append ".npz"
        np.savez(f, **arrays)
    return path


def read_arrays(
    path: str | os.PathLike, prefix: str, what: str
) -> tuple[dict[str, np.ndarray], dict[str, Any], list[tuple[np.ndarray, np.ndarray]]]:
    """The arrays of a saved network, its JSON record ``meta`` and its layers
    ``<prefix>/w<i>``, ``<prefix>/b<i>`` (``ValueError`` naming ``what`` for a file that is not
    one)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} file {str(path)!r} does not exist")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
        meta = json.loads(str(data["meta"]))
        layers = [(data[f"{prefix}/w{i}"], data[f"{prefix}/b{i}"]) for i in range(meta["n_layers"])]
    except (OSError, KeyError, ValueError, json.JSONDecodeError) as exc:
        raise ValueError(f"{str(path)!r} is not a saved {what}: {exc}") from None
    return data, meta, layers


def load_npz(path: str | os.PathLike) -> NumpyPolicy:
    """The :class:`NumpyPolicy` saved at ``path`` (``ValueError`` for a file that is not one)."""
    data, meta, layers = read_arrays(path, "actor", "numpy policy")
    return NumpyPolicy(layers, data["log_std"], meta, data.get("obs_mean"), data.get("obs_var"))


__all__ = ["FORMAT", "NumpyPolicy", "load_npz", "read_arrays", "save_npz"]

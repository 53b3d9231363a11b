"""A hybrid for SoftLandingPlanar-v0: cascade-guidance flies the coast; at a decision altitude a
learned gate hands the rest of the flight to a learned agent where it predicts that the cascade
would fail and the agent would land.

::

    import agents.handover
    policy = agents.handover.load("handover-planar")      # the shipped gate (agents/hybrids/)
    actions, state = policy.predict(observations)          # SB3's predict, batched

Why: the classical laws burn frugally and fail the large diverts; the learned agents land the
large diverts and burn about 4 % more fuel everywhere (docs/baselines.md). By the decision
altitude (``decision_altitude``, 700 m by default: after the coast has shown the drift and the
wind, before either law lights) the stage's state says which kind of flight this is. The gate
is an MLP of :data:`GATE_FEATURES` (the observation and the cascade's own estimates of the wind
and the drag there) with two outputs, the probabilities that the cascade and that the agent land
from there; it hands over where the second exceeds the first by more than ``threshold``, once
per episode, for the rest of it. Both policies fly every cycle (the agent keeps its frame
stack); each row takes the one it was given.

It is a hybrid, not one learned network: the cascade is a classical law, the agent was trained
by RL (``ppo-jax``), and the gate was fitted by :mod:`agents.fit_handover` to the outcomes of
both on training scenarios of their own (never the validation or test sets), its threshold chosen
on the validation sets. The gate's file is a ``.npz`` (format :data:`FORMAT`): the layers, the
input standardisation and a JSON record naming the learned agent by name and checksum, so that a
gate is never flown with an agent it was not fitted for.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from baselines.cascade import M_KAPPA, M_LIT, M_WIND, CascadeGuidancePolicy
from softland_env.planar.params import PlanarParams

#: The ``meta["format"]`` of a gate's file.
FORMAT = "softland-handover/1"
#: Where the shipped hybrids live (``<stem>.npz``, its ``.json`` card and ``.md`` card).
HYBRIDS_DIR = Path(__file__).resolve().parent / "hybrids"
#: The decision altitude's default [m]: below the coast's end, above both laws' ignitions.
DECISION_ALTITUDE = 700.0

#: The gate's inputs, in order: the env's 13 observations, the cascade's estimates, and the
#: drift measures the lateral loop works from (x [m], vx [m/s], the wind estimate w [m/s]).
GATE_FEATURES = (
    "obs_x",
    "obs_altitude",
    "obs_lateral_speed",
    "obs_speed",
    "obs_sin_tilt",
    "obs_cos_tilt",
    "obs_pitch_rate",
    "obs_throttle",
    "obs_gimbal",
    "obs_fuel_used",
    "obs_ignitions_left",
    "obs_stopping_decel",
    "obs_accelerometer",
    "wind_estimate",
    "drag_area_per_mass",
    "lit",
    "abs_x",
    "abs_vx",
    "sign_x_vx",
    "drift_5s",
    "drift_8s",
    "abs_airspeed_x",
    "sign_x_wind",
    "sign_vx_wind",
)


def gate_features(obs: np.ndarray, memory: np.ndarray, stage: PlanarParams) -> np.ndarray:
    """:data:`GATE_FEATURES` of each row, from its observation and the cascade's memory."""
    from baselines.cascade import decode_planar

    obs = np.asarray(obs, np.float64)
    m = decode_planar(obs.astype(np.float32), stage)
    x, vx, wind = m.x, m.lateral_speed, memory[:, M_WIND]
    derived = np.stack(
        [
            memory[:, M_WIND],
            memory[:, M_KAPPA],
            memory[:, M_LIT],
            np.abs(x),
            np.abs(vx),
            np.sign(x) * vx,
            np.abs(x + 5.0 * vx),
            np.abs(x + 8.0 * vx),
            np.abs(vx - wind),
            np.sign(x) * wind,
            np.sign(vx) * wind,
        ],
        axis=1,
    )
    return np.nan_to_num(np.concatenate([obs, derived], axis=1))


class HandoverGate:
    """The gate: an MLP (tanh) on standardised :data:`GATE_FEATURES` with two logits, the
    cascade's and the agent's chance of landing from the decision altitude, in float64."""

    def __init__(
        self,
        layers: list[tuple[np.ndarray, np.ndarray]],
        feature_mean: np.ndarray,
        feature_std: np.ndarray,
        threshold: float,
    ) -> None:
        if not math.isfinite(threshold):
            raise ValueError(f"threshold must be a finite number, got {threshold!r}")
        self.layers = [(np.asarray(w, np.float64), np.asarray(b, np.float64)) for w, b in layers]
        if self.layers[0][0].shape[0] != len(GATE_FEATURES) or self.layers[-1][0].shape[1] != 2:
            raise ValueError(
                f"a gate maps {len(GATE_FEATURES)} features to 2 logits; got layers of shapes "
                f"{[w.shape for w, _ in self.layers]}"
            )
        self.feature_mean = np.asarray(feature_mean, np.float64)
        self.feature_std = np.asarray(feature_std, np.float64)
        self.threshold = float(threshold)

    def landing_chances(self, features: np.ndarray) -> np.ndarray:
        """(n, 2): the predicted chance that the cascade, and that the agent, lands each row."""
        z = (np.asarray(features, np.float64) - self.feature_mean) / self.feature_std
        for i, (w, b) in enumerate(self.layers):
            z = z @ w + b
            if i < len(self.layers) - 1:
                z = np.tanh(z)
        return 1.0 / (1.0 + np.exp(-z))

    def hands_over(self, features: np.ndarray) -> np.ndarray:
        p = self.landing_chances(features)
        return p[:, 1] - p[:, 0] > self.threshold


class Always:
    """A gate that always (``True``) or never hands over: the two branches the fit learns from."""

    def __init__(self, value: bool) -> None:
        self.value = bool(value)

    def hands_over(self, features: np.ndarray) -> np.ndarray:
        return np.full(len(features), self.value)


class HandoverPolicy:
    """cascade-guidance, handing over to ``learned`` where ``gate`` says so at the decision
    altitude (module docstring). SB3's ``predict``, batched; ``features`` keeps each row's gate
    input of its current episode (NaN until decided), ``handed`` whether it was handed over."""

    name = "handover"

    def __init__(
        self,
        learned: Any,
        gate: Any,
        stage: PlanarParams | None = None,
        decision_altitude: float = DECISION_ALTITUDE,
    ) -> None:
        if not (decision_altitude > 0 and math.isfinite(decision_altitude)):
            raise ValueError(
                f"decision_altitude must be a finite altitude > 0 m, got {decision_altitude!r}"
            )
        self.classical = CascadeGuidancePolicy(stage)
        self.learned, self.gate = learned, gate
        self.decision_altitude = float(decision_altitude)
        self.features: np.ndarray | None = None
        self.handed: np.ndarray | None = None

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation, np.float32)
        if obs.ndim == 1:  # one env's observation, as a gymnasium loop passes it
            start = None if episode_start is None else np.atleast_1d(episode_start)
            actions, state = self.predict(obs[None, :], state, start, deterministic)
            return actions[0], state
        n = len(obs)
        c_state, l_state, decided, handed = state if state is not None else (None,) * 4
        start = np.ones(n, bool) if episode_start is None else np.asarray(episode_start, bool)
        a_c, c_state = self.classical.predict(obs, state=c_state, episode_start=start)
        a_l, l_state = self.learned.predict(
            obs, state=l_state, episode_start=start, deterministic=True
        )
        if decided is None or self.features is None or len(self.features) != n:
            decided, handed = np.zeros(n, bool), np.zeros(n, bool)
            self.features = np.full((n, len(GATE_FEATURES)), np.nan)
        decided, handed = decided & ~start, handed & ~start
        self.features[start] = np.nan
        altitude = self.classical.measurements(obs).altitude
        now = ~decided & ((altitude < self.decision_altitude) | (c_state[:, M_LIT] > 0))
        if now.any():
            f = gate_features(obs[now], c_state[now], self.classical.stage)
            self.features[now] = f
            handed[now] = self.gate.hands_over(f)
            decided = decided | now
        self.handed = handed
        actions = np.where(handed[:, None], np.asarray(a_l, np.float64), a_c)
        return actions.astype(np.float32), (c_state, l_state, decided, handed)


def file_sha256(path: str | os.PathLike) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def save(path: str | os.PathLike, gate: HandoverGate, meta: dict[str, Any]) -> Path:
    """Write ``gate`` and its record (``meta``: the learned agent's name and checksum, the
    decision altitude, how it was fitted) to ``path``, for :func:`load`."""
    path = Path(path)
    arrays = {"feature_mean": gate.feature_mean, "feature_std": gate.feature_std}
    for i, (w, b) in enumerate(gate.layers):
        arrays[f"gate/w{i}"], arrays[f"gate/b{i}"] = w, b
    record = {
        **meta,
        "format": FORMAT,
        "n_layers": len(gate.layers),
        "threshold": gate.threshold,
        "features": list(GATE_FEATURES),
    }
    arrays["meta"] = np.array(json.dumps(record, sort_keys=True))
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        np.savez(f, **arrays)
    return path


def read(path: str | os.PathLike) -> tuple[HandoverGate, dict[str, Any]]:
    """The gate saved at ``path`` and its record (``ValueError`` for a file that is not one)."""
    from agents.npz_policy import read_arrays

    data, meta, layers = read_arrays(path, "gate", "handover gate")
    try:
        if meta.get("format") != FORMAT:
            raise ValueError(f"format {meta.get('format')!r}, not {FORMAT!r}")
        if meta.get("features") != list(GATE_FEATURES):
            raise ValueError("its features are not this version's GATE_FEATURES")
        gate = HandoverGate(layers, data["feature_mean"], data["feature_std"], meta["threshold"])
    except (KeyError, ValueError) as exc:
        raise ValueError(f"{str(path)!r} is not a saved handover gate: {exc}") from None
    return gate, meta


def available() -> list[str]:
    """The shipped hybrids' file stems (``agents/hybrids/<stem>.npz``)."""
    return sorted(p.stem for p in HYBRIDS_DIR.glob("*.npz"))


def card(stem: str) -> dict[str, Any]:
    """A shipped hybrid's machine-readable card ``agents/hybrids/<stem>.json``."""
    path = HYBRIDS_DIR / f"{stem}.json"
    if not path.is_file():
        raise ValueError(f"no card for hybrid {stem!r}; shipped hybrids: {available()}")
    return json.loads(path.read_text())


def load(
    name_or_path: str | os.PathLike,
    stage: PlanarParams | None = None,
    learned: Any = None,
) -> HandoverPolicy:
    """The :class:`HandoverPolicy` of a shipped hybrid (by stem) or of a gate file, flying the
    learned agent its record names (``learned``: that agent, already loaded). ``ValueError``
    where the agent's file is not the one the gate was fitted for."""
    import agents
    from agents.policy import pretrained_file

    text = os.fspath(name_or_path)
    path = Path(text) if text.endswith(".npz") or os.sep in text else HYBRIDS_DIR / f"{text}.npz"
    if not path.is_file() and not text.endswith(".npz"):
        raise ValueError(f"unknown hybrid {text!r}: shipped hybrids are {available()}")
    gate, meta = read(path)
    if learned is None:
        stem = meta["learned"]
        shipped = stem in agents.available()
        if not shipped or file_sha256(pretrained_file(stem)) != meta["learned_sha256"]:
            raise ValueError(
                f"the gate {str(path)!r} was fitted for {stem!r} with sha256 "
                f"{meta['learned_sha256'][:12]}..., which is not the shipped file: refit it "
                "(python -m agents.fit_handover)"
            )
        learned = agents.load(stem)
    return HandoverPolicy(learned, gate, stage, meta["decision_altitude"])


__all__ = [
    "DECISION_ALTITUDE",
    "FORMAT",
    "GATE_FEATURES",
    "HYBRIDS_DIR",
    "Always",
    "HandoverGate",
    "HandoverPolicy",
    "available",
    "card",
    "gate_features",
    "load",
    "read",
    "save",
]

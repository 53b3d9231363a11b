"""PPO in JAX, PureJaxRL style: the env (:mod:`softland_env.jax`), the rollouts, the updates and
the periodic validation of every seed compiled as one program, ``jax.jit(jax.vmap(train))`` over
the seeds.

::

    softland train --backend jax --algo ppo --seeds 0-15 [--env SoftLanding-v0] [--total-steps N]

    from agents.jax_ppo import JaxPPOArgs, train_seeds
    out = train_seeds(JaxPPOArgs(), seeds=range(16))

What makes PPO learn this env from scratch is carried over from the SB3 recipe
(``agents/hyperparams/ppo.yml``) and can be switched off one by one (the ablation of the README):

- **the action transform** (:mod:`agents.wrappers`, ``lit_throttle``; ``started_throttle`` on
  Hard): once the engine is lit, the whole command range maps onto the throttle range, so
  Gaussian noise around a negative mean cannot shut the engine down for good mid-burn;
- **the engine off at the start** (``initial_action_bias`` -1 on the engine command's mean, SB3's
  ``agents.callbacks.InitialActionBias``): an untrained policy lights at a random moment of the
  fall instead of in the first cycle, so ignition altitudes are explored;
- **the env's potential-based shaping** (``shaping_weight``, the env's own term) and the recipe's
  training env (``fuel_penalty`` 0.01 per kg, ``bonus_speed_scale`` 6 m/s): a late or early
  ignition is told at once;
- **an entropy bonus** (``ent_coef`` 0.01; the SB3 recipe has 0): without it some seeds' noise
  collapses before they have found a late burn and they never light (3 of 16 at 4M steps);
- **3x the study's dispersion in training** (the SB3 recipe trains at 2x): the validation's x3
  scenarios are then inside the training distribution;
- running **observation normalisation** and **reward scaling** (SB3's VecNormalize), off by
  default as in the recipe (the observation is already of order one);
- on SoftLandingPlanar-v0, **the touchdown penalties ramped** (``penalty_ramp``, 0.25): the miss,
  lateral-speed, tilt and pitch-rate penalties grow from 0 to the env's over the first quarter of
  the run. At full weight from the start, a policy that lights at a random moment drifts 100 m
  and more before it lands and scores below one that never lights (-46 against -23 per episode
  for the initial policy at 3x dispersion), and 7 of 8 seeds had not lit by 2.4M steps;
- where asked (``success_bonus``, ``success_margin``; off by default, the planar ``ppo-jax`` of
  0.8.2 trained with 10 and 0.8), **a bonus at each touchdown that meets every success
  criterion**, those criteria tightened in training: the env's penalties are linear in each
  touchdown error, the success rate a step at each limit (docs/jax-ppo.md: x3 on validation
  63.6 -> 86.8 % IQM over 8 seeds).

All seeds' lanes are split over the process's devices (:func:`use_cpu_devices`: one CPU device
per core, so that a program of 16 seeds runs on both cores of a 2-core machine; on a GPU, its
one device). The network is an MLP written out in jax.numpy (two tanh layers of 64 for the actor
and for the critic, orthogonal initialisation as SB3 and PureJaxRL do, by Gram-Schmidt rather
than LAPACK, a state-independent log std); the
optimiser is optax's Adam with global-norm clipping. Episodes end at touchdown: the 60 s limit
is never reached by this stage (it cannot hover), so truncation is treated as an end.

Each seed is validated inside the program every ``eval_every`` updates on the VALIDATION
scenarios of the harness (:class:`softland_env.harness.ScenarioSet`, 200 at x1 and x3, as the SB3
pipeline's periodic evaluation), replayed on the JAX twin with ``reset_scenario`` and the
harness's noise and gusts of each episode; the best evaluation's parameters are kept (rank: worst
P(success) over x1, x3, then x1, then fuel; success is the family's: Vk <= 2 m/s on the vertical
envs, every touchdown criterion on the planar one). The
result is saved as a numpy policy (:mod:`agents.npz_policy`), which the harness flies with no JAX.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.dataclass_cli import arg

# -- 1. arguments -------------------------------------------------------------------------------


@dataclass
class JaxPPOArgs:
    """Every argument of a JAX PPO run (``softland train --backend jax --help`` lists them)."""

    env: str = arg(
        "SoftLanding-v0", "env id (SoftLanding-v0, SoftLandingHard-v0 or SoftLandingPlanar-v0)"
    )
    total_steps: int = arg(4_000_000, "env steps per seed")
    n_envs: int = arg(64, "envs per seed")
    n_steps: int = arg(128, "steps per env per rollout (batch: n_envs * n_steps)")
    n_epochs: int = arg(10, "passes over each batch (the SB3 recipe's 10)")
    minibatch_size: int = arg(256, "samples per gradient step")
    learning_rate: float = arg(3e-4, "Adam's step, decayed linearly to 0")
    gamma: float = arg(0.999, "discount")
    gae_lambda: float = arg(0.95, "GAE's lambda")
    clip_range: float = arg(0.2, "PPO's ratio clip")
    ent_coef: float = arg(0.01, "entropy bonus (keeps a seed from ceasing to light)")
    vf_coef: float = arg(0.5, "weight of the value loss")
    max_grad_norm: float = arg(0.5, "global-norm gradient clip")
    hidden: int = arg(64, "units per hidden layer (two layers, actor and critic apart)")
    log_std_init: float = arg(-1.0, "initial log std of the Gaussian")
    initial_action_bias: float = arg(
        -1.0, "initial mean of the engine command (negative: engine off, lit at random)"
    )
    action_transform: str | None = arg(
        "auto",
        "action transform of agents.wrappers: auto (the env's: lit_throttle on v0, "
        "started_throttle on Hard), none, stay_lit, lit_throttle, started_throttle",
    )
    frame_stack: int = arg(0, "observations side by side (0: auto, 1 on v0 and 8 on Hard)")
    normalize_obs: bool = arg(False, "running observation normalisation (VecNormalize's)")
    normalize_reward: bool = arg(False, "reward scaling by the running return's std")
    dispersion_scale: float = arg(3.0, "training env: factor on the study's dispersion")
    fuel_penalty: float = arg(0.01, "training env: reward per kg of fuel")
    bonus_speed_scale: float = arg(6.0, "training env: decay [m/s] of the landing bonus")
    shaping_weight: float = arg(0.1, "training env: weight of the potential-based shaping")
    success_bonus: float = arg(
        0.0,
        "training reward added at a touchdown that meets every success criterion (the twin's "
        "info['is_success']: on the planar env Vk, lateral speed, pad, tilt and pitch rate at "
        "once); 0: the env's reward alone",
    )
    success_margin: float = arg(
        1.0,
        "training env: the success bonus's criteria are the env's limits times this (0.8: Vk "
        "<= 1.6 m/s, lateral speed <= 0.8 m/s, miss <= 8 m, tilt and pitch rate <= 4); the "
        "validation keeps the env's own",
    )
    penalty_ramp: float = arg(
        0.25,
        "training env, planar only: share of the run over which the touchdown penalties (miss, "
        "lateral speed, tilt, pitch rate) grow linearly from 0 to the env's (0: full from the "
        "start)",
    )
    final_fuel_penalty: float = arg(
        -1.0,
        "training env: the fuel penalty grows linearly from --fuel-penalty to this between "
        "--fuel-ramp-start and --fuel-ramp-end (shares of the run), then holds (< 0: no ramp)",
    )
    fuel_ramp_start: float = arg(0.4, "training env: share of the run where the fuel ramp starts")
    fuel_ramp_end: float = arg(0.8, "training env: share of the run where the fuel ramp ends")
    drift_fuel_penalty: float = arg(
        0.0,
        "training env, planar only: an extra price per kg of the fuel an episode burns beyond "
        "--drift-fuel-floor, on the episodes whose first observation predicts a small drift "
        "|x + vx 12 s| (softland_env.planar.observation.predicted_drift): all of it at 0 m, none "
        "from --drift-scale on, linear between; grown from 0 over --fuel-ramp-start to "
        "--fuel-ramp-end of the run (0: none)",
    )
    drift_scale: float = arg(25.0, "training env: the drift [m] where the extra price ends")
    drift_altitude: float = arg(
        0.0,
        "training env: read the drift of --drift-fuel-penalty on the last observation above this "
        "altitude [m] (the handover's decision, agents.handover) instead of the first (0)",
    )
    drift_horizon: float = arg(12.0, "training env: the T [s] of the drift |x + vx T|")
    drift_fuel_floor: float = arg(
        1400.0,
        "training env: the fuel [kg] an episode burns free of the extra price (below any "
        "landing's: a stage that never lights saves nothing by it)",
    )
    eval_every: int = arg(12, "updates between validation evaluations")
    snapshots: bool = arg(
        False,
        "also save each seed's latest policy at every progress line, as "
        "seed_<s>/snapshots/<steps>.npz (a selection other than the program's, after the run)",
    )
    eval_episodes: int = arg(200, "validation scenarios per scale of each evaluation")
    float32_env: bool = arg(False, "train on the twin in float32 (parity is float64)")
    cpu_devices: int = arg(
        0,
        "CPU devices the seeds of one program are split over (0: one per core; 1: one device). "
        "Read by the CLI before JAX starts; ignored on a GPU",
    )
    output_dir: str = arg("runs/ppo-jax", "where seed_<s>/policy.npz and the report go")

    def __post_init__(self) -> None:
        if self.action_transform in ("none", "None", ""):
            self.action_transform = None
        if self.action_transform == "auto":
            self.action_transform = "started_throttle" if "Hard" in self.env else "lit_throttle"
        known = (None, "stay_lit", "lit_throttle", "started_throttle")
        if self.action_transform not in known:
            raise ValueError(f"--action-transform must be one of {known}")
        if self.frame_stack == 0:
            self.frame_stack = 8 if "Hard" in self.env else 1
        if self.batch_size % self.minibatch_size:
            raise ValueError("n_envs * n_steps must be a multiple of --minibatch-size")
        if self.total_steps < self.batch_size:
            raise ValueError(f"--total-steps must be at least one batch ({self.batch_size})")
        if not math.isfinite(self.success_bonus) or self.success_bonus < 0:
            raise ValueError("--success-bonus must be a finite number >= 0")
        if not 0.0 < self.success_margin <= 1.0:
            raise ValueError("--success-margin must be within (0, 1]")
        if not 0.0 <= self.penalty_ramp <= 1.0:
            raise ValueError("--penalty-ramp must be within [0, 1]")
        if not 0.0 <= self.fuel_ramp_start < self.fuel_ramp_end <= 1.0:
            raise ValueError("--fuel-ramp-start and --fuel-ramp-end must be 0 <= start < end <= 1")
        if not math.isfinite(self.final_fuel_penalty):
            raise ValueError("--final-fuel-penalty must be a finite number (< 0: no ramp)")
        if not (math.isfinite(self.drift_fuel_penalty) and self.drift_fuel_penalty >= 0):
            raise ValueError("--drift-fuel-penalty must be a finite number >= 0")
        if not (math.isfinite(self.drift_fuel_floor) and self.drift_fuel_floor >= 0):
            raise ValueError("--drift-fuel-floor must be a finite number of kg >= 0")
        if not self.drift_scale > 0:
            raise ValueError("--drift-scale must be > 0 m")
        if not (math.isfinite(self.drift_altitude) and self.drift_altitude >= 0):
            raise ValueError("--drift-altitude must be a finite altitude >= 0 m")
        if not (math.isfinite(self.drift_horizon) and self.drift_horizon >= 0):
            raise ValueError("--drift-horizon must be a finite time >= 0 s")
        if self.drift_fuel_penalty > 0 and "Planar" not in self.env:
            raise ValueError("--drift-fuel-penalty needs a planar env (the drift is lateral)")
        if self.cpu_devices < 0:
            raise ValueError("--cpu-devices must be 0 (one per core) or a positive count")

    @property
    def batch_size(self) -> int:
        return self.n_envs * self.n_steps

    @property
    def n_updates(self) -> int:
        """Updates per seed, a whole number of evaluation periods."""
        periods = max(1, self.total_steps // (self.batch_size * self.eval_every))
        return periods * self.eval_every

    def env_settings(self) -> dict[str, float]:
        """The training env's settings over the env's defaults."""
        return {
            "dispersion_scale": self.dispersion_scale,
            "fuel_penalty": self.fuel_penalty,
            "bonus_speed_scale": self.bonus_speed_scale,
            "shaping_weight": self.shaping_weight,
        }


# -- 2. the env, its settings and its validation scenarios --------------------------------------


def _jax():
    import jax

    return jax


def use_cpu_devices(n: int = 0) -> int:
    """Ask XLA for ``n`` CPU devices (0: one per core) so that one program's seeds run on every
    core, split along the seed axis (XLA runs the devices' shares in parallel threads; a single
    CPU device keeps a vmapped program on about one core). It must be called before JAX is first
    imported: afterwards the device count is fixed and left as it is. Returns the CPU devices
    this process will have."""
    import os
    import sys

    n = n or os.cpu_count() or 1
    if "jax" in sys.modules:
        import jax

        return len(jax.devices("cpu"))
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={n}".strip()
    return n


#: Environment variable: "1" compiles the training program at XLA's lowest backend optimization
#: level. It builds about twice as fast and runs slower; for short runs (the test suite sets it).
QUICK_COMPILE_ENV = "SOFTLAND_JAX_QUICK_COMPILE"


def compiler_options() -> dict[str, Any] | None:
    """XLA's options for the training program's compile (see :data:`QUICK_COMPILE_ENV`)."""
    import os

    if os.environ.get(QUICK_COMPILE_ENV, "") == "1":
        return {"xla_backend_optimization_level": 0}
    return None


def _lane_sharding(n_lanes: int):
    """The seed (lane) axis split evenly over the default backend's devices, or None where one
    device (or a count that does not divide the lanes) leaves nothing to split."""
    jax = _jax()
    devices = jax.devices()
    n = len(devices)
    while n > 1 and n_lanes % n:
        n -= 1
    if n <= 1:
        return None
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    return NamedSharding(Mesh(np.asarray(devices[:n]), ("lane",)), PartitionSpec("lane"))


def make_env(env_id: str, settings: Mapping[str, Any] | None = None):
    """The JAX twin of ``env_id`` and its params with ``settings`` (EnvParams field names)."""
    _jax()
    from softland_env import jax as sjax

    return sjax.make(env_id, **dict(settings or {}))


def validation_scenarios(env_id: str, episodes: int, scales: Sequence[float] = (1.0, 3.0)):
    """The harness's VALIDATION scenarios at each scale (what :class:`agents.evaluation.
    ScenarioSets` scores on): ``{scale: (N, 7) array}``."""
    from softland_env.harness import scale_sets

    return {
        s: np.asarray(v.scenarios)
        for s, v in scale_sets(env_id, scales, episodes, "validation").items()
    }


# -- 3. the network: two MLPs in jax.numpy -------------------------------------------------------


def _orthogonal(key, shape, gain):
    """``jax.nn.initializers.orthogonal(gain)``'s matrix (the same normal draw, the Q of its QR
    with R's diagonal made positive), orthonormalised by Gram-Schmidt instead of LAPACK's QR.

    Why: a vmapped QR is one batched LAPACK call, which fans its batch out over XLA's CPU thread
    pool from inside a pool thread and waits; with every pool thread so waiting, the program
    deadlocks (seen as a 16-seed run idle at 0 % CPU in ``block_until_ready``, now and then)."""
    import jax
    import jax.numpy as jnp

    n_rows, n_cols = shape
    tall = n_rows >= n_cols
    a = jax.random.normal(key, shape if tall else (n_cols, n_rows), jnp.float32)

    def column(j, q):
        v = jax.lax.dynamic_index_in_dim(a, j, axis=1, keepdims=False)
        for _ in range(2):  # twice is enough (Giraud et al. 2005): orthogonal to rounding
            v = v - q @ (q.T @ v)  # q's columns from j on are still 0
        return jax.lax.dynamic_update_index_in_dim(q, v / jnp.linalg.norm(v), j, axis=1)

    q = jax.lax.fori_loop(0, a.shape[1], column, jnp.zeros_like(a))
    return gain * (q if tall else q.T)


def init_network(key, n_in: int, hidden: int, n_act: int, log_std: float, bias: float):
    """Actor and critic parameters: orthogonal weights (gain sqrt 2 for the hidden layers, 0.01
    for the action mean, 1 for the value), zero biases but the engine command's (``bias``)."""
    import jax
    import jax.numpy as jnp

    k = jax.random.split(key, 6)
    g = math.sqrt(2.0)

    def layer(key, n, m, gain):
        return {"w": _orthogonal(key, (n, m), gain), "b": jnp.zeros((m,), jnp.float32)}

    actor = [layer(k[0], n_in, hidden, g), layer(k[1], hidden, hidden, g)]
    out = layer(k[2], hidden, n_act, 0.01)
    out["b"] = out["b"].at[0].set(bias)
    critic = [
        layer(k[3], n_in, hidden, g),
        layer(k[4], hidden, hidden, g),
        layer(k[5], hidden, 1, 1.0),
    ]
    return {
        "actor": [*actor, out],
        "critic": critic,
        "log_std": jnp.full((n_act,), log_std, jnp.float32),
    }


def _mlp(layers, x):
    import jax.numpy as jnp

    for lay in layers[:-1]:
        x = jnp.tanh(x @ lay["w"] + lay["b"])
    return x @ layers[-1]["w"] + layers[-1]["b"]


def network(params, x):
    """(action mean, log std, value) of a batch of network inputs."""
    return _mlp(params["actor"], x), params["log_std"], _mlp(params["critic"], x)[..., 0]


def _log_prob(mean, log_std, a):
    import jax.numpy as jnp

    z = (a - mean) / jnp.exp(log_std)
    return jnp.sum(-0.5 * z * z - log_std - 0.5 * math.log(2.0 * math.pi), axis=-1)


# -- 4. what the SB3 pipeline's wrappers do, in jax.numpy -----------------------------------------

#: The planar env's touchdown penalties, which ``penalty_ramp`` grows from 0 in training.
TOUCHDOWN_PENALTIES = (
    "miss_penalty",
    "lateral_speed_penalty",
    "tilt_penalty",
    "pitch_rate_penalty",
)

#: Smallest positive command (agents.wrappers.MIN_LIT): the engine lit at minimum flow.
MIN_LIT = 1e-6


def transform_actions(name: str | None, obs, actions, slots: Mapping[str, int]):
    """:data:`agents.wrappers.TRANSFORMS`' ``name`` on a batch (the env's own observation)."""
    import jax.numpy as jnp

    if name is None:
        return actions
    a0 = actions[..., 0]
    if name == "started_throttle":
        on = (obs[..., slots["ignitions_left"]] < 1.0 - 1e-6) | (obs[..., slots["throttle"]] > 0)
    else:
        on = obs[..., slots["throttle"]] > 0
    if name == "stay_lit":
        lit = jnp.maximum(a0, MIN_LIT)
    else:
        lit = jnp.maximum(0.5 * (jnp.clip(a0, -1.0, 1.0) + 1.0), MIN_LIT)
    return actions.at[..., 0].set(jnp.where(on, lit, a0))


#: The transforms as codes, so that one program can fly several (the ablation's lanes).
TRANSFORM_CODES = {None: 0, "stay_lit": 1, "lit_throttle": 2, "started_throttle": 3}


def transform_by_code(code, obs, actions, slots: Mapping[str, int]):
    """:func:`transform_actions` of the transform whose :data:`TRANSFORM_CODES` entry is
    ``code`` (a traced integer: each lane of a vmapped program may fly its own)."""
    import jax.numpy as jnp

    options = [transform_actions(name, obs, actions, slots) for name in TRANSFORM_CODES]
    return jnp.select([code == c for c in TRANSFORM_CODES.values()], options, actions)


def _rms_init(n: int):
    import jax.numpy as jnp

    # SB3's RunningMeanStd: count starts at epsilon
    return {"mean": jnp.zeros((n,)), "var": jnp.ones((n,)), "count": jnp.asarray(1e-4)}


def _rms_update(rms, x):
    """SB3's RunningMeanStd.update (parallel variance) with a batch ``x`` (rows)."""
    import jax.numpy as jnp

    x = x.astype(jnp.float64).reshape(-1, rms["mean"].shape[0])
    b_mean, b_var, b_count = x.mean(0), x.var(0), x.shape[0]
    delta = b_mean - rms["mean"]
    total = rms["count"] + b_count
    mean = rms["mean"] + delta * b_count / total
    m2 = rms["var"] * rms["count"] + b_var * b_count + delta**2 * rms["count"] * b_count / total
    return {"mean": mean, "var": m2 / total, "count": total}


CLIP_OBS = 10.0
NORM_EPS = 1e-8


def _normalise(rms, x, on):
    """The network input: ``x`` normalised by the running statistics where ``on`` (a bool, or a
    traced one), else as it is."""
    import jax.numpy as jnp

    if on is False:
        return x.astype(jnp.float32)
    y = (x - rms["mean"]) / jnp.sqrt(rms["var"] + NORM_EPS)
    y = jnp.clip(y, -CLIP_OBS, CLIP_OBS).astype(jnp.float32)
    return y if on is True else jnp.where(on, y, x.astype(jnp.float32))


def _push_frame(stack, obs, done):
    """The next frame stack (oldest first), zeroed where an episode starts (VecFrameStack)."""
    import jax.numpy as jnp

    d = obs.shape[-1]
    stack = jnp.where(done[:, None], 0.0, stack)
    return jnp.concatenate([stack[:, d:], obs], axis=-1)


# -- 5. the validation inside the program ---------------------------------------------------------


def make_evaluate(
    env, params, eval_sets: Mapping[float, np.ndarray], cfg: JaxPPOArgs, slots, max_steps: int
):
    """A function (net params, obs stats, key) -> (P(success), P(Vk <= 2), mean fuel [kg], mean
    Vk [m/s]), each of shape (scales,), of the deterministic policy on the scenarios of each scale
    ((N, K) arrays), replayed on the twin in one loop (one copy of the env in the program).
    Episode ``i`` of each scale flies the harness's noise of episode ``i`` (the gusts, on the
    planar env), so the figures are the harness's. Success is the twin's ``info["is_success"]``:
    the family's own criterion (Vk <= 2 m/s on the vertical envs, every touchdown criterion on
    the planar one)."""
    jax = _jax()
    import jax.numpy as jnp

    from softland_env.jax._common import harness_noise_keys

    arrays = [np.asarray(a) for a in eval_sets.values()]
    sc = jnp.asarray(np.concatenate(arrays))
    # each set's episode i flies the harness's noise and gusts of episode i (planar: the gusts)
    noise = jnp.asarray(np.concatenate([harness_noise_keys(len(a)) for a in arrays]))
    which = np.concatenate([np.full(len(a), j) for j, a in enumerate(arrays)])
    onehot = jnp.asarray(np.eye(len(arrays))[which].T / np.array([len(a) for a in arrays])[:, None])
    n = sc.shape[0]
    k_stack = cfg.frame_stack

    def evaluate(net, rms, key, hp):
        keys = jax.random.split(key, n)
        obs, state = jax.vmap(env.reset_scenario, in_axes=(0, 0, None, 0))(keys, sc, params, noise)
        obs = obs.astype(jnp.float32)
        stack = _push_frame(
            jnp.zeros((n, obs.shape[-1] * k_stack), jnp.float32), obs, jnp.ones(n, bool)
        )

        def cond(c):
            return (c["t"] < max_steps) & ~jnp.all(c["done"])

        def body(c):
            x = _normalise(rms, c["stack"] if k_stack > 1 else c["obs"], hp["normalize_obs"])
            mean, _, _ = network(net, x)
            act = transform_by_code(hp["transform"], c["obs"], jnp.clip(mean, -1, 1), slots)
            k = jax.random.split(jax.random.fold_in(key, c["t"]), n)
            obs2, st2, _r, done, info = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                k, c["state"], act, params
            )
            obs2 = obs2.astype(jnp.float32)
            new = done & ~c["done"]
            landed = new & info["terminated"]  # landing_speed is -1 before a touchdown
            return {
                "t": c["t"] + 1,
                "obs": obs2,
                "state": st2,
                "stack": _push_frame(c["stack"], obs2, done),
                "done": c["done"] | done,
                "speed": jnp.where(landed, info["landing_speed"], c["speed"]),
                "fuel": jnp.where(new, info["fuel_used"], c["fuel"]),
                "success": c["success"] | (new & info["is_success"]),
            }

        c = {
            "t": jnp.asarray(0),
            "obs": obs,
            "state": state,
            "stack": stack,
            "done": jnp.zeros(n, bool),
            "speed": jnp.full(n, jnp.inf),
            "fuel": jnp.zeros(n),
            "success": jnp.zeros(n, bool),
        }
        c = jax.lax.while_loop(cond, body, c)
        speed = c["speed"]
        soft = (speed <= 2.0).astype(onehot.dtype)
        capped = jnp.where(jnp.isfinite(speed), speed, 200.0)  # not landed: counted as 200 m/s
        success = c["success"].astype(onehot.dtype)
        return onehot @ success, onehot @ soft, onehot @ c["fuel"], onehot @ capped

    return evaluate


# -- 6. the training program of one seed -----------------------------------------------------------


def _lane_params(cfg: JaxPPOArgs, env_params):
    """``lane_params(env_params, hp)``: the training env's params with a lane's shaping weight
    and dispersion (the sigmas of the training settings at dispersion 1, times the lane's
    factor; a factor of 0 is a lane without dispersion)."""
    _, unit = make_env(cfg.env, {**cfg.env_settings(), "dispersion_scale": 1.0})

    def lane_params(params, hp):
        sigma = type(unit.sigma)(s * hp["dispersion_scale"] for s in unit.sigma)
        return dataclasses.replace(params, shaping_weight=hp["shaping_weight"], sigma=sigma)

    return lane_params


def training_reward(reward, is_success, success_bonus: float):
    """The reward PPO learns from (float32): the env's, plus ``success_bonus`` at each touchdown
    that meets every success criterion. The env's touchdown penalties are linear in each error;
    the success rate is a step at each criterion's limit, which the bonus rewards as such."""
    import jax.numpy as jnp

    return (reward + success_bonus * is_success.astype(reward.dtype)).astype(jnp.float32)


#: The twins' success criteria (the limits ``info["is_success"]`` reads) that
#: ``success_margin`` tightens in training: Vk [m/s] and, on the planar twin, lateral speed
#: [m/s], miss [m], tilt [deg] and pitch rate [deg/s].
SUCCESS_CRITERIA = (
    "soft_landing_speed",
    "max_lateral_speed",
    "pad_radius",
    "max_tilt",
    "max_pitch_rate",
)


def tighten_criteria(params, margin: float):
    """``params`` with each of :data:`SUCCESS_CRITERIA` the twin has times ``margin`` (the
    training env's: its ``is_success`` then pays the bonus with room to spare under the env's
    limits); ``params`` as they are at a margin of 1."""
    if margin == 1.0:
        return params
    fields = [f for f in SUCCESS_CRITERIA if hasattr(params, f)]
    return dataclasses.replace(params, **{f: getattr(params, f) * margin for f in fields})


def ramp_penalties(params, period, ramp_periods: float):
    """The training params of evaluation period ``period`` (from 0; traced or not): the
    touchdown penalties (:data:`TOUCHDOWN_PENALTIES`, where the env has them) times
    ``min(1, (period + 1) / ramp_periods)``; ``params`` as they are where ``ramp_periods`` <= 0
    or the env has none (the vertical envs)."""
    import jax.numpy as jnp

    penalties = [f for f in TOUCHDOWN_PENALTIES if hasattr(params, f)]
    if not penalties or ramp_periods <= 0:
        return params
    share = jnp.clip((period + 1) / ramp_periods, 0.0, 1.0)
    return dataclasses.replace(params, **{f: getattr(params, f) * share for f in penalties})


def ramp_fuel(params, period, n_periods: int, cfg: JaxPPOArgs):
    """The training params of evaluation period ``period`` with the fuel penalty of the ramp
    (``cfg.final_fuel_penalty``: from ``params.fuel_penalty`` at ``fuel_ramp_start`` of the
    ``n_periods`` to the final one at ``fuel_ramp_end``, held after); ``params`` as they are
    where the final penalty is < 0."""
    if cfg.final_fuel_penalty < 0:
        return params
    share = ramp_share(period, n_periods, cfg)
    first = params.fuel_penalty
    return dataclasses.replace(
        params, fuel_penalty=first + (cfg.final_fuel_penalty - first) * share
    )


def ramp_share(period, n_periods: int, cfg: JaxPPOArgs):
    """The share of the fuel ramp reached in evaluation period ``period`` (0 before
    ``fuel_ramp_start``, 1 from ``fuel_ramp_end`` on)."""
    import jax.numpy as jnp

    start, end = cfg.fuel_ramp_start * n_periods, cfg.fuel_ramp_end * n_periods
    return jnp.clip((period + 1 - start) / max(end - start, 1e-9), 0.0, 1.0)


def drift_price(first_obs, share, cfg: JaxPPOArgs):
    """The extra price per kg of fuel of ``--drift-fuel-penalty`` for episodes that began with
    ``first_obs`` (rows), at ramp share ``share``."""
    import jax.numpy as jnp

    from softland_env.planar.observation import predicted_drift

    drift = predicted_drift(first_obs, cfg.drift_horizon)
    small = jnp.clip(1.0 - drift / cfg.drift_scale, 0.0, 1.0)
    return (cfg.drift_fuel_penalty * share * small).astype(jnp.float32)


def drift_observation(read, obs, done, altitude_slot: int, altitude_scale: float, cfg):
    """The observation the drift price reads next (rows): a new episode's first; then, with
    ``--drift-altitude``, the latest one above that altitude (frozen once below it), else the
    episode's first kept."""
    import jax.numpy as jnp

    if cfg.drift_altitude > 0:
        above = obs[:, altitude_slot] * altitude_scale > cfg.drift_altitude
        read = jnp.where(above[:, None], obs, read)
    return jnp.where(done[:, None], obs, read)


def drift_fuel_charge(fuel, fuel_before, first_obs, share, cfg: JaxPPOArgs):
    """One step's charge of ``--drift-fuel-penalty`` per env: :func:`drift_price` times the fuel
    burned in the step beyond ``drift_fuel_floor`` (``fuel_before`` -> ``fuel``, the episode's
    so far [kg]); over an episode, the price times its fuel beyond the floor."""
    import jax.numpy as jnp

    floor = cfg.drift_fuel_floor
    burned = jnp.maximum(fuel - floor, 0.0) - jnp.maximum(fuel_before - floor, 0.0)
    return drift_price(first_obs, share, cfg) * burned


def make_train(cfg: JaxPPOArgs, env, env_params, eval_sets: Mapping[float, np.ndarray], slots):
    """``train(key, hp) -> outputs`` for one seed, pure: jit it, or vmap it over seeds first."""
    jax = _jax()
    import jax.numpy as jnp
    import optax

    n_obs = int(slots["n_obs"])
    n_act = int(slots["n_act"])
    altitude_scale = 1.0
    if cfg.drift_altitude > 0:  # the observation's altitude is h / initial_altitude
        from softland_env import env_params as env_settings

        altitude_scale = float(env_settings(cfg.env).initial_altitude)
    n_in = n_obs * cfg.frame_stack
    k_stack = cfg.frame_stack
    n_mb = cfg.batch_size // cfg.minibatch_size
    n_periods = cfg.n_updates // cfg.eval_every
    max_steps = (
        int(
            round(
                float(getattr(env_params, "max_time", 60.0))
                / float(getattr(env_params, "dt", 0.04))
            )
        )
        + 1
    )
    eval_params = slots.get("eval_params", env_params)
    evaluate = make_evaluate(env, eval_params, eval_sets, cfg, slots, max_steps)
    lo = list(eval_sets).index(min(eval_sets))
    v_reset = jax.vmap(env.reset, in_axes=(0, None))
    lane_params = _lane_params(cfg, env_params)
    v_step = jax.vmap(env.step, in_axes=(0, 0, 0, None))

    def ramped(params, i):
        params = ramp_penalties(params, i, cfg.penalty_ramp * n_periods)
        return ramp_fuel(params, i, n_periods, cfg)

    def lr_schedule(count):
        update = count // (cfg.n_epochs * n_mb)
        return cfg.learning_rate * (1.0 - update / cfg.n_updates)

    tx = optax.chain(
        optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(lr_schedule, eps=1e-5)
    )

    def loss_fn(net, batch, ent_coef):
        mean, log_std, value = network(net, batch["x"])
        logp = _log_prob(mean, log_std, batch["a"])
        ratio = jnp.exp(logp - batch["logp"])
        adv = batch["adv"]
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        pg = jnp.maximum(
            -adv * ratio, -adv * jnp.clip(ratio, 1 - cfg.clip_range, 1 + cfg.clip_range)
        ).mean()
        v_loss = jnp.mean((batch["ret"] - value) ** 2)  # SB3's: mse, times vf_coef
        entropy = jnp.sum(log_std + 0.5 * math.log(2 * math.pi * math.e))
        loss = pg + cfg.vf_coef * v_loss - ent_coef * entropy
        return loss, (pg, v_loss, entropy)

    def init(key, hp):
        """A seed's start: ``(runner, best)``. ``hp``: the settings an ablation varies per lane
        (:func:`lane_settings`)."""
        params = lane_params(env_params, hp)
        key, k_net, k_env = jax.random.split(key, 3)
        net = init_network(k_net, n_in, cfg.hidden, n_act, cfg.log_std_init, hp["bias"])
        opt = tx.init(net)
        obs, env_state = v_reset(jax.random.split(k_env, cfg.n_envs), params)
        obs = obs.astype(jnp.float32)
        stack = _push_frame(
            jnp.zeros((cfg.n_envs, n_in), jnp.float32), obs, jnp.ones(cfg.n_envs, bool)
        )
        runner = {
            "net": net,
            "opt": opt,
            "rms": _rms_init(n_in),
            "ret_rms": _rms_init(1),
            "ret": jnp.zeros(cfg.n_envs),
            "env_state": env_state,
            "obs": obs,
            "stack": stack,
            "key": key,
            "episodes": jnp.asarray(0),
            "landed_soft": jnp.asarray(0),
        }
        if cfg.drift_fuel_penalty > 0:  # what the drift price reads: carried only where it is on
            runner["first_obs"] = obs  # each env's episode's first observation
            runner["fuel_so_far"] = jnp.zeros(cfg.n_envs, jnp.float32)
        best = {
            "score": jnp.asarray(-jnp.inf),
            "net": runner["net"],
            "rms": runner["rms"],
            "period": jnp.asarray(-1),
        }
        return runner, best

    def advance(carry, hp, periods):
        """``carry`` = (runner, best) through the evaluation periods ``periods`` (their indices):
        ``eval_every`` updates, then a validation, each; returns the carry and the curve."""
        lane = lane_params(env_params, hp)

        def env_step(r, _, params, share):
            key, k_a, k_s = jax.random.split(r["key"], 3)
            raw = r["stack"] if k_stack > 1 else r["obs"]
            x = _normalise(r["rms"], raw, hp["normalize_obs"])
            mean, log_std, value = network(r["net"], x)
            a = mean + jnp.exp(log_std) * jax.random.normal(k_a, mean.shape, jnp.float32)
            logp = _log_prob(mean, log_std, a)
            env_a = transform_by_code(hp["transform"], r["obs"], jnp.clip(a, -1.0, 1.0), slots)
            obs, env_state, reward, done, info = v_step(
                jax.random.split(k_s, cfg.n_envs), r["env_state"], env_a, params
            )
            obs = obs.astype(jnp.float32)
            soft = info["is_success"]  # the family's success (Vk <= 2 m/s on the vertical envs)
            reward = training_reward(reward, soft, cfg.success_bonus)
            drift = {}
            if cfg.drift_fuel_penalty > 0:
                fuel = info["fuel_used"].astype(jnp.float32)  # the episode's so far (last at done)
                reward = reward - drift_fuel_charge(
                    fuel, r["fuel_so_far"], r["first_obs"], share, cfg
                )
                drift = {
                    "first_obs": drift_observation(
                        r["first_obs"], obs, done, slots["altitude"], altitude_scale, cfg
                    ),
                    "fuel_so_far": jnp.where(done, 0.0, fuel),
                }
            stack = _push_frame(r["stack"], obs, done)
            rms = _rms_update(r["rms"], stack if k_stack > 1 else obs)
            ret, ret_rms, train_r = r["ret"], r["ret_rms"], reward
            if cfg.normalize_reward:  # VecNormalize's: by the discounted return's std
                ret = ret * cfg.gamma + reward
                ret_rms = _rms_update(ret_rms, ret[:, None])
                train_r = jnp.clip(
                    reward / jnp.sqrt(ret_rms["var"][0] + NORM_EPS), -CLIP_OBS, CLIP_OBS
                ).astype(jnp.float32)
                ret = jnp.where(done, 0.0, ret)
            r = {
                **r,
                "key": key,
                "obs": obs,
                "stack": stack,
                "env_state": env_state,
                "rms": rms,
                "ret": ret,
                "ret_rms": ret_rms,
                "episodes": r["episodes"] + done.sum(),
                "landed_soft": r["landed_soft"] + soft.sum(),
                **drift,
            }
            tr = {"x": x, "a": a, "logp": logp, "value": value, "reward": train_r, "done": done}
            return r, tr

        def update(r, params, share):
            r, traj = jax.lax.scan(lambda c, x: env_step(c, x, params, share), r, None, cfg.n_steps)
            x_last = _normalise(
                r["rms"], r["stack"] if k_stack > 1 else r["obs"], hp["normalize_obs"]
            )
            _, _, last_value = network(r["net"], x_last)

            def gae(carry, t):
                adv, next_value = carry
                nonterminal = 1.0 - t["done"].astype(jnp.float32)
                delta = t["reward"] + cfg.gamma * next_value * nonterminal - t["value"]
                adv = delta + cfg.gamma * cfg.gae_lambda * nonterminal * adv
                return (adv, t["value"]), adv

            _, adv = jax.lax.scan(gae, (jnp.zeros_like(last_value), last_value), traj, reverse=True)
            batch = {
                "x": traj["x"],
                "a": traj["a"],
                "logp": traj["logp"],
                "adv": adv,
                "ret": adv + traj["value"],
            }
            batch = jax.tree.map(lambda v: v.reshape((cfg.batch_size, *v.shape[2:])), batch)

            def epoch(carry, _):
                net, opt, key = carry
                key, k_perm = jax.random.split(key)
                perm = jax.random.permutation(k_perm, cfg.batch_size)
                mbs = jax.tree.map(
                    lambda v: v[perm].reshape((n_mb, cfg.minibatch_size, *v.shape[1:])), batch
                )

                def step(carry, mb):
                    net, opt = carry
                    (_, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(
                        net, mb, hp["ent_coef"]
                    )
                    upd, opt = tx.update(grads, opt, net)
                    return (optax.apply_updates(net, upd), opt), aux

                (net, opt), aux = jax.lax.scan(step, (net, opt), mbs)
                return (net, opt, key), aux

            key, k_ep = jax.random.split(r["key"])
            (net, opt, _), aux = jax.lax.scan(epoch, (r["net"], r["opt"], k_ep), None, cfg.n_epochs)
            r = {**r, "net": net, "opt": opt, "key": key}
            return r, jax.tree.map(lambda v: v.mean(), aux)

        def period(carry, i):
            r, best = carry
            params = ramped(lane, i)
            share = ramp_share(i, n_periods, cfg)
            r, aux = jax.lax.scan(lambda c, _: update(c, params, share), r, None, cfg.eval_every)
            key, k_ev = jax.random.split(r["key"])
            r = {**r, "key": key}
            p_success, p_soft, fuel, speed = evaluate(r["net"], r["rms"], k_ev, hp)
            p_lo, fuel_lo = p_success[lo], fuel[lo]
            worst = jnp.min(p_success)
            # rank (softland_env.scoring.rank_key's): worst P(success) over the scales, then P at
            # x1, then less fuel; while nothing succeeds at x1, the lower mean landing speed
            # (a stage that never lights burns no fuel). Lexicographic: each P is a multiple of
            # 1/N, the last term within one such step.
            n_ev = cfg.eval_episodes
            tie = jnp.where(
                p_lo > 0,
                -jnp.minimum(fuel_lo / 1e4, 0.4),
                -0.5 - jnp.minimum(speed[lo], 300.0) / 1e3,
            )
            score = worst * (n_ev + 1) * n_ev + p_lo * n_ev + tie
            better = score > best["score"]
            best = jax.tree.map(
                lambda new, old: jnp.where(better, new, old),
                {"score": score, "net": r["net"], "rms": r["rms"], "period": i},
                best,
            )
            rec = {
                "steps": (i + 1) * cfg.eval_every * cfg.batch_size,
                "p_success": p_success,
                "p_soft_2": p_soft,
                "fuel_mean": fuel,
                "mean": speed,
                "train_soft_rate": r["landed_soft"] / jnp.maximum(r["episodes"], 1),
                "pg_loss": aux[0].mean(),
                "v_loss": aux[1].mean(),
                "entropy": aux[2].mean(),
            }
            r = {**r, "episodes": jnp.asarray(0), "landed_soft": jnp.asarray(0)}
            return (r, best), rec

        return jax.lax.scan(period, carry, periods)

    def train(key, hp):
        """One seed, the whole run: PureJaxRL's ``train``."""
        (runner, best), curve = advance(init(key, hp), hp, jnp.arange(n_periods))
        return {"final": {"net": runner["net"], "rms": runner["rms"]}, "best": best, "curve": curve}

    train.init, train.advance, train.n_periods = init, advance, n_periods
    return train


# -- 7. many seeds at once, and the export ---------------------------------------------------------


def env_slots(env_id: str) -> dict[str, Any]:
    """The family's observation slots the transforms read, and its sizes."""
    from softland_env import family_of_id

    fam = family_of_id(env_id)
    return {**fam.observation_slots, "n_obs": fam.n_obs, "n_act": fam.action_dim}


def build(cfg: JaxPPOArgs):
    """The compiled-to-be program of many seeds: ``(jit(vmap(train)), eval_scales)``; it takes
    ``(keys, hp)``, one row of each per seed (:func:`lane_settings`)."""
    env, params = make_env(cfg.env, cfg.env_settings())
    params = tighten_criteria(params, cfg.success_margin)
    _, eval_params = make_env(cfg.env)  # scored on the env's own settings, as the harness does
    sets = validation_scenarios(cfg.env, cfg.eval_episodes)
    slots = {**env_slots(cfg.env), "eval_params": eval_params}
    train = make_train(cfg, env, params, sets, slots)
    return train, tuple(sets)


def lane_settings(cfg: JaxPPOArgs, n: int, **per_lane: Sequence[Any]) -> dict[str, np.ndarray]:
    """The settings each of ``n`` lanes runs with: ``cfg``'s, or ``per_lane`` lists (keys
    ``transform`` (names), ``bias``, ``shaping_weight``, ``normalize_obs``, ``ent_coef``,
    ``dispersion_scale``) for an ablation."""
    base = {
        "transform": cfg.action_transform,
        "bias": cfg.initial_action_bias,
        "shaping_weight": cfg.shaping_weight,
        "normalize_obs": cfg.normalize_obs,
        "ent_coef": cfg.ent_coef,
        "dispersion_scale": cfg.dispersion_scale,
    }
    out = {}
    for key, value in base.items():
        values = list(per_lane.get(key, [value] * n))
        if key == "transform":
            values = [TRANSFORM_CODES[v] for v in values]
        dtype = {
            "transform": np.int32,
            "normalize_obs": np.bool_,
            "bias": np.float32,
            "ent_coef": np.float32,
        }.get(key, np.float64)
        out[key] = np.asarray(values, dtype=dtype)
    if out["normalize_obs"].any() != cfg.normalize_obs:  # the export reads the cfg's flag
        raise ValueError("lanes with observation normalisation need cfg.normalize_obs")
    return out


def run(
    cfg: JaxPPOArgs,
    seeds: Sequence[int],
    hp: Mapping[str, Any] | None = None,
    chunk: int = 0,
    on_chunk: Any = None,
) -> dict[str, Any]:
    """Train ``seeds`` in one program (``hp``: per-lane settings, default ``cfg``'s); returns
    numpy outputs, the compile and run wall times. ``chunk`` > 0: the same program called on
    ``chunk`` evaluation periods at a time (``jit(vmap(advance))``, compiled once), so that
    ``on_chunk(periods_done, outputs_so_far, wall_s)`` can report and save between calls (and
    stop the run early by returning True).

    The program is traced, compiled and run in JAX's float64 mode (the twin's parity contract)
    unless ``cfg.float32_env``, set for this call only: the process's JAX setting is left as it
    was."""
    jax = _jax()
    with jax.enable_x64(not cfg.float32_env):
        return _run(cfg, seeds, hp, chunk, on_chunk)


def _run(cfg, seeds, hp, chunk, on_chunk) -> dict[str, Any]:
    jax = _jax()
    import jax.numpy as jnp

    train, scales = build(cfg)
    hp = dict(hp) if hp is not None else lane_settings(cfg, len(seeds))
    keys = jax.vmap(jax.random.PRNGKey)(np.asarray(seeds, dtype=np.uint32))
    sharding = _lane_sharding(len(seeds))
    split: dict[str, Any] = {}  # jit's shardings: every lane-first array split along its lanes
    if sharding is not None:
        keys, hp = jax.device_put((keys, hp), sharding)
        from jax.sharding import NamedSharding, PartitionSpec

        whole = NamedSharding(sharding.mesh, PartitionSpec())  # the period numbers, on all
        split = {"out_shardings": sharding}
    n_periods = train.n_periods
    if chunk <= 0 or chunk >= n_periods:
        program = jax.jit(jax.vmap(train), **split)
        t0 = time.perf_counter()
        compiled = program.lower(keys, hp).compile(compiler_options())
        t1 = time.perf_counter()
        out = jax.block_until_ready(compiled(keys, hp))
        t2 = time.perf_counter()
        return {
            "out": jax.tree.map(np.asarray, out),
            "compile_s": t1 - t0,
            "run_s": t2 - t1,
            "scales": scales,
        }
    while n_periods % chunk:
        chunk -= 1
    t0 = time.perf_counter()
    init = jax.jit(jax.vmap(train.init), **split).lower(keys, hp).compile(compiler_options())
    first = jnp.arange(chunk)
    if split:  # the carry goes back in as it came out
        split["in_shardings"] = (sharding, sharding, whole)
        first = jax.device_put(first, whole)
    advance = jax.jit(jax.vmap(train.advance, in_axes=(0, 0, None)), **split)
    advance = advance.lower(init(keys, hp), hp, first).compile(compiler_options())
    t1 = time.perf_counter()
    carry = init(keys, hp)
    curves = []
    for start in range(0, n_periods, chunk):
        periods = jnp.arange(start, start + chunk)
        carry, curve = advance(carry, hp, jax.device_put(periods, whole) if split else periods)
        curves.append(jax.tree.map(np.asarray, jax.block_until_ready(curve)))
        runner, best = carry
        out = {
            "final": {"net": runner["net"], "rms": runner["rms"]},
            "best": best,
            "curve": jax.tree.map(lambda *c: np.concatenate(c, axis=1), *curves),
        }
        out = jax.tree.map(np.asarray, out)
        if on_chunk is not None and on_chunk(start + chunk, out, time.perf_counter() - t1):
            break  # asked to stop: the outputs so far are the run's
    t2 = time.perf_counter()
    return {"out": out, "compile_s": t1 - t0, "run_s": t2 - t1, "scales": scales}


def seed_outputs(out: Mapping[str, Any], i: int) -> dict[str, Any]:
    """Seed ``i``'s slice of the vmapped outputs."""
    import jax

    return jax.tree.map(lambda v: v[i], dict(out))


def export(
    cfg: JaxPPOArgs,
    net: Mapping[str, Any],
    rms: Mapping[str, Any],
    path: str | Path,
    extra: Mapping[str, Any] | None = None,
) -> Path:
    """Save one seed's actor as a numpy policy (:mod:`agents.npz_policy`)."""
    from agents.npz_policy import save_npz

    layers = [(np.asarray(lay["w"]), np.asarray(lay["b"])) for lay in net["actor"]]
    meta = {
        "env": cfg.env,
        "algo": "ppo",
        "trainer": "agents.jax_ppo",
        "activation": "tanh",
        "action_transform": cfg.action_transform,
        "frame_stack": cfg.frame_stack,
        "clip_obs": CLIP_OBS,
        "epsilon": NORM_EPS,
        "normalize_obs": cfg.normalize_obs,
        **dict(extra or {}),
    }
    mean = np.asarray(rms["mean"]) if cfg.normalize_obs else None
    var = np.asarray(rms["var"]) if cfg.normalize_obs else None
    return save_npz(path, layers, np.asarray(net["log_std"]), meta, mean, var)


def first_solved(
    curve: Mapping[str, Any], scale_index: int = 0, threshold: float = 0.99
) -> int | None:
    """Env steps at the first evaluation with P(success) >= ``threshold`` (None: never); a curve
    saved before P(success) was recorded has P(Vk <= 2), the vertical envs' success."""
    p = np.asarray(curve.get("p_success", curve["p_soft_2"]))[:, scale_index]
    hit = np.nonzero(p >= threshold)[0]
    return int(np.asarray(curve["steps"])[hit[0]]) if hit.size else None


def throughput(cfg: JaxPPOArgs, n_seeds: int = 1, updates: int | None = None) -> dict[str, float]:
    """Env steps/s of the training loop of ``n_seeds`` seeds, updates and periodic validation
    included, compile excluded: a run of ``updates`` updates (default two evaluation periods)."""
    updates = updates or 2 * cfg.eval_every
    short = dataclasses.replace(cfg, total_steps=updates * cfg.batch_size)
    r = run(short, list(range(n_seeds)))
    steps = short.n_updates * short.batch_size * n_seeds
    return {
        "steps": steps,
        "wall_s": r["run_s"],
        "steps_per_s": steps / r["run_s"],
        "compile_s": r["compile_s"],
    }


def save_seeds(
    cfg: JaxPPOArgs, seeds: Sequence[int], out: Mapping[str, Any], scales, out_dir: Path
) -> list[dict[str, Any]]:
    """Each seed's best policy so far as ``<out_dir>/seed_<s>/policy.npz`` and its validation
    curve as ``curve.json``; returns the per-seed records."""
    records = []
    for i, seed in enumerate(seeds):
        o = seed_outputs(out, i)
        curve = {k: np.asarray(v).tolist() for k, v in o["curve"].items()}
        best_period = int(o["best"]["period"])
        steps = int(curve["steps"][-1])
        at = (best_period + 1) * cfg.eval_every * cfg.batch_size if best_period >= 0 else steps
        seed_dir = out_dir / f"seed_{seed}"
        policy = export(
            cfg,
            o["best"]["net"],
            o["best"]["rms"],
            seed_dir / "policy.npz",
            {"seed": seed, "selected_at_steps": at, "total_steps": steps},
        )
        (seed_dir / "curve.json").write_text(json.dumps({"scales": list(scales), **curve}))
        records.append(
            {
                "seed": seed,
                "model": str(policy),
                "timesteps": steps,
                "selected_at_steps": at,
                "steps_to_solve": first_solved(curve),
                "curve": curve,
            }
        )
    return records


def save_snapshots(
    cfg: JaxPPOArgs, seeds: Sequence[int], out: Mapping[str, Any], steps: int, out_dir: Path
) -> list[Path]:
    """Each seed's latest policy (not the program's pick) as
    ``<out_dir>/seed_<s>/snapshots/<steps>.npz``: the points a run passes through, e.g. along a
    fuel ramp, for a selection on the validation set after the run."""
    paths = []
    for i, seed in enumerate(seeds):
        final = seed_outputs(out, i)["final"]
        path = out_dir / f"seed_{seed}" / "snapshots" / f"{steps:09d}.npz"
        meta = {"seed": seed, "selected_at_steps": steps, "snapshot": True}
        paths.append(export(cfg, final["net"], final["rms"], path, meta))
    return paths


def train_seeds(
    cfg: JaxPPOArgs,
    seeds: Iterable[int],
    output_dir: str | Path | None = None,
    chunk: int = 0,
    log: Any = print,
) -> dict[str, Any]:
    """Train ``seeds`` in one program, save each seed's best policy as
    ``<output_dir>/seed_<s>/policy.npz`` with its validation curve (``curve.json``); returns the
    per-seed records (steps to solve in the program's validation) and the timings. ``chunk``:
    evaluation periods per call of the compiled program; between calls the policies so far are
    saved and a progress line logged, and a file ``<output_dir>/STOP`` ends the run there."""
    seeds = [int(s) for s in seeds]
    out_dir = Path(output_dir or cfg.output_dir)
    validation_scales = (1.0, 3.0)
    snapshot_steps: list[int] = []  # the steps of the snapshots saved so far

    def progress(done: int, out: Mapping[str, Any], wall: float) -> bool:
        p = np.asarray(out["curve"]["p_success"])[:, -1, 0]
        steps = int(np.asarray(out["curve"]["steps"])[0, -1])
        save_seeds(cfg, seeds, out, validation_scales, out_dir)
        if cfg.snapshots:
            save_snapshots(cfg, seeds, out, steps, out_dir)
            snapshot_steps.append(steps)
        log(
            f"[{wall:7.0f} s] {steps:,} steps per seed: P(success) x1 median "
            f"{100 * np.median(p):.1f} %, seeds >= 99 %: {int(np.sum(p >= 0.99))} of {len(seeds)}"
        )
        return (out_dir / "STOP").exists()

    r = run(cfg, seeds, chunk=chunk, on_chunk=progress if chunk else None)
    scales = r["scales"]
    records = save_seeds(cfg, seeds, r["out"], scales, out_dir)
    last = records[0]["timesteps"]
    if cfg.snapshots and last not in snapshot_steps:  # a run of one call has no progress line
        save_snapshots(cfg, seeds, r["out"], last, out_dir)
    return {
        "records": records,
        "compile_s": r["compile_s"],
        "run_s": r["run_s"],
        "scales": list(scales),
        "args": dataclasses.asdict(cfg),
    }


#: The ablation's variants: what the recipe carries over, taken out one at a time.
ABLATIONS: dict[str, dict[str, Any]] = {
    "recipe": {},
    "no action transform": {"transform": None},
    "stay_lit instead of lit_throttle": {"transform": "stay_lit"},
    "no engine-off start (bias 0)": {"bias": 0.0},
    "no shaping (weight 0)": {"shaping_weight": 0.0},
    "no entropy bonus (0)": {"ent_coef": 0.0},
    "2x dispersion instead of 3x": {"dispersion_scale": 2.0},
}


def ablate(
    cfg: JaxPPOArgs,
    seeds: Sequence[int],
    variants: Mapping[str, Mapping[str, Any]] | None = None,
) -> dict[str, Any]:
    """Every variant (default :data:`ABLATIONS`) on every seed, as lanes of one program: env
    steps to P(success) >= 99 % at x1 in the program's validation, and its best figures."""
    variants = dict(variants or ABLATIONS)
    lanes = [(name, seed) for name in variants for seed in seeds]
    base = lane_settings(cfg, 1)
    per_lane: dict[str, list[Any]] = {k: [] for k in base}
    for name, _seed in lanes:
        for key in per_lane:
            default = cfg.action_transform if key == "transform" else base[key][0]
            per_lane[key].append(variants[name].get(key, default))
    r = run(cfg, [s for _, s in lanes], lane_settings(cfg, len(lanes), **per_lane))
    out: dict[str, Any] = {"variants": {}, "compile_s": r["compile_s"], "run_s": r["run_s"]}
    for i, (name, seed) in enumerate(lanes):
        curve = seed_outputs(r["out"], i)["curve"]
        p = np.asarray(curve["p_success"])
        entry = out["variants"].setdefault(name, {"settings": dict(variants[name]), "seeds": []})
        entry["seeds"].append(
            {
                "seed": int(seed),
                "steps_to_solve": first_solved(curve),
                "best_p_success_x1": float(p[:, 0].max()),
                "final_mean_x1": float(np.asarray(curve["mean"])[-1, 0]),
                "final_train_soft_rate": float(np.asarray(curve["train_soft_rate"])[-1]),
            }
        )
    return out


__all__ = [
    "ABLATIONS",
    "ablate",
    "lane_settings",
    "save_seeds",
    "save_snapshots",
    "JaxPPOArgs",
    "build",
    "export",
    "first_solved",
    "init_network",
    "make_env",
    "make_train",
    "drift_fuel_charge",
    "drift_observation",
    "drift_price",
    "ramp_fuel",
    "ramp_share",
    "ramp_penalties",
    "network",
    "run",
    "throughput",
    "train_seeds",
    "transform_actions",
]

"""What the JAX twins share: the float type, the helpers of ``jnp.where`` branches, the
counter-based generator of the numba ``sensor_normal`` (32-bit integer arithmetic in ``uint32``,
the same integers bit for bit), the draws a reset makes from a JAX key, gymnax's box space,
and the gymnax ``Environment`` both twins subclass.

:mod:`softland_env.jax.vertical` and :mod:`softland_env.jax.planar` import them from here, as the
numba planar kernels import the vertical family's ``sensor_normal``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from softland_env.config import TRUNCATION_SIGMAS

Array = jax.Array


def _float_dtype() -> Any:
    """JAX's default float type now: float64 under ``jax_enable_x64``, else float32."""
    return jnp.result_type(float)


def _f(x: Any) -> Array:
    return jnp.asarray(x, dtype=_float_dtype())


def _static_zero(x: Any) -> bool:
    """Whether ``x`` is a Python number equal to 0: a lag known to be 0 when tracing (the v0
    path), whose branches are then left out instead of selected away."""
    return isinstance(x, (int, float)) and x == 0.0


def _safe(x: Any, ok: Any) -> Any:
    """``x`` where ``ok``, else 1: a denominator for a branch that ``jnp.where`` drops, so the
    dropped branch never makes a NaN or an infinity."""
    return jnp.where(ok, x, 1.0)


def noise_key_words(key: int) -> np.ndarray:
    """A numba noise key (an integer below 2**52) as the twin's two uint32 words (low, high)."""
    key = int(key)
    return np.array([key & 0xFFFFFFFF, key >> 32], dtype=np.uint32)


def harness_noise_keys(n: int, noise_seed: int = 0) -> np.ndarray:
    """The noise keys, as (n, 2) uint32 words, of the harness's episodes ``0..n-1``
    (:func:`softland_env.harness.evaluate`: episode ``i`` flies the noise of an env reset with
    ``seed=noise_seed + i``), so that the twin replays a scenario set with the harness's very
    sensor noise and gusts."""
    from softland_env.batch import seed_noise_key

    keys = [noise_key_words(seed_noise_key(noise_seed + i)) for i in range(int(n))]
    return np.stack(keys).reshape(-1, 2)


def _mix32(x: Any) -> Any:
    """Mirrors :func:`softland_env.transition._mix32` (Wellons' lowbias32) in uint32, whose
    wrap-around is the numba function's ``& 0xFFFFFFFF``."""
    x = jnp.asarray(x, jnp.uint32)
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def sensor_words(noise_key: Any, step: Any, channel: Any) -> tuple[Any, Any]:
    """The two hashed 32-bit words of :func:`softland_env.transition.sensor_normal` (uint32)."""
    low = jnp.asarray(noise_key[..., 0], jnp.uint32)
    high = jnp.asarray(noise_key[..., 1], jnp.uint32)
    counter = jnp.asarray(step, jnp.uint32) * jnp.uint32(8) + jnp.asarray(
        channel, jnp.uint32
    ) * jnp.uint32(2)
    a = _mix32(low ^ _mix32(high ^ _mix32(counter + jnp.uint32(0x9E3779B9))))
    b = _mix32(low ^ _mix32(high ^ _mix32(counter + jnp.uint32(0x9E3779BA))))
    return a, b


def sensor_normal(noise_key: Any, step: Any, channel: Any) -> Any:
    """Mirrors :func:`softland_env.transition.sensor_normal`: the standard normal of sensor
    ``channel`` in cycle ``step`` of the episode with ``noise_key`` (two uint32 words): the same
    hashed words, then Box-Muller in the float type."""
    a, b = sensor_words(noise_key, step, channel)
    dtype = _float_dtype()
    u1 = (a.astype(dtype) + 1.0) * 2.3283064365386963e-10  # (0, 1]
    u2 = b.astype(dtype) * 2.3283064365386963e-10  # [0, 1)
    return jnp.sqrt(-2.0 * jnp.log(u1)) * jnp.cos(2.0 * np.pi * u2)


def _key_words(key: Any) -> Array:
    """A JAX key's bits as two uint32 words (low, high): a typed key's data or a raw uint32 key,
    further words folded in by the hash. What a reset draws from through the counter-based
    hash, without running the key's own generator again."""
    if jnp.issubdtype(jnp.asarray(key).dtype, jax.dtypes.prng_key):
        key = jax.random.key_data(key)
    data = jnp.asarray(key).astype(jnp.uint32).reshape(-1)
    low, high = data[0], data[1 % data.shape[0]]
    for k in range(2, data.shape[0]):
        if k % 2:
            high = _mix32(high ^ data[k])
        else:
            low = _mix32(low ^ data[k])
    return jnp.stack([low, high])


#: The counter (in sensor_words' step units) of the noise-key draw, after the scenario's.
_NOISE_KEY_COUNTER = 4
#: erf at the truncation bounds: the truncated normal's inverse CDF maps (0, 1) into them.
_ERF_LOW = math.erf(-TRUNCATION_SIGMAS / math.sqrt(2.0))
_ERF_HIGH = math.erf(TRUNCATION_SIGMAS / math.sqrt(2.0))


def truncated_scenario(key: Any, sigmas: Any) -> Array:
    """A scenario drawn as :func:`softland_env.config.sample_scenarios` and the planar family's
    draw one, for the sigmas ``sigmas`` (one per scenario variable, in its order): independent
    normals truncated at +-4 sigma, times each variable's sigma (exactly 0 where sigma is 0).
    The same distribution, not numpy's stream: the truncated normal's inverse CDF of uniforms
    hashed from ``key``'s bits (2.4x faster on the CPU than ``jax.random.truncated_normal``,
    whose threefry draws dominated a vmapped reset, computed every step by the auto-reset)."""
    dtype = _float_dtype()
    sigma = jnp.asarray(sigmas, dtype)
    counters = jnp.arange(sigma.shape[0])
    bits, _ = sensor_words(_key_words(key), counters // 4, counters % 4)
    u = (bits.astype(dtype) + 0.5) * 2.3283064365386963e-10  # (0, 1)
    z = math.sqrt(2.0) * lax.erf_inv(_ERF_LOW + (_ERF_HIGH - _ERF_LOW) * u)
    z = jnp.clip(z, -TRUNCATION_SIGMAS, TRUNCATION_SIGMAS)  # float rounding at the bounds
    return jnp.where(sigma != 0.0, z * sigma, 0.0)


def scenario_row(scenario: Any, keys: Sequence[str], validate: Callable[[Any], Any]) -> Array:
    """A scenario as a row in ``keys`` order, from a dict (missing keys 0, unknown keys
    ``ValueError``; Python numbers checked by ``validate``, the family's ``validate_scenario``)
    or an array of that length: each family's ``scenario_array``."""
    if isinstance(scenario, Mapping):
        unknown = sorted(set(scenario) - set(keys))
        if unknown:
            raise ValueError(f"scenario: unknown key(s) {unknown}; known: {list(keys)}")
        if all(isinstance(x, (int, float)) for x in scenario.values()):
            scenario = validate(scenario)
        return jnp.stack([_f(scenario.get(k, 0.0)) for k in keys])
    row = jnp.asarray(scenario, _float_dtype())
    if row.shape != (len(keys),):
        raise ValueError(f"scenario must be ({len(keys)},) in {list(keys)} order")
    return row


def sample_noise_key(key: Any) -> Array:
    """An episode's noise key as :func:`softland_env.batch.draw_noise_key` draws one (uniform on
    [1, 2**52), as two uint32 words), from ``key``'s bits (independent of the scenario's draw)."""
    low, high = sensor_words(_key_words(key), _NOISE_KEY_COUNTER, 0)
    high = high >> 12  # 32 + 20 bits
    low = jnp.where((low == 0) & (high == 0), jnp.uint32(1), low)
    return jnp.stack([low, high])


@dataclasses.dataclass(frozen=True)
class Box:
    """A box space as gymnax's ``spaces.Box``: ``low``, ``high``, ``shape``, ``dtype``,
    ``sample(key)`` and ``contains(x)``."""

    low: Any
    high: Any
    shape: tuple[int, ...]
    dtype: Any = jnp.float32

    def sample(self, key: Any) -> Array:
        return jax.random.uniform(
            key, self.shape, minval=jnp.asarray(self.low), maxval=jnp.asarray(self.high)
        ).astype(self.dtype)

    def contains(self, x: Any) -> Any:
        x = jnp.asarray(x)
        return jnp.all((x >= jnp.asarray(self.low)) & (x <= jnp.asarray(self.high)))


class Environment:
    """gymnax's ``Environment`` for a family's twin: the jitted ``reset``/``step`` (with gymnax's
    auto-reset), ``reset_env``, ``step_env``, ``reset_scenario``, ``get_obs``, ``is_terminal`` and
    ``discount``, written once from what the subclass declares:

    - ``params_type``: its ``EnvParams`` (``from_settings(settings)``);
    - ``transition(state, params, action)`` -> ``(state, reward, terminated, truncated)``, the
      family's ``env_step``; ``observe(state, params)``; ``initial_state(scenario, noise_key,
      params)``; ``sample_scenario(key, params)``; ``scenario_array(scenario)``, as static
      methods;
    - ``action_of(action)``: the action in the shape ``transition`` takes;
    - ``episode_info(state, params, terminated)``: the step's episode record for ``info``.
    """

    params_type: Any
    transition: Any
    observe: Any
    initial_state: Any
    sample_scenario: Any
    scenario_array: Any

    def __init__(self, settings: Any, env_id: str):
        self.settings = settings
        self.env_id = env_id
        self._default_params = self.params_type.from_settings(settings)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.env_id!r})"

    @property
    def default_params(self) -> Any:
        return self._default_params

    @property
    def name(self) -> str:
        return self.env_id

    def action_of(self, action: Any) -> Any:
        raise NotImplementedError

    def episode_info(self, state: Any, params: Any, terminated: Any) -> dict[str, Any]:
        raise NotImplementedError

    # -- gymnax's functions ----------------------------------------------------------------------

    @functools.partial(jax.jit, static_argnums=(0,))
    def step(
        self, key: Any, state: Any, action: Any, params: Any = None
    ) -> tuple[Array, Any, Array, Array, dict[str, Any]]:
        """One cycle, and a new episode where this one ended (gymnax's auto-reset)."""
        if params is None:
            params = self.default_params
        # step_env draws nothing, so the reset takes the key as it is (gymnax splits it first)
        obs_step, state_step, reward, done, info = self.step_env(key, state, action, params)
        obs_reset, state_reset = self.reset_env(key, params)
        state = jax.tree_util.tree_map(lambda x, y: jnp.where(done, x, y), state_reset, state_step)
        obs = jnp.where(done, obs_reset, obs_step)
        return obs, state, reward, done, info

    @functools.partial(jax.jit, static_argnums=(0,))
    def reset(self, key: Any, params: Any = None) -> tuple[Array, Any]:
        """A new episode with a drawn scenario (and noise key)."""
        if params is None:
            params = self.default_params
        return self.reset_env(key, params)

    def step_env(
        self, key: Any, state: Any, action: Any, params: Any
    ) -> tuple[Array, Any, Array, Array, dict[str, Any]]:
        """One cycle without the reset (the family's ``env_step``, then its ``observe``)."""
        state, reward, terminated, truncated = type(self).transition(
            state, params, self.action_of(action)
        )
        info = {
            "discount": self.discount(state, params, terminated),
            "terminated": terminated,
            "truncated": truncated,
            **self.episode_info(state, params, terminated),
        }
        return type(self).observe(state, params), state, reward, terminated | truncated, info

    def reset_env(self, key: Any, params: Any) -> tuple[Array, Any]:
        """A new episode: a scenario drawn as the numba env draws one (its distribution), then a
        noise key where the sensors (or the gusts) need one."""
        cls = type(self)
        scenario = cls.sample_scenario(key, params)
        noise = sample_noise_key(key) if params.noisy else jnp.zeros(2, jnp.uint32)
        state = cls.initial_state(scenario, noise, params)
        return cls.observe(state, params), state

    def reset_scenario(
        self, key: Any, scenario: Any, params: Any = None, noise_key: Any = None
    ) -> tuple[Array, Any]:
        """A new episode on an explicit scenario, as ``reset(options={"scenario": ...})`` does
        in the numba env: a dict of relative deviations (missing keys 0; an unknown key raises
        ``ValueError``) or an array in the family's ``SCENARIO_KEYS`` order. The noise key is
        drawn with ``key`` unless given (``noise_key``: the numba env's integer, or its two
        uint32 words)."""
        cls = type(self)
        if params is None:
            params = self.default_params
        row = cls.scenario_array(scenario)
        if noise_key is not None:
            words = (
                noise_key_words(int(noise_key))
                if isinstance(noise_key, (int, np.integer))
                else jnp.asarray(noise_key, jnp.uint32)
            )
            noise = jnp.where(params.noisy, words, jnp.zeros(2, jnp.uint32))
        elif params.noisy:
            noise = sample_noise_key(key)
        else:
            noise = jnp.zeros(2, jnp.uint32)
        state = cls.initial_state(row, noise, params)
        return cls.observe(state, params), state

    def get_obs(self, state: Any, params: Any = None, key: Any = None) -> Array:
        return type(self).observe(state, params if params is not None else self.default_params)

    def is_terminal(self, state: Any, params: Any = None) -> Array:
        """Whether the episode has ended: touched down, or out of time."""
        params = params if params is not None else self.default_params
        return (state.landing_speed >= 0.0) | (state.time >= params.max_time - 1e-9)

    def discount(self, state: Any, params: Any, terminated: Any = None) -> Array:
        """0 after a touchdown (a true end), 1 otherwise (a truncation bootstraps)."""
        if terminated is None:
            terminated = state.landing_speed >= 0.0
        return jnp.where(terminated, 0.0, 1.0)

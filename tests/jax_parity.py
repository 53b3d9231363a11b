"""The parity harness both JAX twin tests share (test_jax_parity.py, test_jax_parity_planar.py):
the numba batch and the twin fly the same scenarios and open-loop action programs, at the env's
settings and at settings of the test's choice, and return what the tests compare.

The numba side is the batch every front end steps (softland_env.batch.EnvBatch); the JAX side is
the twin module's ``env_step`` vmapped over the rows (settings included) in one jitted loop.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

import softland_env.jax as sjax
from softland_env.batch import EnvBatch
from softland_env.harness import ScenarioSet
from softland_env.jax._common import noise_key_words

#: Steps compared row by row.
HEAD = 50


def numba_run(params, scenarios: np.ndarray, actions: np.ndarray) -> dict[str, np.ndarray]:
    """The numba batch through ``actions`` ((steps, n, ...)): rows, float64 observations and
    rewards of the first HEAD cycles, the initial and final rows, the end steps."""
    n = len(scenarios)
    batch = EnvBatch(n, params, parallel=False)
    batch.reset_scenarios(scenarios, noise_seeds=list(range(n)) if batch.noisy else None)
    n_obs = batch.family.kernels.N_OBS
    initial = batch.state.copy()
    done = np.zeros(n, dtype=np.bool_)
    end_step = np.full(n, -1)
    rows, observations, rewards = [], [], []
    obs64 = np.empty((n, n_obs))
    for t in range(actions.shape[0]):
        if done.all():
            break
        obs = np.empty((n, n_obs), dtype=np.float32)
        reward = np.zeros(n)
        terminated = np.zeros(n, dtype=np.bool_)
        truncated = np.zeros(n, dtype=np.bool_)
        batch.step(
            np.ascontiguousarray(actions[t]), obs, reward, terminated, truncated, active=~done
        )
        if t < HEAD:
            rows.append(batch.state.copy())
            batch.family.kernels.observe_batch(batch.state, batch.cfg, obs64)  # float64
            observations.append(obs64.copy())
            rewards.append(reward)
        ended = (terminated | truncated) & ~done
        end_step[ended] = t
        done |= ended
    return {
        "initial": initial,
        "keys": initial[:, batch.family.kernels.S_NOISE_KEY],
        "rows": np.array(rows),
        "obs": np.array(observations),
        "rewards": np.array(rewards),
        "final": batch.state.copy(),
        "end_step": end_step,
    }


def freeze(done, old, new):
    """``old`` where the episode had already ended, else ``new`` (row-wise, any leaf shape)."""
    return jax.tree_util.tree_map(
        lambda x, y: jnp.where(done.reshape(done.shape + (1,) * (x.ndim - 1)), x, y), old, new
    )


@functools.cache
def jax_run(twin: Any):
    """The jitted loop of the twin module ``twin`` (softland_env.jax.vertical or .planar):
    ``run(params, scenarios, noise_keys, actions)`` -> what :func:`numba_run` returns."""

    @jax.jit
    def run(params, scenarios, noise_keys, actions):
        n = scenarios.shape[0]
        step = jax.vmap(twin.env_step)
        observe = jax.vmap(twin.observe)
        state = jax.vmap(twin.initial_state)(scenarios, noise_keys, params)
        initial = twin.state_row(state)
        first_obs = observe(state, params)
        dtype = initial.dtype
        head = (
            jnp.zeros((HEAD, n, initial.shape[-1]), dtype),
            jnp.zeros((HEAD, n, first_obs.shape[-1]), dtype),
            jnp.zeros((HEAD, n), dtype),
        )

        def flying(carry):
            t, _state, done, _end, _head = carry
            return (t < actions.shape[0]) & ~jnp.all(done)

        def cycle(carry):
            t, state, done, end_step, (rows, obs, rewards) = carry
            new, reward, terminated, truncated = step(state, params, actions[t])
            new = freeze(done, state, new)
            i = jnp.minimum(t, HEAD - 1)
            keep = t < HEAD
            rows = rows.at[i].set(jnp.where(keep, twin.state_row(new), rows[i]))
            obs = obs.at[i].set(jnp.where(keep, observe(new, params), obs[i]))
            rewards = rewards.at[i].set(jnp.where(keep, reward, rewards[i]))
            ended = (terminated | truncated) & ~done
            end_step = jnp.where(ended, t, end_step)
            return t + 1, new, done | ended, end_step, (rows, obs, rewards)

        init = (jnp.int32(0), state, jnp.zeros(n, bool), jnp.full(n, -1, jnp.int32), head)
        _t, state, _done, end_step, (rows, obs, rewards) = lax.while_loop(flying, cycle, init)
        return {
            "initial": initial,
            "rows": rows,
            "obs": obs,
            "rewards": rewards,
            "final": twin.state_row(state),
            "end_step": end_step,
        }

    return run


def stack_params(params_list, counts):
    """One EnvParams whose numeric leaves are per row (the same meta fields)."""
    return jax.tree_util.tree_map(
        lambda *xs: jnp.concatenate([jnp.full((c,), x) for x, c in zip(xs, counts, strict=True)]),
        *params_list,
    )


def parity_run(
    env_id: str, twin: Any, actions: np.ndarray, episodes: int, other: dict[str, Any]
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Both sides on the first ``episodes`` validation scenarios of ``env_id``, at the env's
    settings then at ``other``'s: ``(numba's, the twin's)``, the two settings' rows one after the
    other."""
    scenario_set = ScenarioSet(env_id, episodes=episodes, split="validation")
    scenarios = scenario_set.scenarios
    settings = [scenario_set.params, scenario_set.params.replace(**other)]
    runs = [numba_run(p, scenarios, actions) for p in settings]
    expected = {
        k: np.concatenate([r[k] for r in runs]) for k in ("initial", "keys", "final", "end_step")
    }
    for k in ("rows", "obs", "rewards"):
        expected[k] = np.concatenate([r[k] for r in runs], axis=1)
    with jax.enable_x64(True):
        twins = [sjax.make(env_id)[1], sjax.make(env_id, **other)[1]]
        params = stack_params(twins, [episodes, episodes])
        keys = np.stack([noise_key_words(int(k)) for k in expected["keys"]])
        got = jax_run(twin)(
            params,
            np.concatenate([scenarios, scenarios]),
            keys,
            np.concatenate([actions, actions], axis=1),
        )
        got = {k: np.asarray(v) for k, v in got.items()}
    return expected, got

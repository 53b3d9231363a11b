"""Compile and cache every env's numba kernels once, in one process.

    python -m softland_env.precompile [--env ID ...]

The kernels compile on their first use and are cached on disk (:mod:`softland_env._jit`), so a
fresh machine or checkout pays the compile in its first runs: about 50 s in all on a 2-core
machine, paid again in every process that starts before the cache is written (the test suite's
workers, Ray's and the leaderboard's spawned workers). Run here, it is paid once, e.g. before a
timed benchmark. CI does not run it: on its 2 cores the test workers compile in parallel, and
this serial compile first cost more (42 s) than it saved the tests (15-18 s). Per env:
``gym.make``, a reset and a step; the native vector env; and a few scenarios of the harness (a
stage that never lights: it falls through every kernel of a batch flight, and its fuel bound).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def precompile(env_id: str) -> float:
    """Compile ``env_id``'s kernels; returns the wall time [s]."""
    import gymnasium as gym

    from softland_env import family_of_id
    from softland_env.harness import ScenarioSet

    start = time.perf_counter()
    env = gym.make(env_id)
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape, env.action_space.dtype))
    env.close()
    vec = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    vec.step(np.zeros(vec.action_space.shape, vec.action_space.dtype))
    vec.close()

    action_dim = family_of_id(env_id).action_dim

    def engine_off(obs: np.ndarray) -> np.ndarray:
        return -np.ones((len(obs), action_dim), np.float32)

    engine_off.batched = True  # type: ignore[attr-defined]
    ScenarioSet(env_id, 2, "validation").evaluate(engine_off)
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    from softland_env import env_ids

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--env", action="append", choices=env_ids(), help="an env (repeatable; default: all)"
    )
    args = parser.parse_args(argv)
    for env_id in args.env or env_ids():
        print(f"{env_id}: {precompile(env_id):.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

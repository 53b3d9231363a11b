"""Write the reference actions of the shipped agents (tests/agents/shipped_actions_head.npz).

Run once with the code of git HEAD 192f7cb, before the training/inference split, so that
test_agents_policy.py checks the refactored loader gives the same actions (the keys "ppo" and
"sac" were renamed "ppo-scratch" and "sac-scratch" with their agents in 0.3.0)::

    git worktree add /tmp/agents_head 192f7cb
    cd /tmp/agents_head
    PYTHONPATH=/tmp/agents_head python /path/to/make_shipped_actions.py OUT.npz

The observations are a fixed batch covering the observation box, half with the engine unlit
(obs[3] = 0) and half lit, so both branches of the action transforms are exercised.
"""

import sys

import numpy as np
import torch

torch.set_num_threads(1)
import agents  # noqa: E402

rng = np.random.default_rng(20240610)
n = 256
obs = np.empty((n, 7), dtype=np.float32)
obs[:, 0] = rng.uniform(0.0, 1.0, n)  # altitude / 2000 m
obs[:, 1] = rng.uniform(0.0, 1.0, n)  # speed / 200 m/s
obs[:, 2] = rng.uniform(-0.3, 0.5, n)  # accelerometer / 50 m/s^2
obs[:, 3] = np.where(rng.uniform(size=n) < 0.5, 0.0, rng.uniform(0.6, 1.0, n))  # throttle
obs[:, 4] = rng.uniform(0.0, 1.0, n)  # fuel burned / 2000 kg
obs[:, 5] = rng.integers(0, 2, n)  # ignitions left
obs[:, 6] = rng.uniform(0.0, 1.0, n)  # stopping deceleration / 50 m/s^2
out = {"observations": obs}
for name in agents.available():
    actions, _ = agents.load(name).predict(obs, deterministic=True)
    out[name] = np.asarray(actions, dtype=np.float32)
np.savez(sys.argv[1], **out)

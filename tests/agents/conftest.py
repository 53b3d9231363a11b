"""Agent tests: real Stable-Baselines3 and torch, one torch thread per process."""

import pytest

pytest.importorskip("stable_baselines3")
import torch

# measured on the 2-core CI machine: 2 threads are 6-95x slower for these small networks
torch.set_num_threads(1)

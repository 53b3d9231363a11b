"""softland: the application on top of the benchmark: the ``softland`` command line, the policy
registry, the leaderboard, the reproduction report of the study and the figures.

The packages are layered, each importing only those below it (checked by import-linter, see
``[tool.importlinter]`` in pyproject.toml)::

    softland        the application: cli, registry, leaderboard, reproduction, plots
    agents          Stable-Baselines3 agents: training, shipped models
    baselines       the study's controllers and our guidance
    softland_env    physics, env, vector envs, scenario sets, harness, fuel bound, output files
"""

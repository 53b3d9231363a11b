"""python -m softland_env.precompile: every env's kernels compiled and cached in one process."""

from __future__ import annotations

import pytest

from softland_env import precompile


def test_it_flies_each_env_asked_for_and_names_it(capsys):
    assert precompile.main(["--env", "SoftLandingPlanar-v0", "--env", "SoftLanding-v0"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0] for line in lines] == ["SoftLandingPlanar-v0", "SoftLanding-v0"]


def test_an_unknown_env_is_refused():
    with pytest.raises(SystemExit):
        precompile.main(["--env", "NoSuchEnv-v0"])

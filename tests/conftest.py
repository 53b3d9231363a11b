import sys
from pathlib import Path

import pytest

# tests/reference.py: the independent scipy integrator
sys.path.insert(0, str(Path(__file__).parent))

import os

# render_mode="human" runs under pygame's dummy video driver: no screen on CI
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")

#: Fixtures that start a local Ray cluster of 2 CPUs.
RAY_FIXTURES = {"ray_cluster", "ray_local"}


def pytest_collection_modifyitems(config, items):
    """The tests on a local Ray cluster run in one xdist worker, one after another (the suite
    schedules by xdist group, below), and first: two 2-CPU clusters at once on the 2 cores of CI
    slowed each Ray test several-fold, and the longest group started last ended the run last."""
    ray_tests = [item for item in items if RAY_FIXTURES & set(item.fixturenames)]
    for item in ray_tests:
        item.add_marker(pytest.mark.xdist_group("ray"))
    ids = {id(item) for item in ray_tests}
    items[:] = ray_tests + [item for item in items if id(item) not in ids]


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config, log):
    """``-n 2`` schedules as ``--dist loadgroup`` (an xdist group stays on one worker), unless
    another ``--dist`` is asked for."""
    from xdist.scheduler import LoadGroupScheduling

    if config.getoption("dist") != "load":
        return None
    return LoadGroupScheduling(config, log)

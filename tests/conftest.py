import sys
from pathlib import Path

import pytest

# tests/reference.py: the independent scipy integrator
sys.path.insert(0, str(Path(__file__).parent))

import os

# render_mode="human" runs under pygame's dummy video driver: no screen on CI
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")
# the JAX trainer's programs at XLA's lowest backend optimization: the suite trains a few
# thousand steps per program, so building it is most of a test's time (measured: 141 s -> 98 s
# for the three training tests); the parity tests compile their own programs, at the default
os.environ.setdefault("SOFTLAND_JAX_QUICK_COMPILE", "1")

#: Costly fixtures -> the xdist group of the tests that use them: each group runs in one worker,
#: so the fixture is made once (a module fixture is made again in each worker that needs it).
GROUPS = {
    "ray_cluster": "ray",  # a local Ray cluster of 2 CPUs
    "ray_local": "ray",
    "leaderboard_runs": "leaderboard",  # two leaderboards
}


def pytest_collection_modifyitems(config, items):
    """The tests of each of :data:`GROUPS` run in one xdist worker, one after another (the suite
    schedules by xdist group, below), and first. Two 2-CPU Ray clusters at once on the 2 cores of
    CI slowed each Ray test several-fold, the leaderboard fixture was made in both workers, and a
    long group that starts last ends the run last."""
    grouped: dict[str, list] = {name: [] for name in dict.fromkeys(GROUPS.values())}
    for item in items:
        group = next((GROUPS[f] for f in item.fixturenames if f in GROUPS), None)
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))
            grouped[group].append(item)
    first = [item for members in grouped.values() for item in members]
    ids = {id(item) for item in first}
    items[:] = first + [item for item in items if id(item) not in ids]


def pytest_configure(config):
    """``-n 2`` (which pytest-xdist turns into ``--dist load``) schedules as ``--dist loadgroup``:
    an xdist group stays on one worker. The workers parse the command line again, so they are
    told (below) to send the group names the controller schedules by."""
    workerinput = getattr(config, "workerinput", None)
    if workerinput is not None:
        config.option.loadgroup = bool(workerinput.get("softland_loadgroup"))
    elif getattr(config.option, "dist", "no") == "load":
        config.option.dist = "loadgroup"


@pytest.hookimpl(optionalhook=True)
def pytest_configure_node(node):
    node.workerinput["softland_loadgroup"] = node.config.getoption("dist") == "loadgroup"

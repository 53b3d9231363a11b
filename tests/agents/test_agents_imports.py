"""The modules of agents/ import one another one way: no import cycle among them."""

from __future__ import annotations

import itertools

import pytest


def test_no_import_cycle_between_agents_modules() -> None:
    grimp = pytest.importorskip("grimp")  # installed with import-linter
    graph = grimp.build_graph("agents")
    modules = sorted(m for m in graph.modules if m.startswith("agents."))
    cycles = [
        (a, b)
        for a, b in itertools.combinations(modules, 2)
        if graph.chain_exists(importer=a, imported=b) and graph.chain_exists(importer=b, imported=a)
    ]
    assert not cycles, f"modules of agents/ that import each other: {cycles}"
    # the imitation is a step of a training run, and builds on shared modules, not on agents.train
    assert graph.chain_exists(importer="agents.train", imported="agents.bc")
    assert not graph.chain_exists(importer="agents.bc", imported="agents.train")

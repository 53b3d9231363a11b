"""benchmarks/compare_landings.py: which scenarios each of two policies lands."""

from __future__ import annotations

import numpy as np
import pytest

from benchmark_scripts import load

compare = load("compare_landings")


def test_overlap_counts_each_case():
    a = np.array([True, True, False, False, True])
    b = np.array([True, False, True, False, True])
    assert compare.overlap(a, b) == {
        "episodes": 5,
        "both": 2,
        "first_only": 1,
        "second_only": 1,
        "neither": 1,
    }
    with pytest.raises(ValueError, match="flew 5 and 2 scenarios"):
        compare.overlap(a, b[:2])


def test_a_policy_against_itself_and_against_one_that_never_lands(capsys):
    assert compare.landed("guidance", "SoftLanding-v0", 1.0, 6).all()  # it lands these six
    same = compare.overlap(*(compare.landed("guidance", "SoftLanding-v0", 1.0, 6),) * 2)
    assert same["first_only"] == same["second_only"] == 0
    argv = ["guidance", "open-loop", "--env", "SoftLanding-v0", "--episodes", "6"]
    assert compare.main(argv) == 0
    out = capsys.readouterr().out
    assert "| guidance | 6 | 100.0% |" in out and "| either |" in out
    assert compare.main(["guidance", "no-such-policy", "--env", "SoftLanding-v0"]) == 2
    assert "no-such-policy" in capsys.readouterr().err

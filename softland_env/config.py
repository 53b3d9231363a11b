"""Scenarios of the SoftLanding problem: the dispersed variables, their sigmas and the one sampler.

A *scenario* is one draw of the study's five random deviations, each a relative deviation from the
design value: ``{"mass": -0.05, "speed": -0.05, "cx": 0.05, "density": 0.05, "beta": 0.01}``
(missing keys mean 0). :func:`softland_env.transition.episode_values` turns a scenario into the
physical values of one episode; the settings themselves live in :mod:`softland_env.params`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import overload

import numpy as np

#: The dispersed variables, in the order they are drawn: the study's five, then the engine's
#: ignition delay and time constant (relative deviations of the ``ignition_delay`` and
#: ``engine_time_constant`` settings; 0 in the study).
SCENARIO_KEYS: tuple[str, ...] = (
    "mass",
    "speed",
    "cx",
    "density",
    "beta",
    "ignition_delay",
    "engine_time_constant",
)
#: The study's five: a scenario array of 5 columns means these, the others 0.
STUDY_KEYS: tuple[str, ...] = SCENARIO_KEYS[:5]
N_SCENARIO = len(SCENARIO_KEYS)

#: The study's dispersion: one standard deviation of each relative deviation (+-5 % and +-1 % are
#: +-4 sigma). The engine's variables are not dispersed in the study.
STUDY_DISPERSION: dict[str, float] = {
    "mass": 0.0125,
    "speed": 0.0125,
    "cx": 0.0125,
    "density": 0.0125,
    "beta": 0.0025,
    "ignition_delay": 0.0,
    "engine_time_constant": 0.0,
}

#: Draws are truncated at this many standard deviations, as in the study.
TRUNCATION_SIGMAS = 4.0


def validate_dispersion(
    dispersion: Mapping[str, float] | None, dispersion_scale: float = 1.0
) -> dict[str, float]:
    """The effective sigma of each variable: ``dispersion`` (default: the study's) x the scale."""
    if not (isinstance(dispersion_scale, (int, float)) and math.isfinite(dispersion_scale)):
        raise ValueError(f"dispersion_scale must be a finite number, got {dispersion_scale!r}")
    if dispersion_scale < 0:
        raise ValueError(f"dispersion_scale must be >= 0, got {dispersion_scale}")
    base = dict(STUDY_DISPERSION)
    if dispersion is not None:
        unknown = sorted(set(dispersion) - set(SCENARIO_KEYS))
        if unknown:
            raise ValueError(
                f"dispersion: unknown variable(s) {unknown}; known: {list(SCENARIO_KEYS)}"
            )
        base.update(dispersion)
    sigma = {}
    for key in SCENARIO_KEYS:
        value = base[key]
        if not (isinstance(value, (int, float)) and math.isfinite(value)) or value < 0:
            raise ValueError(f"dispersion[{key!r}] must be a finite number >= 0, got {value!r}")
        sigma[key] = float(value) * float(dispersion_scale)
    return sigma


def validate_scenario(scenario: Mapping[str, float]) -> dict[str, float]:
    """A complete scenario dict from a partial one; unknown keys, bad values: ``ValueError``."""
    if not isinstance(scenario, Mapping):
        raise ValueError(f"scenario must be a mapping of {list(SCENARIO_KEYS)}, got {scenario!r}")
    unknown = sorted(set(scenario) - set(SCENARIO_KEYS))
    if unknown:
        raise ValueError(f"scenario: unknown key(s) {unknown}; known: {list(SCENARIO_KEYS)}")
    out = {}
    for key in SCENARIO_KEYS:
        value = scenario.get(key, 0.0)
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"scenario[{key!r}] must be a number, got {value!r}") from None
        if not math.isfinite(value) or value <= -1.0:
            raise ValueError(f"scenario[{key!r}] must be finite and > -1, got {value!r}")
        out[key] = value
    return out


def truncated_normals(
    rng: np.random.Generator, count: int, out: np.ndarray | None = None
) -> np.ndarray:
    """The first ``count`` draws of ``rng``'s standard-normal stream with ``|z| <= 4``, in order.

    The one sampler of the project: truncation at :data:`TRUNCATION_SIGMAS` by redrawing, as the
    study does. Drawing in blocks never overshoots (each block is what is still missing), so the
    generator ends exactly where ``count`` one-at-a-time draws would leave it, and one call for
    ``n`` scenarios equals ``n`` calls for one.
    """
    if out is None:
        out = np.empty(count, dtype=np.float64)
    if count == 0:
        return out
    rng.standard_normal(out=out)
    if np.abs(out).max() > TRUNCATION_SIGMAS:
        complete_truncated(rng, out)
    return out


def complete_truncated(rng: np.random.Generator, out: np.ndarray) -> None:
    """Finish :func:`truncated_normals` on ``out``, which holds one block of ``len(out)`` draws
    just taken from ``rng``: drop those beyond 4 sigma and continue the stream (batched callers
    draw every env's block first and complete only the rare ones that need it)."""
    count = len(out)
    kept = list(out[np.abs(out) <= TRUNCATION_SIGMAS])
    while len(kept) < count:
        more = rng.standard_normal(count - len(kept))
        kept.extend(more[np.abs(more) <= TRUNCATION_SIGMAS])
    out[:] = kept


@overload
def sample_scenarios(
    rng: np.random.Generator,
    sigma: Mapping[str, float],
    n: None = None,
    keys: Sequence[str] = SCENARIO_KEYS,
) -> dict[str, float]: ...


@overload
def sample_scenarios(
    rng: np.random.Generator, sigma: Mapping[str, float], n: int, keys: Sequence[str] = ...
) -> list[dict[str, float]]: ...


def sample_scenarios(
    rng: np.random.Generator,
    sigma: Mapping[str, float],
    n: int | None = None,
    keys: Sequence[str] = SCENARIO_KEYS,
) -> dict[str, float] | list[dict[str, float]]:
    """Draw scenarios: independent normals, truncated at +-4 sigma by redrawing.

    With ``n=None`` one scenario dict is returned, else a list of ``n``. The draws for one scenario
    are made variable by variable in :data:`SCENARIO_KEYS` order (variables with sigma 0 draw
    nothing and are exactly 0), so a list of ``n`` equals ``n`` single draws from the same
    generator. ``keys``: the scenario variables, in draw order (another family's).
    """
    count = 1 if n is None else int(n)
    all_keys = tuple(keys)
    keys = [k for k in all_keys if sigma[k] != 0.0]
    z = truncated_normals(rng, count * len(keys)).reshape(count, len(keys))
    out = []
    for row in z:
        scenario = dict.fromkeys(all_keys, 0.0)
        for j, key in enumerate(keys):
            scenario[key] = float(row[j] * sigma[key])
        out.append(scenario)
    return out[0] if n is None else out


def as_scenario_array(scenarios: object) -> np.ndarray:
    """An (N, 7) float64 array of deviations from an (N, 7) or (N, 5) one (the study's five
    columns; the engine's are then 0). Other shapes are returned as they are, for the caller's
    own error message."""
    arr = np.asarray(scenarios, dtype=np.float64)
    if arr.ndim == 2 and arr.shape[1] == len(STUDY_KEYS):
        out = np.zeros((arr.shape[0], N_SCENARIO), dtype=np.float64)
        out[:, : len(STUDY_KEYS)] = arr
        return out
    return arr

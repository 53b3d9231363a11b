"""The stored convex fuel reference of planar scenario sets.

The reference of a scenario set (:mod:`softland_env.planar.reference`, ~0.3-0.5 s of SOCPs per
scenario) is a property of the set, not of a policy: it is computed once, by ``softland
reference``, and stored as one small ``.npz`` per set. A lookup reads, in this order,

1. the store shipped with the package (``softland_env/planar/reference_data/``: the leaderboard's
   test sets, 1000 scenarios at x1, x2 and x3), then
2. the user's cache (:func:`reference_cache_dir`), where ``softland reference`` writes;

it never computes. An entry is named ``<set key>-<formulation hash>.npz``:

- the *set key* (:func:`set_key`) hashes the settings the reference reads
  (:data:`REFERENCE_SETTINGS`), the solver options and the scenario array's bytes;
- the *formulation hash* (:func:`formulation_hash`) hashes the code that determines the numbers:
  the definitions of ``reference.py`` that ``fuel_reference`` reaches by name
  (:func:`formulation_code`: functions, classes, constants), as syntax trees without docstrings,
  so that comments, docstrings, formatting and code the reference does not run (the closed-loop
  guidance's helpers, the store) do not count and any change to the code it runs does; then the
  env's scenario mapping (``transition.episode_values``) and the density polynomial's
  coefficients. The settings are in the set key; what else the reference imports (the settings
  class, the scenario keys) holds no numbers of its own.

An entry of the same set by other code is *stale*: not used, and named in the miss message.
"""

from __future__ import annotations

import ast
import hashlib
import inspect
import io
import json
import math
import os
import time
from collections.abc import Mapping
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from softland_env.planar.params import PlanarParams
from softland_env.planar.scenario import SCENARIO_KEYS

#: The settings the reference reads (through the scenario mapping, the coast and the burn): the
#: rest (rewards, sensor noise, gusts, attitude and gimbal, the other success limits) leave it
#: unchanged, so a change to them, or a new setting, keeps the stored entries valid. ``max_tilt``
#: is the default thrust-pointing cone, ``pad_radius`` the reach criterion, ``dt`` the coast step.
REFERENCE_SETTINGS = (
    "gravity",
    "exhaust_velocity",
    "drag_coefficient",
    "reference_area",
    "initial_altitude",
    "initial_speed",
    "initial_mass",
    "dry_mass",
    "min_flow",
    "max_flow",
    "dt",
    "wind_speed",
    "pad_radius",
    "max_tilt",
)
#: The arrays of an entry, one value per scenario: :func:`~softland_env.planar.reference.
#: fuel_reference`'s, and the wall time of each scenario [s].
ARRAYS = (
    "fuel_reference",
    "min_miss",
    "reachable",
    "ignition_altitude",
    "burn_time",
    "solves",
    "seconds",
)
#: The store shipped with the package.
SHIPPED_DIR = Path(__file__).with_name("reference_data")
_FORMULATION = Path(__file__).with_name("reference.py")
_INSTALL = "pip install 'softland[convex]'"


def reference_cache_dir() -> Path:
    """``$SOFTLAND_CACHE_DIR/reference`` if set, else ``$XDG_CACHE_HOME/softland/reference`` (or
    ``~/.cache/softland/reference``)."""
    root = os.environ.get("SOFTLAND_CACHE_DIR")
    if root:
        return Path(root) / "reference"
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "softland" / "reference"


def _strip_docstrings(tree: ast.AST) -> ast.AST:
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (
            isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))
            and body
            and isinstance(body[0], ast.Expr)
            and isinstance(body[0].value, ast.Constant)
            and isinstance(body[0].value.value, str)
        ):
            node.body = body[1:] or [ast.Pass()]
    return tree


def syntax_text(source: str) -> str:
    """``source`` (Python code) as its syntax tree in text, without docstrings: what a hash of
    code should read, so that comments, docstrings and formatting do not count."""
    return ast.dump(_strip_docstrings(ast.parse(source)), annotate_fields=False)


def _top_level_names(node: ast.stmt) -> list[str]:
    if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
        return [node.name]
    targets = node.targets if isinstance(node, ast.Assign) else []
    if isinstance(node, ast.AnnAssign):
        targets = [node.target]
    return [t.id for t in targets if isinstance(t, ast.Name)]


def formulation_code(source: str, root: str = "fuel_reference") -> str:
    """The code of ``source`` (``reference.py``'s text) that ``root`` reaches: its top-level
    definition, then every top-level function, class and constant whose name the definitions
    taken so far use, transitively; each without its docstrings, as its syntax tree in text (so
    comments, docstrings and formatting do not count), in the order of the file."""
    tree = _strip_docstrings(ast.parse(source))
    assert isinstance(tree, ast.Module)
    defined: dict[str, list[int]] = {}
    for i, node in enumerate(tree.body):
        for name in _top_level_names(node):
            defined.setdefault(name, []).append(i)
    if root not in defined:
        raise ValueError(f"{root!r} is not defined at the top level of the formulation")
    taken: set[int] = set()
    todo = [root]
    while todo:
        for i in defined.get(todo.pop(), []):
            if i in taken:
                continue
            taken.add(i)
            todo += [n.id for n in ast.walk(tree.body[i]) if isinstance(n, ast.Name)]
    return "\n".join(ast.dump(tree.body[i], annotate_fields=False) for i in sorted(taken))


def formulation_hash(source: str | None = None) -> str:
    """SHA-256 of the code that determines the reference's numbers (module docstring); ``source``:
    another text of ``reference.py`` (default: the file)."""
    if source is None:
        return _file_formulation_hash()
    return _formulation_hash(source)


@cache
def _file_formulation_hash() -> str:
    return _formulation_hash(_FORMULATION.read_text())


def _formulation_hash(source: str) -> str:
    from softland_env.physics import RHO_COEFFS
    from softland_env.planar import transition

    mapping = getattr(transition.episode_values, "py_func", transition.episode_values)
    digest = hashlib.sha256()
    digest.update(formulation_code(source).encode())
    digest.update(ast.dump(_strip_docstrings(ast.parse(inspect.getsource(mapping)))).encode())
    digest.update(repr(tuple(float(c) for c in RHO_COEFFS)).encode())
    return digest.hexdigest()


def _as_params(params: Any) -> PlanarParams:
    if params is None:
        return PlanarParams()
    if isinstance(params, Mapping):
        return PlanarParams(**params)
    if not isinstance(params, PlanarParams):
        raise TypeError(f"params must be a PlanarParams, got {type(params).__name__}")
    return params


def _as_scenarios(scenarios: Any) -> np.ndarray:
    arr = np.ascontiguousarray(np.atleast_2d(np.asarray(scenarios, dtype=np.float64)))
    if arr.ndim != 2 or arr.shape[1] != len(SCENARIO_KEYS):
        raise ValueError(
            f"scenarios must be an (N, {len(SCENARIO_KEYS)}) array, got shape {arr.shape}"
        )
    return arr


def solver_options(params: PlanarParams, **options: Any) -> dict[str, Any]:
    """:func:`~softland_env.planar.reference.fuel_reference`'s options with their defaults
    filled in (the cone as its angle), so that an option given at its default is the same
    entry."""
    from softland_env.planar.reference import NODES  # no cvxpy at import

    unknown = set(options) - {"nodes", "cone_deg", "landing_radius"}
    if unknown:
        raise ValueError(f"unknown reference options {sorted(unknown)}")
    cone = options.get("cone_deg")
    return {
        "nodes": int(options.get("nodes", NODES)),
        "cone_deg": float(params.max_tilt if cone is None else cone),
        "landing_radius": float(options.get("landing_radius", 0.0)),
    }


def set_key(params: Any, scenarios: np.ndarray, **options: Any) -> str:
    """SHA-256 of what defines a set's reference: the settings of :data:`REFERENCE_SETTINGS`,
    the solver options (:func:`solver_options`) and the scenario array (shape and bytes)."""
    params = _as_params(params)
    arr = _as_scenarios(scenarios)
    settings = {name: getattr(params, name) for name in REFERENCE_SETTINGS}
    digest = hashlib.sha256()
    digest.update(json.dumps(settings, sort_keys=True).encode())
    digest.update(json.dumps(solver_options(params, **options), sort_keys=True).encode())
    digest.update(str(arr.shape).encode())
    digest.update(arr.tobytes())
    return digest.hexdigest()


def entry_name(params: Any, scenarios: np.ndarray, **options: Any) -> str:
    """The file name of a set's entry under this code: ``<set key>-<formulation hash>.npz``
    (their first 24 and 16 hex digits)."""
    return f"{set_key(params, scenarios, **options)[:24]}-{formulation_hash()[:16]}.npz"


def search_dirs() -> tuple[Path, ...]:
    """Where a lookup reads, in order: the shipped store, then the user's cache."""
    return (SHIPPED_DIR, reference_cache_dir())


def locate(params: Any, scenarios: np.ndarray, **options: Any) -> Path | None:
    """The stored entry of the set under this code (shipped first), or None."""
    name = entry_name(params, scenarios, **options)
    for directory in search_dirs():
        path = directory / name
        if path.is_file():
            return path
    return None


def stale_entries(params: Any, scenarios: np.ndarray, **options: Any) -> list[Path]:
    """Stored entries of the same set computed by another formulation (not used)."""
    prefix = set_key(params, scenarios, **options)[:24] + "-"
    current = entry_name(params, scenarios, **options)
    return [
        path
        for directory in search_dirs()
        if directory.is_dir()
        for path in sorted(directory.glob(prefix + "*.npz"))
        if path.name != current
    ]


def read_entry(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """``(arrays, meta)`` of one stored entry."""
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files if k != "meta"}
        meta = json.loads(str(data["meta"])) if "meta" in data.files else {}
    return arrays, meta


def lookup(params: Any, scenarios: np.ndarray, **options: Any) -> dict[str, np.ndarray] | None:
    """The stored reference of the set (arrays of :data:`ARRAYS`), or None where none is stored
    under this code (:func:`miss_reason` says why). Never computes; needs no cvxpy."""
    path = locate(params, scenarios, **options)
    if path is None:
        return None
    try:
        arrays, _meta = read_entry(path)
    except (OSError, ValueError, EOFError, KeyError):
        return None  # a damaged entry is a miss
    if arrays["fuel_reference"].shape != (_as_scenarios(scenarios).shape[0],):
        return None
    return arrays


def miss_reason(params: Any, scenarios: np.ndarray, **options: Any) -> str:
    """Why :func:`lookup` finds nothing for the set: no entry, or entries by other code."""
    stale = stale_entries(params, scenarios, **options)
    if stale:
        return (
            f"the stored reference of this set ({stale[0]}) was computed by another version of "
            f"the formulation (softland_env/planar/reference.py; now {formulation_hash()[:16]})"
        )
    where = " or ".join(str(d) for d in search_dirs())
    return f"no fuel reference of this set is stored (in {where})"


def store(
    result: Mapping[str, np.ndarray],
    params: Any,
    scenarios: np.ndarray,
    directory: str | os.PathLike | None = None,
    meta: Mapping[str, Any] | None = None,
    *,
    formulation: str | None = None,
    **options: Any,
) -> Path:
    """Write a set's reference (atomically) to ``directory`` (default: the user's cache) and
    return its path. ``formulation``: the hash of the code that computed it, where that is not
    the current file's (default: the current one)."""
    from softland_env.io import atomic_write

    params = _as_params(params)
    arr = _as_scenarios(scenarios)
    code = formulation or formulation_hash()
    name = f"{set_key(params, arr, **options)[:24]}-{code[:16]}.npz"
    missing = [k for k in ARRAYS if k not in result]
    if missing:
        raise ValueError(f"a stored reference needs the arrays {missing}")
    info = {
        **dict(meta or {}),
        "formulation": code,
        "options": solver_options(params, **options),
        "settings": {k: getattr(params, k) for k in REFERENCE_SETTINGS},
        "scenarios": int(arr.shape[0]),
    }
    arrays: dict[str, Any] = {k: np.asarray(result[k]) for k in ARRAYS}
    arrays["meta"] = np.array(json.dumps(info, sort_keys=True, default=str))

    def write(f: Any) -> None:
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        f.write(buf.getvalue())

    path = Path(directory) if directory is not None else reference_cache_dir()
    return atomic_write(path / name, write, mode="wb")


def _quantiles(x: np.ndarray) -> dict[str, float]:
    x = x[np.isfinite(x)]
    if not x.size:
        return {"p50": math.nan, "p99": math.nan, "max": math.nan, "n": 0}
    p50, p99 = np.quantile(x, [0.5, 0.99])
    return {"p50": float(p50), "p99": float(p99), "max": float(x.max()), "n": int(x.size)}


def compute(
    params: Any,
    scenarios: np.ndarray,
    *,
    directory: str | os.PathLike | None = None,
    progress: bool = False,
    description: Mapping[str, Any] | None = None,
    **options: Any,
) -> tuple[dict[str, np.ndarray], Path]:
    """Compute a set's reference scenario by scenario and :func:`store` it (default: in the
    user's cache); returns ``(arrays, path)``. The entry's meta holds the set's ``description``,
    the timing (per SOCP, the wall time of cvxpy's solve: p50 / p99 / max; per scenario; the
    problem's build; the whole) and the package versions. Needs cvxpy and Clarabel (``pip install
    'softland[convex]'``)."""
    from importlib.metadata import version

    try:
        import cvxpy
    except ImportError as exc:
        raise ImportError(
            f"the convex fuel reference needs cvxpy and Clarabel ({exc}): {_INSTALL}"
        ) from None
    if "CLARABEL" not in cvxpy.installed_solvers():
        raise ImportError(f"the convex fuel reference needs the Clarabel solver: {_INSTALL}")
    from softland_env.planar import reference as ref

    params = _as_params(params)
    arr = _as_scenarios(scenarios)
    opts = solver_options(params, **options)
    code = formulation_hash()  # the code this process runs (imported above)
    n = arr.shape[0]
    start = time.perf_counter()
    built = opts["nodes"] in ref._PROBLEMS
    ref._burn_problem(opts["nodes"])
    build = math.nan if built else time.perf_counter() - start  # + the first solve's, below
    times: list[tuple[float, float]] = []
    saved, ref.SOLVE_TIMES = ref.SOLVE_TIMES, times
    parts, seconds = [], np.zeros(n)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        label = (description or {}).get("label", "scenarios")
        bar = tqdm(total=n, desc=f"fuel reference {label}", unit="scenario")
    try:
        for i in range(n):
            t0 = time.perf_counter()
            parts.append(ref.fuel_reference(params, arr[i : i + 1], **options))
            seconds[i] = time.perf_counter() - t0
            if bar is not None:
                bar.update(1)
    finally:
        ref.SOLVE_TIMES = saved
        if bar is not None:
            bar.close()
    out = {k: np.concatenate([p[k] for p in parts]) for k in ARRAYS if k != "seconds"}
    out["seconds"] = seconds
    solve = np.array(times, dtype=np.float64).reshape(-1, 2)
    if not built and len(solve):
        # cvxpy compiles the DPP problem on its first solve: that solve is part of the build
        build += float(solve[0, 0])
        solve = solve[1:]
    meta = {
        "set": dict(description or {}),
        "seconds": time.perf_counter() - start,
        "build_seconds": build,
        # the wall time of each cvxpy solve (the parameters' update and Clarabel's solve):
        # Clarabel's own solve_time (solve[:, 1]) grows from one warm-started re-solve of the
        # built problem to the next (cvxpy 1.9, Clarabel 0.11), so it is not reported
        "socp_seconds": _quantiles(solve[:, 0]),
        "scenario_seconds": _quantiles(seconds),
        "versions": {"cvxpy": cvxpy.__version__, "clarabel": version("clarabel")},
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    path = store(out, params, arr, directory, meta, formulation=code, **options)
    return out, path


def cached_fuel_reference(
    params: Any, scenarios: np.ndarray, **options: Any
) -> dict[str, np.ndarray]:
    """The set's stored reference, or computed and stored in the user's cache."""
    found = lookup(params, scenarios, **options)
    if found is not None:
        return found
    return compute(params, scenarios, **options)[0]


__all__ = [
    "ARRAYS",
    "REFERENCE_SETTINGS",
    "SHIPPED_DIR",
    "cached_fuel_reference",
    "compute",
    "entry_name",
    "formulation_hash",
    "syntax_text",
    "locate",
    "lookup",
    "miss_reason",
    "read_entry",
    "reference_cache_dir",
    "search_dirs",
    "set_key",
    "solver_options",
    "stale_entries",
    "store",
]

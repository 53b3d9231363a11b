"""Figures of the study and of the leaderboard (matplotlib, saved as PNG, headless)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from softland_env.io import save_figure


def _plt():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise RuntimeError("plots need matplotlib: pip install 'softland[plots]'") from exc
    return plt


def _save(fig, path: str | Path) -> Path:
    try:
        return save_figure(fig, path, dpi=110, bbox_inches="tight")  # a crash leaves the old one
    finally:
        _plt().close(fig)


def density_polygon(values: np.ndarray, bins: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """The study's frequency polygon: interval midpoints and densities over ``bins`` intervals."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    counts, edges = np.histogram(v, bins=bins)
    width = edges[1] - edges[0]
    return 0.5 * (edges[:-1] + edges[1:]), counts / (v.size * width)


def empirical_cdf(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    v = np.sort(np.asarray(values, dtype=np.float64)[np.isfinite(values)])
    return v, np.arange(1, v.size + 1) / v.size


def plot_densities(samples: Mapping[str, np.ndarray], path: str | Path, title: str) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label, v in samples.items():
        x, d = density_polygon(v)
        ax.plot(x, d, marker="o", ms=3, label=label)
    ax.set_xlabel("landing speed Vk [m/s]")
    ax.set_ylabel("density [1/(m/s)]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)


def plot_cdfs(
    samples: Mapping[str, np.ndarray], path: str | Path, title: str, log_x: bool = False
) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label, v in samples.items():
        x, f = empirical_cdf(v)
        if log_x:
            x = np.maximum(x, 1e-3)
        ax.step(x, f, where="post", label=label)
    for thr in (2.0, 6.0):
        ax.axvline(thr, color="grey", ls=":", lw=1)
    if log_x:
        ax.set_xscale("log")
    ax.set_xlabel("landing speed Vk [m/s]")
    ax.set_ylabel("P(landing speed <= Vk)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_phase(
    curves: Mapping[str, tuple[np.ndarray, np.ndarray]], path: str | Path, title: str
) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label, (h, v) in curves.items():
        ax.plot(h, v, label=label)
    ax.set_xlabel("altitude h [m]")
    ax.set_ylabel("speed V [m/s]")
    ax.invert_xaxis()
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)


def plot_series(
    t: np.ndarray, series: Mapping[str, np.ndarray], ylabel: str, path: str | Path, title: str
) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for label, y in series.items():
        ax.plot(t, y, label=label)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)


def plot_fuel_vs_soft(
    points: Sequence[tuple[str, float, float, float]],
    path: str | Path,
    title: str,
    xlabel: str = "mean fuel / perfect-knowledge bound",
    ylabel: str = "P(Vk <= 2 m/s)",
) -> Path:
    """One point per policy and dispersion: (policy, scale, fuel figure, P(success)); the fuel
    figure is fuel / bound where the family has a bound (a line at 1), else the fuel [kg].

    A colour per policy, a marker per dispersion scale, a legend rather than labels on the points
    (the good policies sit on top of each other near P = 1).
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.0, 4.4))
    policies = list(dict.fromkeys(p[0] for p in points))
    scales = sorted({p[1] for p in points})
    markers = dict(zip(scales, ("o", "s", "^", "D", "v"), strict=False))
    colours = {name: f"C{i % 10}" for i, name in enumerate(policies)}
    for name, scale, ratio, p2 in points:
        ax.scatter([ratio], [p2], s=45, color=colours[name], marker=markers[scale], alpha=0.85)
    for name in policies:
        ax.scatter([], [], color=colours[name], marker="o", label=name)
    for scale in scales:
        ax.scatter([], [], color="grey", marker=markers[scale], label=f"dispersion x{scale:g}")
    if "bound" in xlabel:
        ax.axvline(1.0, color="grey", ls=":", lw=1)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return _save(fig, path)


def plot_frontier(
    curves: Mapping[str, Sequence[tuple[float, float, float]]],
    points: Sequence[tuple[str, float, float]],
    path: str | Path,
    title: str,
    zoom_floor: float = 0.98,
    xlabel: str = "fuel / same-speed bound, x1 (lower is better)",
    ylabel: str = "P(Vk <= 2 m/s), x3 (higher is better)",
    paths: Mapping[str, Sequence[tuple[float, float]]] | None = None,
) -> Path:
    """Classical policies' trade-off curves, label -> ``[(parameter, fuel ratio, P(Vk <= 2) at
    x3)]``, and other policies as points ``(name, fuel ratio, P)``: a point above and to the left
    of a curve is safer at the same fuel, or cheaper at the same safety. Left: everything that
    lands (policies far below the curves are listed in the tables, not drawn); right: the same
    zoomed to P >= ``zoom_floor``, where the policies worth comparing are, with the margins
    (where no curve reaches it, to 0.1 below the curve's best instead). ``xlabel``: the fuel
    figure's name (a ratio, or kg: the zoom's margins scale with it). ``paths``: label ->
    points ``(fuel ratio, P)`` in order, drawn joined (e.g. the snapshots of a training run), its
    last point ringed."""
    plt = _plt()
    fig, (ax, zoom) = plt.subplots(1, 2, figsize=(11.0, 4.4))
    ys = [c[2] for curve in curves.values() for c in curve]
    if max(ys) < zoom_floor:  # e.g. the planar env at x3: zoom on the curves' own top
        zoom_floor = max(float(np.floor(100 * (max(ys) - 0.1))) / 100, 0.0)
    xs = [c[1] for curve in curves.values() for c in curve]
    unit = max(abs(x) for x in xs) if "kg" in xlabel else 1.0  # pads relative to the fuel in kg
    # policies far below the curves (e.g. the v0 agents flown on Hard, which never land) would
    # squash them into a corner
    floor = min(ys) - 0.25
    shown = [p for p in points if p[2] >= floor]
    styles = ("-o", "--s", ":^", "-.v")
    for panel, labelled in ((ax, False), (zoom, True)):
        for (label, curve), style in zip(curves.items(), styles, strict=False):
            panel.plot(
                [c[1] for c in curve],
                [c[2] for c in curve],
                style,
                color="black",
                ms=4,
                lw=1.2,
                label=label,
            )
            if labelled:
                for param, x, y in curve:
                    if y >= zoom_floor:
                        panel.annotate(
                            f"{param:g}",
                            (x, y),
                            textcoords="offset points",
                            xytext=(3, -9),
                            fontsize=6,
                            color="dimgray",
                        )
        for i, (name, x, y) in enumerate(shown):
            panel.scatter([x], [y], s=50, color=f"C{i % 10}", marker="D", label=name, zorder=3)
        for j, (name, path_points) in enumerate((paths or {}).items()):
            color = f"C{(len(shown) + j) % 10}"
            xs_p, ys_p = [p[0] for p in path_points], [p[1] for p in path_points]
            panel.plot(xs_p, ys_p, "-", marker=".", color=color, lw=1, ms=5, label=name, zorder=3)
            last = [(x, y) for x, y in zip(xs_p, ys_p, strict=True) if np.isfinite(x)][-1:]
            panel.scatter(
                [x for x, _ in last], [y for _, y in last], s=60, facecolors="none",
                edgecolors=color, zorder=4,
            )  # fmt: skip
        panel.set_xlabel(xlabel)
        panel.grid(alpha=0.3)
    if len(shown) < len(points):
        ax.text(
            0.01,
            0.01,
            f"{len(points) - len(shown)} policies below P = {max(floor, 0):.2f} not drawn",
            transform=ax.transAxes,
            fontsize=7,
            color="dimgray",
        )
    near = [(c[1], c[2]) for curve in curves.values() for c in curve if c[2] >= zoom_floor]
    if near:
        x_hi = max(x for x, _ in near) + 0.004 * unit
        path_xy = [p for pts in (paths or {}).values() for p in pts]
        inside = near + [
            (x, y)
            for x, y in [(x, y) for _n, x, y in shown] + path_xy
            if y >= zoom_floor and x <= x_hi
        ]
        zoom.set_xlim(min(x for x, _ in inside) - 0.001 * unit, x_hi)
        # the zoom's top from what it shows: a policy right of it (more fuel) leaves no band
        top = max([*ys, *(y for _x, y in inside)])
    else:
        top = max([*ys, *(y for _n, _x, y in shown)])
    zoom.set_ylim(zoom_floor - 0.002, min(1.0015, top + 0.05))  # no empty band above the curves
    zoom.set_title(f"zoom: P >= {zoom_floor:g}, ignition margins labelled", fontsize=9)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    zoom.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return _save(fig, path)

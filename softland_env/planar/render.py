"""Rendering of a planar landing (the stage in a vertical plane): pygame, on- or off-screen.

:class:`PlanarRenderer` draws one state row of a planar family: the sky (its colour follows the
altitude), drifting clouds, the ground with the landing pad at its true width (``pad_radius``),
a windsock, the stage (a Falcon-9-like first stage, 40 m by 3.7 m, with grid fins and four legs
that unfold below 300 m) at its position and tilt, the engine's plume (its length follows the
throttle, its direction the gimbal angle), cold-gas puffs while the attitude thrusters fire, an
altitude ruler, read-outs (altitude, descent and lateral speed, tilt and its rate, throttle,
gimbal, fuel, time), an attitude dial, a wind gauge (steady wind and gust), a map of the whole
descent with its track, and the touchdown figures once down.

The camera keeps the ground and the pad in view in the last few hundred metres, zooming in as the
stage comes down (the 40 m stage fills over half the picture at touchdown), and above that follows
the stage at a fixed scale (about 1.2 px/m). Everything is drawn with pygame (anti-aliased
polygons from :mod:`pygame.gfxdraw`) on an off-screen surface; ``human=True`` also shows it in a
window.

The renderer reads the state through ``slots`` (name -> index in a state row), the family's layout,
so it imports no family. Required: ``x``, ``altitude``, ``lateral_speed``, ``speed`` (down),
``pitch`` (rad from vertical, nose toward +x positive), ``flow`` and ``gimbal`` (rad, the thrust's
deflection from the axis, in the sense of the pitch). Optional: ``pitch_rate``, ``mass``,
``fuel_used``, ``time``, ``gust_x`` (horizontal gust [m/s]), ``rcs_impulse`` (cold-gas impulse so
far [N s]: the puffs), ``landing_speed``, ``landing_lateral_speed``, ``landing_miss``,
``landing_tilt`` (the touchdown figures, -1 before touchdown). The steady wind is
``physical_row[wind_index]`` when both are given, else ``params.wind_speed``.

Settings read from ``params`` (each with a default if absent): ``pad_radius``, ``max_flow``,
``initial_altitude``, ``initial_mass``, ``dry_mass``, ``gimbal_limit`` [deg], ``wind_speed``,
``soft_landing_speed``, ``max_lateral_speed``, ``max_tilt`` [deg], ``rcs_torque``, ``rcs_arm``,
``pitch_inertia``, ``engine_arm``, ``exhaust_velocity``.

The side the thrusters fire on is inferred from the change of pitch rate between two draws, less
the gimbal's moment (the aerodynamic moment is not known here); pass ``thrusters`` (the command in
[-1, 1]) to :meth:`PlanarRenderer.draw` to give it instead.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

WIDTH, HEIGHT = 720, 480
#: The columns between the read-outs (left) and the gauges (right): the stage is kept there.
FREE_LEFT, FREE_RIGHT = 216, 588
CENTRE_COL = 0.5 * (FREE_LEFT + FREE_RIGHT)
FPS = 25

STAGE_LENGTH = 40.0  # [m], nozzle exit to the top of the interstage
STAGE_RADIUS = 1.85  # [m] (3.7 m diameter)
LEG_LENGTH = 8.6  # [m]
LEG_HINGE = 3.3  # [m] above the base
LEGS_OUT_ABOVE = 300.0  # [m]: the legs unfold between this altitude and 80 m below it
VIEW_MIN = 70.0  # [m], height of the view at touchdown
VIEW_MAX = 320.0  # [m], height of the view while the camera follows the stage
GROUND_FRACTION = 0.12  # share of the view below the pad line while the ground is in view

_SPRITE_PX_PER_M = 16.0
_SPRITE_HALF_U = 3.5  # [m] the sprite spans the fins
_SPRITE_W0, _SPRITE_W1 = 1.7, 40.0  # [m] along the axis

REQUIRED_SLOTS = ("x", "altitude", "lateral_speed", "speed", "pitch", "flow", "gimbal")

_DEG = math.pi / 180.0

# colours
_WHITE = (236, 238, 242)
_SOOT = (78, 72, 66)
_DARK = (34, 35, 40)
_METAL = (58, 60, 66)
_PANEL = (12, 18, 30, 150)
_LABEL = (160, 174, 196)
_VALUE = (245, 247, 250)
_GOOD = (120, 230, 140)
_WARN = (255, 196, 80)
_BAD = (255, 110, 100)


def _pygame() -> Any:
    try:
        import pygame
        import pygame.gfxdraw
    except ImportError as exc:  # pragma: no cover - depends on the machine
        raise ImportError(
            "the planar renderer draws with pygame, which is not installed: "
            "pip install 'softland[human]'"
        ) from exc
    return pygame


def _smooth(t: float) -> float:
    t = min(max(t, 0.0), 1.0)
    return t * t * (3.0 - 2.0 * t)


def _signed(value: float) -> str:
    """``value`` to one decimal with its sign, never "-0.0"."""
    return f"{round(value, 1) + 0.0:+.1f}"


def camera(x: float, h: float, height: int = HEIGHT) -> tuple[float, float, float]:
    """``(scale [px/m], x [m] at column CENTRE_COL, altitude of the bottom row [m])`` for a stage
    at ``(x, h)``.

    Low down the view holds the ground (its bottom ``GROUND_FRACTION`` below the pad line) and the
    whole stage, and is as small as that allows (at least ``VIEW_MIN`` tall); higher up it is
    ``VIEW_MAX`` tall and follows the stage, which rises from the top of the picture toward its
    middle. Horizontally the free columns (between the read-outs and the gauges) centre between the
    pad and the stage while both fit, else keep the stage 40 % of their width from their centre.
    Every output is continuous in ``(x, h)``."""
    h = max(h, 0.0)
    top_margin = 8.0
    view_fit = (h + STAGE_LENGTH + top_margin) / (1.0 - GROUND_FRACTION - 0.12)
    view = min(max(view_fit, VIEW_MIN), VIEW_MAX)
    if view_fit <= VIEW_MAX:
        bottom = -GROUND_FRACTION * view
    else:
        h_switch = (1.0 - GROUND_FRACTION - 0.12) * VIEW_MAX - STAGE_LENGTH - top_margin
        top_share = 0.88 - 0.26 * _smooth((h - h_switch) / 450.0)
        bottom = h + STAGE_LENGTH + top_margin - top_share * view
    scale = height / view
    free_w = (FREE_RIGHT - FREE_LEFT) / scale
    centre = x - float(np.clip(x / 2.0, -0.4 * free_w, 0.4 * free_w))
    return scale, centre, bottom


def _nice_step(scale: float, min_px: float = 46.0) -> float:
    for step in (5.0, 10.0, 20.0, 25.0, 50.0, 100.0, 200.0, 250.0, 500.0, 1000.0):
        if step * scale >= min_px:
            return step
    return 2000.0


def _rot(u: float, w: float, c: float, s: float) -> tuple[float, float]:
    """A body vector (u across, w along the axis) in world axes for a tilt with cos c, sin s."""
    return u * c + w * s, -u * s + w * c


class PlanarRenderer:
    """Draws planar state rows; see the module docstring.

    ``params``: the family's settings (read with defaults). ``human``: show a window (``draw``
    returns None) instead of returning the picture. ``slots``: name -> index in a state row.
    ``wind_index``: the steady wind's index in a physical row, or None.
    """

    width = WIDTH
    height = HEIGHT

    def __init__(
        self,
        params: Any,
        human: bool = False,
        *,
        slots: Mapping[str, int],
        wind_index: int | None = None,
    ) -> None:
        missing = [name for name in REQUIRED_SLOTS if name not in slots]
        if missing:
            raise ValueError(f"PlanarRenderer: slots lacks {missing} (needs {REQUIRED_SLOTS})")
        self.pg = _pygame()
        self.params = params
        self.human = bool(human)
        self.slots = dict(slots)
        self.wind_index = wind_index

        def setting(name: str, default: float) -> float:
            return float(getattr(params, name, default))

        self.pad_radius = setting("pad_radius", 10.0)
        self.max_flow = setting("max_flow", 325.0)
        self.initial_altitude = setting("initial_altitude", 2000.0)
        self.initial_mass = setting("initial_mass", 20000.0)
        self.dry_mass = setting("dry_mass", 15000.0)
        self.gimbal_limit = setting("gimbal_limit", 5.0) * _DEG
        self.wind_speed = setting("wind_speed", 0.0)
        self.soft_speed = setting("soft_landing_speed", 2.0)
        self.max_lateral = setting("max_lateral_speed", 1.0)
        self.max_tilt = setting("max_tilt", 5.0)
        self.rcs_torque = setting("rcs_torque", 5.0e4)
        self.rcs_arm = setting("rcs_arm", 25.0)
        self.inertia = setting("pitch_inertia", 2.67e6)
        self.engine_arm = setting("engine_arm", 15.0)
        self.exhaust_velocity = setting("exhaust_velocity", 2766.0)

        pg = self.pg
        pg.font.init()
        self._font = pg.font.Font(None, 19)
        self._font_small = pg.font.Font(None, 15)
        self._font_big = pg.font.Font(None, 26)
        self._surface = pg.Surface((WIDTH, HEIGHT))
        self._screen: Any = None
        self._clock: Any = None
        self._clouds = self._make_clouds()
        self._glow = self._make_glow(64)
        self._body_sprite = self._make_body()
        self._dust = self._make_dust(48)
        rng = np.random.default_rng(99)
        self._scrub = [
            (
                float(rng.uniform(-900.0, 900.0)),
                float(rng.uniform(0.0, 1.0)),
                float(rng.uniform(1.0, 4.0)),
            )
            for _ in range(260)
        ]
        # (x, altitude) of each state drawn this episode, and of the stage's middle
        self._track: list[tuple[float, float]] = []
        self._middles: list[tuple[float, float]] = []
        self._last: tuple[float, float, float] | None = None  # time, pitch rate, rcs impulse
        self._map_range = 0.0

    # -- the picture ---------------------------------------------------------------------------

    def draw(
        self,
        state_row: np.ndarray,
        cfg: Any = None,
        physical_row: np.ndarray | None = None,
        thrusters: float | None = None,
    ) -> np.ndarray | None:
        """The picture of ``state_row`` as an (H, W, 3) uint8 array, or None in human mode.

        ``cfg`` (the kernels' settings vector) is accepted for the family interface and unused.
        ``physical_row``: the episode's drawn values (the steady wind at ``wind_index``).
        ``thrusters``: the cold-gas command in [-1, 1], if known (else inferred, see the module
        docstring)."""
        st = self._read(np.asarray(state_row, dtype=np.float64), physical_row, thrusters)
        surf = self._surface
        scale, centre, bottom = camera(st["x"], st["altitude"])
        self._cam = (scale, centre, bottom)
        self._draw_sky(surf, st)
        self._draw_clouds(surf, st)
        ground_row = self._row(0.0)
        if ground_row < HEIGHT + 40:
            self._draw_ground(surf, st)
        self._draw_track(surf)
        self._draw_plume(surf, st, ground_row)
        self._draw_stage(surf, st)
        self._draw_puffs(surf, st)
        self._draw_ruler(surf)
        self._draw_pad_pointer(surf, st)
        self._draw_readouts(surf, st)
        self._draw_attitude(surf, st)
        self._draw_map(surf, st)
        self._draw_wind(surf, st)
        self._draw_touchdown(surf, st)
        if self.human:
            self._show(surf)
            return None
        return np.ascontiguousarray(np.transpose(self.pg.surfarray.array3d(surf), (1, 0, 2)))

    def close(self) -> None:
        if self._screen is not None:
            self.pg.display.quit()
            self._screen = None

    # -- state ---------------------------------------------------------------------------------

    def _read(
        self, row: np.ndarray, physical: np.ndarray | None, thrusters: float | None
    ) -> dict[str, float]:
        sl = self.slots

        def get(name: str, default: float = 0.0) -> float:
            i = sl.get(name)
            if i is None or i >= row.shape[0]:
                return default
            v = float(row[i])
            return v if math.isfinite(v) else default

        st = {name: get(name) for name in REQUIRED_SLOTS}
        st["pitch_rate"] = get("pitch_rate")
        st["time"] = get("time", -1.0)
        fuel_capacity = max(self.initial_mass - self.dry_mass, 1.0)
        if "mass" in sl:
            fuel = get("mass", self.initial_mass) - self.dry_mass
        else:
            fuel = fuel_capacity - get("fuel_used")
        st["fuel"] = max(fuel, 0.0)
        st["fuel_fraction"] = min(max(fuel / fuel_capacity, 0.0), 1.0)
        st["throttle"] = min(max(st["flow"] / self.max_flow, 0.0), 1.5) if self.max_flow else 0.0
        wind = self.wind_speed
        if physical is not None and self.wind_index is not None:
            phys = np.asarray(physical, dtype=np.float64)
            if self.wind_index < phys.shape[0] and math.isfinite(phys[self.wind_index]):
                wind = float(phys[self.wind_index])
        st["wind"] = wind
        st["gust"] = get("gust_x")
        for name in ("landing_speed", "landing_lateral_speed", "landing_miss", "landing_tilt"):
            st[name] = get(name, -1.0)
        st["thrusters"] = self._thrusters(st, get("rcs_impulse", math.nan), thrusters)
        t = st["time"]
        if self._track and t >= 0.0 and self._last is not None and t < self._last[0]:
            self._track = []  # a new episode
            self._middles = []
            self._map_range = 0.0
        point = (st["x"], max(st["altitude"], 0.0))
        if not self._track or self._track[-1] != point:
            self._track.append(point)
            half = 0.5 * STAGE_LENGTH
            self._middles.append(
                (point[0] + half * math.sin(st["pitch"]), point[1] + half * math.cos(st["pitch"]))
            )
        self._last = (t, st["pitch_rate"], get("rcs_impulse", math.nan))
        return st

    def _thrusters(self, st: dict[str, float], impulse: float, given: float | None) -> float:
        if given is not None:
            return float(np.clip(given, -1.0, 1.0)) if math.isfinite(given) else 0.0
        last = self._last
        if last is None or not math.isfinite(impulse) or not math.isfinite(last[2]):
            return 0.0
        dt = st["time"] - last[0]
        d_impulse = impulse - last[2]
        if dt <= 0.0 or d_impulse <= 0.0 or self.rcs_torque <= 0.0:
            return 0.0
        size = min(d_impulse * self.rcs_arm / (dt * self.rcs_torque), 1.0)
        thrust = st["flow"] * self.exhaust_velocity
        residual = self.inertia * (st["pitch_rate"] - last[1]) / dt + (
            self.engine_arm * thrust * math.sin(st["gimbal"])
        )
        return size if residual >= 0.0 else -size

    # -- camera --------------------------------------------------------------------------------

    def _col(self, x: float) -> float:
        scale, centre, _ = self._cam
        return CENTRE_COL + (x - centre) * scale

    def _row(self, y: float) -> float:
        scale, _, bottom = self._cam
        return HEIGHT - (y - bottom) * scale

    def _pt(self, x: float, y: float) -> tuple[int, int]:
        return int(round(self._col(x))), int(round(self._row(y)))

    def _poly(self, surf: Any, points: list[tuple[float, float]], colour: tuple[int, ...]) -> None:
        """A filled, anti-aliased polygon of world points."""
        pts = [self._pt(x, y) for x, y in points]
        self._poly_px(surf, pts, colour)

    def _poly_px(self, surf: Any, pts: list[tuple[int, int]], colour: tuple[int, ...]) -> None:
        xs = [p[0] for p in pts]
        ys = [p[1] for p in pts]
        if max(xs) < -2 or min(xs) > WIDTH + 2 or max(ys) < -2 or min(ys) > HEIGHT + 2:
            return
        if max(xs) - min(xs) > 30000 or max(ys) - min(ys) > 30000:
            return
        gfx = self.pg.gfxdraw
        gfx.aapolygon(surf, pts, colour)
        gfx.filled_polygon(surf, pts, colour)

    # -- sprites -------------------------------------------------------------------------------

    def _make_clouds(self) -> list[tuple[float, float, float, Any]]:
        pg = self.pg
        rng = np.random.default_rng(20240611)
        clouds = []
        for _ in range(36):
            width = float(rng.uniform(80.0, 240.0))
            cx = float(rng.uniform(-1300.0, 1300.0))
            alt = float(rng.uniform(320.0, 2700.0))
            w_px, h_px = 240, 96
            yy, xx = np.mgrid[0:h_px, 0:w_px].astype(np.float64)
            alpha = np.zeros((h_px, w_px))
            for _ in range(int(rng.integers(5, 9))):
                bx = rng.uniform(0.22, 0.78) * w_px
                by = rng.uniform(0.45, 0.7) * h_px
                r = rng.uniform(0.09, 0.2) * w_px
                alpha += np.exp(-(((xx - bx) / r) ** 2 + ((yy - by) / (0.62 * r)) ** 2))
            alpha = np.clip(alpha * 1.6 - 0.25, 0.0, 1.0) * float(rng.uniform(0.6, 0.85))
            shade = np.clip((yy / h_px - 0.35) * 1.2, 0.0, 1.0)
            rgb = np.empty((h_px, w_px, 3))
            rgb[..., 0] = 250 - 38 * shade
            rgb[..., 1] = 251 - 34 * shade
            rgb[..., 2] = 255 - 24 * shade
            sprite = pg.Surface((w_px, h_px), pg.SRCALPHA)
            pg.surfarray.blit_array(sprite, np.transpose(rgb.astype(np.uint8), (1, 0, 2)))
            px_alpha = pg.surfarray.pixels_alpha(sprite)
            px_alpha[:] = np.transpose((alpha * 255).astype(np.uint8))
            del px_alpha
            clouds.append((cx, alt, width, sprite))
        return clouds

    def _make_dust(self, radius: int) -> Any:
        """A soft round puff of dust (alpha falling off as a Gaussian)."""
        pg = self.pg
        yy, xx = np.mgrid[-radius:radius, -radius:radius].astype(np.float64) + 0.5
        d2 = (xx**2 + yy**2) / radius**2
        alpha = np.clip(1.15 * np.exp(-2.5 * d2) - 0.08, 0.0, 1.0)
        shade = np.clip(0.5 + 0.5 * yy / radius, 0.0, 1.0)
        rgb = np.stack([196 - 40 * shade, 184 - 40 * shade, 164 - 40 * shade], axis=-1)
        puff = pg.Surface((2 * radius, 2 * radius), pg.SRCALPHA)
        pg.surfarray.blit_array(puff, np.transpose(rgb.astype(np.uint8), (1, 0, 2)))
        px_alpha = pg.surfarray.pixels_alpha(puff)
        px_alpha[:] = np.transpose((alpha * 255).astype(np.uint8))
        del px_alpha
        return puff

    def _make_glow(self, radius: int) -> Any:
        pg = self.pg
        yy, xx = np.mgrid[-radius:radius, -radius:radius].astype(np.float64) + 0.5
        d = np.sqrt(xx**2 + yy**2) / radius
        k = np.clip(1.0 - d, 0.0, 1.0) ** 2.2
        rgb = np.stack([255 * k, 150 * k, 50 * k], axis=-1).astype(np.uint8)
        glow = pg.Surface((2 * radius, 2 * radius))
        pg.surfarray.blit_array(glow, np.transpose(rgb, (1, 0, 2)))
        return glow

    # -- the scene -----------------------------------------------------------------------------

    def _draw_sky(self, surf: Any, st: dict[str, float]) -> None:
        pg = self.pg
        scale, _, bottom = self._cam
        rows = np.arange(HEIGHT, dtype=np.float64)
        alt = bottom + (HEIGHT - rows) / scale
        k = np.clip(alt / 3500.0, 0.0, 1.0)[:, None]
        horizon = np.array([206.0, 224.0, 240.0])
        zenith = np.array([58.0, 112.0, 196.0])
        screen = (rows / HEIGHT)[:, None]
        colour = horizon + (zenith - horizon) * np.clip(0.55 * k + 0.45 * (1.0 - screen), 0, 1)
        column = colour.astype(np.uint8)[None, :, :]  # (1, H, 3): surfarray's (x, y) order
        strip = pg.surfarray.make_surface(column)
        pg.transform.scale(strip, (WIDTH, HEIGHT), surf)

    def _draw_clouds(self, surf: Any, st: dict[str, float]) -> None:
        pg = self.pg
        scale = self._cam[0]
        drift = st["wind"] * max(st["time"], 0.0)
        for cx, alt, width, sprite in self._clouds:
            w_px = int(width * scale)
            h_px = int(width * 0.4 * scale)
            if w_px < 4 or w_px > 4000:
                continue
            left = self._col(cx + drift) - w_px / 2.0
            top = self._row(alt) - h_px / 2.0
            if left > WIDTH or left + w_px < 0 or top > HEIGHT or top + h_px < 0:
                continue
            surf.blit(pg.transform.smoothscale(sprite, (w_px, h_px)), (int(left), int(top)))

    def _draw_ground(self, surf: Any, st: dict[str, float]) -> None:
        pg = self.pg
        gfx = pg.gfxdraw
        scale = self._cam[0]
        ground = self._row(0.0)
        rx = self.pad_radius * scale
        ry = max(2.0, 0.2 * rx)
        far = int(round(ground - ry - max(6.0, 1.2 * scale)))  # far edge of the land
        horizon = int(round(far - max(5.0, 0.8 * scale)))
        if horizon < HEIGHT:
            # the sea to the horizon, then the land (lighter with distance)
            sea_top = max(horizon, 0)
            pg.draw.rect(surf, (70, 118, 150), (0, sea_top, WIDTH, max(far - sea_top, 0)))
            pg.draw.line(surf, (150, 185, 205), (0, sea_top), (WIDTH, sea_top))
            rows = np.arange(max(far, 0), HEIGHT)
            if rows.size:
                k = np.clip((rows - far) / max(HEIGHT - far, 1.0), 0.0, 1.0)[:, None]
                near = np.array([118.0, 122.0, 92.0])
                distant = np.array([168.0, 170.0, 140.0])
                col = (distant + (near - distant) * k).astype(np.uint8)[None, :, :]
                strip = pg.surfarray.make_surface(col)
                surf.blit(pg.transform.scale(strip, (WIDTH, rows.size)), (0, rows[0]))
        # scrub on the land, anchored to the ground (a sense of scale and of lateral motion)
        depth = max(HEIGHT - far, 1)
        for bx, bd, bw in self._scrub:
            sx = self._col(bx)
            sy = far + bd * depth
            half_w = bw * scale * (0.35 + 0.65 * bd)
            if -half_w < sx < WIDTH + half_w and sy < HEIGHT and half_w >= 1.0:
                if abs(bx) < 1.9 * self.pad_radius and bd < 0.55:
                    continue
                gfx.filled_ellipse(
                    surf,
                    int(sx),
                    int(sy),
                    max(1, int(half_w)),
                    max(1, int(half_w * 0.22)),
                    (104, 112, 80, 110),
                )
        # the concrete apron around the pad, and the service road to the right
        road_y = int(round(ground + 0.35 * ry))
        road_h = max(2, int(round(0.9 * ry)))
        x_road = int(round(self._col(1.3 * self.pad_radius)))
        if x_road < WIDTH:
            pg.draw.rect(surf, (150, 148, 136), (x_road, road_y, WIDTH - x_road, road_h))
        gfx.filled_ellipse(
            surf,
            int(round(self._col(0.0))),
            int(round(ground)),
            int(1.45 * rx),
            int(1.45 * ry),
            (156, 154, 142),
        )
        gfx.aaellipse(
            surf,
            int(round(self._col(0.0))),
            int(round(ground)),
            int(1.45 * rx),
            int(1.45 * ry),
            (140, 138, 126),
        )
        # the pad: a concrete disc seen at a low angle, its front face, ring and cross
        cx = int(round(self._col(0.0)))
        cy = int(round(ground))
        face = max(2, int(round(0.5 * scale)))
        pg.draw.rect(surf, (104, 104, 106), (cx - int(rx), cy, int(2 * rx) + 1, face))
        gfx.filled_ellipse(surf, cx, cy + face, int(rx), int(ry), (104, 104, 106))
        gfx.aaellipse(surf, cx, cy + face, int(rx), int(ry), (96, 96, 98))
        gfx.filled_ellipse(surf, cx, cy, int(rx), int(ry), (176, 177, 178))
        gfx.aaellipse(surf, cx, cy, int(rx), int(ry), (140, 140, 142))
        if rx > 10:
            for f in (0.86, 0.83):
                gfx.aaellipse(surf, cx, cy, int(rx * f), max(1, int(ry * f)), (244, 196, 40))
            w = max(1, int(round(0.06 * rx)))
            pg.draw.line(
                surf, (250, 250, 250), (cx - int(0.5 * rx), cy), (cx + int(0.5 * rx), cy), w
            )
            pg.draw.line(
                surf, (250, 250, 250), (cx, cy - int(0.5 * ry)), (cx, cy + int(0.5 * ry)), w
            )
            gfx.aaellipse(surf, cx, cy, max(1, int(0.22 * rx)), max(1, int(0.22 * ry)), (250,) * 3)
            # edge lights
            for side in (-1, 1):
                lx = cx + side * int(rx)
                gfx.filled_circle(surf, lx, cy, max(1, int(0.02 * rx) + 1), (255, 90, 60))
        self._draw_windsock(surf, st)

    def _draw_windsock(self, surf: Any, st: dict[str, float]) -> None:
        pg = self.pg
        scale = self._cam[0]
        if scale < 1.5:
            return
        base_x = -(self.pad_radius + 14.0)  # left of the pad, clear of the gauges
        pole = 9.0
        top = (base_x, pole)
        pg.draw.line(
            surf, (70, 70, 74), self._pt(base_x, 0.0), self._pt(*top), max(1, int(0.25 * scale))
        )
        wind = st["wind"] + st["gust"]
        lift = min(abs(wind) / 8.0, 1.0)
        droop = (75.0 - 72.0 * lift) * _DEG
        direction = 1.0 if wind >= 0.0 else -1.0
        ux, uy = direction * math.cos(droop), -math.sin(droop)  # along the sock
        nx, ny = -uy, ux * 1.0  # across
        length, r0, r1 = 4.2, 0.55, 0.28
        for seg in range(5):
            a, b = seg / 5.0, (seg + 1) / 5.0
            ra, rb = r0 + (r1 - r0) * a, r0 + (r1 - r0) * b
            pa = (top[0] + ux * length * a, top[1] - 0.2 + uy * length * a)
            pb = (top[0] + ux * length * b, top[1] - 0.2 + uy * length * b)
            quad = [
                (pa[0] + nx * ra, pa[1] + ny * ra),
                (pb[0] + nx * rb, pb[1] + ny * rb),
                (pb[0] - nx * rb, pb[1] - ny * rb),
                (pa[0] - nx * ra, pa[1] - ny * ra),
            ]
            self._poly(surf, quad, (235, 80, 40) if seg % 2 == 0 else (246, 246, 246))

    def _draw_track(self, surf: Any) -> None:
        if len(self._track) < 2:
            return
        gfx = self.pg.gfxdraw
        step = max(1, len(self._middles) // 300)
        for x, y in self._middles[:-1:step]:
            px, py = self._pt(x, y)
            if 0 <= px < WIDTH and 0 <= py < HEIGHT:
                gfx.pixel(surf, px, py, (255, 255, 255, 110))

    # -- the stage -----------------------------------------------------------------------------

    def _body_points(
        self, st: dict[str, float], pts: list[tuple[float, float]]
    ) -> list[tuple[float, float]]:
        c, s = math.cos(st["pitch"]), math.sin(st["pitch"])
        x0, y0 = st["x"], st["altitude"]
        out = []
        for u, w in pts:
            dx, dy = _rot(u, w, c, s)
            out.append((x0 + dx, y0 + dy))
        return out

    def _part(
        self, surf: Any, st: dict[str, float], pts: list[tuple[float, float]], colour: Any
    ) -> None:
        self._poly(surf, self._body_points(st, pts), colour)

    def _draw_stage(self, surf: Any, st: dict[str, float]) -> None:
        pg = self.pg
        scale = self._cam[0]
        deploy = _smooth((LEGS_OUT_ABOVE - st["altitude"]) / 80.0)
        self._draw_nozzles(surf, st)
        # the body: the sprite scaled (area-averaged) to the zoom, then turned (filtered)
        k = scale / _SPRITE_PX_PER_M
        sprite = self._body_sprite
        size = (max(1, round(sprite.get_width() * k)), max(1, round(sprite.get_height() * k)))
        if max(size) < 3000:
            img = pg.transform.smoothscale(sprite, size)
            img = pg.transform.rotozoom(img, -math.degrees(st["pitch"]), 1.0)
            c, s = math.cos(st["pitch"]), math.sin(st["pitch"])
            dx, dy = _rot(0.0, 0.5 * (_SPRITE_W0 + _SPRITE_W1), c, s)
            cx, cy = self._col(st["x"] + dx), self._row(st["altitude"] + dy)
            surf.blit(img, (round(cx - img.get_width() / 2.0), round(cy - img.get_height() / 2.0)))
        self._draw_legs(surf, st, deploy)

    def _make_body(self) -> Any:
        """The stage's body, nose up, at _SPRITE_PX_PER_M: shaded cylinder, soot, interstage,
        raceway, engine section and grid fins."""
        pg = self.pg
        ppm = _SPRITE_PX_PER_M
        r = STAGE_RADIUS
        w_px = int(round(2 * _SPRITE_HALF_U * ppm))
        h_px = int(round((_SPRITE_W1 - _SPRITE_W0) * ppm))
        u = (np.arange(w_px) + 0.5) / ppm - _SPRITE_HALF_U
        w = _SPRITE_W1 - (np.arange(h_px) + 0.5) / ppm
        uu, ww = np.meshgrid(u, w)  # (h, w)
        rgb = np.zeros((h_px, w_px, 3))
        alpha = np.zeros((h_px, w_px))
        n = np.clip(uu / r, -1.0, 1.0)
        light = (
            0.8 + 0.2 * np.sqrt(1.0 - n**2) - 0.12 * n + 0.06 * np.exp(-(((n + 0.45) / 0.16) ** 2))
        )
        light = np.clip(light, 0.0, 1.05)
        body = (np.abs(uu) <= r) & (ww >= 3.0) & (ww <= 36.6)
        white = np.array(_WHITE, dtype=np.float64)
        rgb[body] = (white[None, :] * light[body][:, None]).clip(0, 255)
        alpha[body] = 1.0
        # the raceway: a light-grey cable tunnel down one side
        race = body & (np.abs(uu - 0.62 * r) < 0.14)
        rgb[race] = np.array([205.0, 208.0, 214.0]) * light[race][:, None]
        # soot from the engines up, in streaks
        rng = np.random.default_rng(7)
        streak = np.convolve(rng.normal(0.0, 1.0, w_px + 8), np.ones(9) / 9.0, mode="valid")[:w_px]
        top = 15.0 + 5.0 * streak[None, :]
        soot = np.clip(1.0 - (ww - 3.0) / top, 0.0, 1.0) ** 1.2 * 0.88
        soot_rgb = np.array(_SOOT, dtype=np.float64)
        rgb[body] = rgb[body] * (1.0 - soot[body][:, None]) + (
            soot_rgb * light[body][:, None] * soot[body][:, None]
        )
        # the interstage
        inter = (np.abs(uu) <= r) & (ww > 36.6)
        rgb[inter] = np.array(_DARK, dtype=np.float64) * (0.7 + 0.5 * light[inter][:, None])
        alpha[inter] = 1.0
        seam = (np.abs(uu) <= r) & (np.abs(ww - 36.6) < 0.08)
        rgb[seam] = (20.0, 20.0, 24.0)
        # the engine section (the octaweb's skirt), a little narrower
        skirt = (np.abs(uu) <= 0.95 * r + (ww - 1.75) * 0.04) & (ww < 3.0)
        rgb[skirt] = np.array(_METAL, dtype=np.float64) * (0.7 + 0.4 * light[skirt][:, None])
        alpha[skirt] = 1.0
        # grid fins: a lattice, out from the interstage
        fin = (np.abs(uu) > r) & (np.abs(uu) <= r + 1.5) & (ww >= 37.1) & (ww <= 38.5)
        cell = ((np.floor((np.abs(uu) - r) * 2.6) + np.floor((ww - 37.1) * 2.6)) % 2) == 0
        rgb[fin] = np.where(cell[fin][:, None], 96.0, 70.0) * np.ones(3)
        alpha[fin] = 1.0
        sprite = pg.Surface((w_px, h_px), pg.SRCALPHA)
        pg.surfarray.blit_array(sprite, np.transpose(rgb.clip(0, 255).astype(np.uint8), (1, 0, 2)))
        px_alpha = pg.surfarray.pixels_alpha(sprite)
        px_alpha[:] = np.transpose((alpha * 255).astype(np.uint8))
        del px_alpha
        return sprite

    def _draw_nozzles(self, surf: Any, st: dict[str, float]) -> None:
        delta = st["gimbal"]
        cg, sg = math.cos(delta), math.sin(delta)
        firing = st["throttle"] > 0.0
        for uc, half in ((-1.15, 0.5), (1.15, 0.5), (0.0, 0.64)):
            pivot = 1.9
            bell = [
                (-0.26, 1.8),
                (0.26, 1.8),
                (0.36 * half / 0.64 + 0.1, 1.2),
                (half, 0.35),
                (-half, 0.35),
                (-0.36 * half / 0.64 - 0.1, 1.2),
            ]
            pts = []
            for u, w in bell:
                du, dw = _rot(u, w - pivot, cg, sg)
                pts.append((uc + du, pivot + dw))
            self._part(surf, st, pts, (46, 46, 52))
            if firing and uc == 0.0 and self._cam[0] > 2.5:
                inner = []
                for u, w in ((-0.2, 0.9), (0.2, 0.9), (0.5, 0.42), (-0.5, 0.42)):
                    du, dw = _rot(u, w - pivot, cg, sg)
                    inner.append((uc + du, pivot + dw))
                self._part(surf, st, inner, (255, 150, 60, 200))

    def _draw_legs(self, surf: Any, st: dict[str, float], deploy: float) -> None:
        r = STAGE_RADIUS
        phi_stowed, phi_out = 3.0 * _DEG, 113.0 * _DEG
        phi = phi_stowed + (phi_out - phi_stowed) * deploy
        for side in (-1.0, 1.0):
            hinge = (side * r, LEG_HINGE)
            du, dw = side * math.sin(phi), math.cos(phi)
            foot = (hinge[0] + du * LEG_LENGTH, hinge[1] + dw * LEG_LENGTH)
            nu, nw = -dw * side, du * side  # across the leg
            wid0, wid1 = 0.34, 0.2
            leg = [
                (hinge[0] + side * nu * wid0, hinge[1] + side * nw * wid0),
                (foot[0] + side * nu * wid1, foot[1] + side * nw * wid1),
                (foot[0] - side * nu * wid1, foot[1] - side * nw * wid1),
                (hinge[0] - side * nu * wid0, hinge[1] - side * nw * wid0),
            ]
            if deploy > 0.02:
                mid = (hinge[0] + du * LEG_LENGTH * 0.55, hinge[1] + dw * LEG_LENGTH * 0.55)
                strut_top = (side * r, LEG_HINGE + 6.2)
                sx, sw = mid[0] - strut_top[0], mid[1] - strut_top[1]
                n = math.hypot(sx, sw) or 1.0
                a, b = -sw / n * 0.12, sx / n * 0.12
                strut = [
                    (strut_top[0] + a, strut_top[1] + b),
                    (mid[0] + a, mid[1] + b),
                    (mid[0] - a, mid[1] - b),
                    (strut_top[0] - a, strut_top[1] - b),
                ]
                self._part(surf, st, strut, (70, 72, 78))
            self._part(surf, st, leg, (28, 29, 33))
            if deploy > 0.6:
                pad = [
                    (foot[0] - 0.55, foot[1] - 0.05),
                    (foot[0] + 0.55, foot[1] - 0.05),
                    (foot[0] + 0.4, foot[1] + 0.32),
                    (foot[0] - 0.4, foot[1] + 0.32),
                ]
                self._part(surf, st, pad, (50, 52, 58))

    def _draw_plume(self, surf: Any, st: dict[str, float], ground_row: float) -> None:
        throttle = st["throttle"]
        if throttle <= 0.0:
            return
        pg = self.pg
        t = max(st["time"], 0.0)
        flicker = 1.0 + 0.05 * math.sin(37.0 * t) + 0.035 * math.sin(91.0 * t + 1.3)
        length = (9.0 + 24.0 * throttle) * flicker
        c, s = math.cos(st["pitch"]), math.sin(st["pitch"])
        delta = st["gimbal"]
        pivot = 1.9
        # the nozzle exit and the plume's direction, in world axes
        eu, ew = _rot(0.0, 0.35 - pivot, math.cos(delta), math.sin(delta))
        ex, ey = _rot(eu, pivot + ew, c, s)
        origin = (st["x"] + ex, st["altitude"] + ey)
        a = st["pitch"] + delta
        direction = (-math.sin(a), -math.cos(a))
        across = (direction[1], -direction[0])
        surf.set_clip(pg.Rect(0, 0, WIDTH, max(int(ground_row) + 1, 0)))
        layers = (
            (1.0, 1.25, (255, 112, 24, 120)),
            (0.82, 0.95, (255, 160, 40, 170)),
            (0.6, 0.7, (255, 214, 110, 210)),
            (0.34, 0.42, (255, 248, 225, 240)),
        )
        for frac, width, colour in layers:
            pts_l, pts_r = [], []
            n = 14
            for i in range(n + 1):
                f = i / n
                rad = 0.8 * width * (1.0 + 0.9 * math.sin(math.pi * min(f / 0.35, 1.0) / 2.0))
                if f > 0.35:
                    rad *= max(1.0 - ((f - 0.35) / 0.65) ** 1.6, 0.0)
                wobble = 1.0 + 0.06 * math.sin(53.0 * t + 7.0 * f + frac * 3.0)
                d = length * frac * f
                px = origin[0] + direction[0] * d
                py = origin[1] + direction[1] * d
                pts_l.append((px + across[0] * rad * wobble, py + across[1] * rad * wobble))
                pts_r.append((px - across[0] * rad * wobble, py - across[1] * rad * wobble))
            self._poly(surf, pts_l + pts_r[::-1], colour)
        # shock diamonds in the core
        scale = self._cam[0]
        if scale > 2.5:
            gfx = pg.gfxdraw
            for j in range(1, 4):
                d = 1.6 * j
                cx, cy = self._pt(origin[0] + direction[0] * d, origin[1] + direction[1] * d)
                rr = max(1, int(0.28 * scale * (1.0 - 0.2 * j)))
                gfx.filled_circle(surf, cx, cy, rr, (255, 255, 255, 170))
        # glow around the nozzle
        size = int(max(16.0, min(7.0 * scale * (0.6 + throttle), 360.0)))
        glow = pg.transform.smoothscale(self._glow, (size, size))
        gx, gy = self._pt(origin[0] + direction[0] * 2.0, origin[1] + direction[1] * 2.0)
        surf.blit(glow, (gx - size // 2, gy - size // 2), special_flags=pg.BLEND_ADD)
        surf.set_clip(None)
        # where the plume reaches the ground: a glow and dust blown out along it
        reach = -direction[1] * length
        if direction[1] < 0.0 and reach > origin[1]:
            k = min((reach - origin[1]) / length, 1.0) * min(throttle, 1.0)
            hit = origin[0] + direction[0] * (origin[1] / max(-direction[1], 1e-6))
            hx, hy = self._pt(hit, 0.0)
            size = int(max(8.0, 24.0 * scale * k))
            gsurf = pg.transform.smoothscale(self._glow, (size * 2, max(size // 2, 2)))
            surf.blit(gsurf, (hx - size, hy - size // 4), special_flags=pg.BLEND_ADD)
            gfx = pg.gfxdraw
            for i in range(18):
                side = -1.0 if i % 2 else 1.0
                ring = (i // 2 + 1) / 9.0
                phase = math.sin(3.1 * t + 1.7 * i)
                dx = side * (2.0 + 24.0 * k) * ring**0.8 * (1.0 + 0.08 * phase)
                dy = 1.0 + 4.0 * ring * k * (1.0 + 0.3 * phase)
                rad = (2.0 + 5.0 * k) * (0.6 + 0.8 * ring)
                px, py = self._pt(hit + dx, dy)
                size = max(2, int(2.0 * rad * scale))
                puff = pg.transform.smoothscale(self._dust, (size, size))
                puff.set_alpha(int(min(255.0, 140.0 + 200.0 * k * (1.0 - 0.4 * ring))))
                surf.blit(puff, (px - size // 2, py - size // 2))

    def _draw_puffs(self, surf: Any, st: dict[str, float]) -> None:
        cmd = st["thrusters"]
        if abs(cmd) < 0.05:
            return
        # a positive moment (nose toward +x) pushes the top toward +x: the gas leaves toward -x
        side = -1.0 if cmd > 0.0 else 1.0
        r = STAGE_RADIUS
        t = max(st["time"], 0.0)
        scale = self._cam[0]
        # at least ~12 px long, so that a puff shows when the stage is small
        length = max(4.0 + 6.0 * abs(cmd), 18.0 / scale) * (1.0 + 0.1 * math.sin(29.0 * t))
        w0 = 35.6
        for frac, spread, alpha in ((1.0, 1.1, 90), (0.7, 0.6, 170)):
            cone = [
                (side * r, w0 - 0.2),
                (side * (r + length * frac), w0 - spread * frac * length / 4.0),
                (side * (r + length * frac * 1.06), w0 + spread * frac * length / 4.0),
                (side * r, w0 + 0.2),
            ]
            self._part(surf, st, cone, (255, 255, 255, int(alpha * (0.5 + 0.5 * abs(cmd)))))
        gfx = self.pg.gfxdraw
        for k in (0.55, 0.85):
            ((px, py),) = self._body_points(st, [(side * (r + length * k), w0)])
            rad = max(2, int(length * 0.22 * k * scale))
            gfx.filled_circle(
                surf, *self._pt(px, py), rad, (255, 255, 255, int(60 + 60 * abs(cmd)))
            )

    # -- read-outs -----------------------------------------------------------------------------

    def _text(
        self,
        surf: Any,
        text: str,
        pos: tuple[int, int],
        colour: Any,
        font: Any = None,
        align: str = "left",
    ) -> None:
        img = (font or self._font).render(text, True, colour)
        x, y = pos
        if align == "right":
            x -= img.get_width()
        elif align == "centre":
            x -= img.get_width() // 2
        surf.blit(img, (x, y))

    def _panel(self, surf: Any, rect: tuple[int, int, int, int]) -> None:
        pg = self.pg
        panel = pg.Surface((rect[2], rect[3]), pg.SRCALPHA)
        pg.draw.rect(panel, _PANEL, (0, 0, rect[2], rect[3]), border_radius=6)
        pg.draw.rect(panel, (255, 255, 255, 40), (0, 0, rect[2], rect[3]), 1, border_radius=6)
        surf.blit(panel, rect[:2])

    def _draw_ruler(self, surf: Any) -> None:
        pg = self.pg
        scale, _, bottom = self._cam
        step = _nice_step(scale)
        top_alt = bottom + HEIGHT / scale
        first = math.ceil(max(bottom, 0.0) / step) * step
        pg.draw.line(surf, (255, 255, 255), (4, 0), (4, HEIGHT), 1)
        v = first
        while v <= top_alt:
            y = int(round(self._row(v)))
            pg.draw.line(surf, (255, 255, 255), (4, y), (12, y), 2)
            if 8 < y < HEIGHT - 4:
                self._text(surf, f"{v:.0f}", (14, y - 6), (255, 255, 255), self._font_small)
            half = v + step / 2.0
            if half <= top_alt:
                yh = int(round(self._row(half)))
                pg.draw.line(surf, (255, 255, 255), (4, yh), (8, yh), 1)
            v += step

    def _draw_pad_pointer(self, surf: Any, st: dict[str, float]) -> None:
        px = self._col(0.0)
        if 0 <= px <= WIDTH:
            return
        gfx = self.pg.gfxdraw
        side = 1 if px > WIDTH else -1
        y = HEIGHT - 24
        x = WIDTH - 18 if side > 0 else 60
        tri = [(x + side * 10, y), (x - side * 4, y - 8), (x - side * 4, y + 8)]
        gfx.aapolygon(surf, tri, (244, 196, 40))
        gfx.filled_polygon(surf, tri, (244, 196, 40))
        label = f"pad {abs(st['x']):.0f} m"
        img = self._font.render(label, True, (255, 255, 255))
        tx = x - side * 10 - (img.get_width() if side > 0 else -0)
        tx = tx if side > 0 else x + 14
        surf.blit(img, (tx, y - 7))

    def _grade(self, value: float, limit: float, near: bool) -> tuple[int, int, int]:
        if not near:
            return _VALUE
        if value <= limit:
            return _GOOD
        return _WARN if value <= 2.0 * limit else _BAD

    def _draw_readouts(self, surf: Any, st: dict[str, float]) -> None:
        pg = self.pg
        x0, y0, w = 46, 10, FREE_LEFT - 46
        rows = 9
        self._panel(surf, (x0, y0, w, 20 * (rows if st["time"] >= 0.0 else rows - 1) + 10))
        near = st["altitude"] < 60.0
        tilt = st["pitch"] / _DEG
        lines = [
            ("ALTITUDE", f"{st['altitude']:.1f} m", _VALUE),
            (
                "DESCENT",
                f"{st['speed']:.1f} m/s",
                self._grade(st["speed"], self.soft_speed, near),
            ),
            (
                "LATERAL",
                f"{_signed(st['lateral_speed'])} m/s",
                self._grade(abs(st["lateral_speed"]), self.max_lateral, near),
            ),
            ("TILT", f"{_signed(tilt)}\u00b0", self._grade(abs(tilt), self.max_tilt, near)),
            ("PITCH RATE", f"{_signed(st['pitch_rate'] / _DEG)}\u00b0/s", _VALUE),
            ("THROTTLE", f"{100.0 * st['throttle']:.0f} %", _VALUE),
            ("GIMBAL", f"{_signed(st['gimbal'] / _DEG)}\u00b0", _VALUE),
            ("FUEL", f"{st['fuel']:.0f} kg", _VALUE),
        ]
        if st["time"] >= 0.0:
            lines.append(("TIME", f"{st['time']:.1f} s", _VALUE))
        for i, (label, value, colour) in enumerate(lines):
            y = y0 + 8 + 20 * i
            self._text(surf, label, (x0 + 10, y), _LABEL)
            self._text(surf, value, (x0 + w - 10, y), colour, align="right")
        # bars under throttle and fuel, a centred bar for the gimbal
        bw = 64
        bx = x0 + w - 10 - bw
        for i, frac, colour in (
            (5, min(st["throttle"], 1.0), (255, 160, 40)),
            (7, st["fuel_fraction"], (90, 190, 255)),
        ):
            y = y0 + 8 + 20 * i + 15
            pg.draw.rect(surf, (70, 78, 94), (bx, y, bw, 3))
            pg.draw.rect(surf, colour, (bx, y, int(bw * frac), 3))
        y = y0 + 8 + 20 * 6 + 15
        pg.draw.rect(surf, (90, 96, 110), (bx, y, bw, 3))
        g = 0.0 if self.gimbal_limit <= 0 else max(min(st["gimbal"] / self.gimbal_limit, 1.0), -1.0)
        mid = bx + bw // 2
        x1 = mid + int(g * bw / 2)
        pg.draw.rect(surf, (255, 220, 120), (min(mid, x1), y, max(abs(x1 - mid), 1), 3))

    def _draw_attitude(self, surf: Any, st: dict[str, float]) -> None:
        """A dial: the stage's axis against the vertical, and the thrust line."""
        pg = self.pg
        gfx = pg.gfxdraw
        x0, y0, w, h = WIDTH - 130, 236, 120, 92
        self._panel(surf, (x0, y0, w, h))
        self._text(surf, "ATTITUDE", (x0 + w // 2, y0 + 5), _LABEL, self._font_small, "centre")
        cx, cy, rad = x0 + w // 2, y0 + 54, 30
        gfx.aacircle(surf, cx, cy, rad, (200, 210, 225))
        pg.draw.line(surf, (120, 130, 150), (cx, cy - rad + 2), (cx, cy + rad - 2), 1)
        limit = self.max_tilt * _DEG
        for sgn in (-1, 1):
            a = sgn * limit
            x1 = cx + int(round(rad * math.sin(a)))
            y1 = cy - int(round(rad * math.cos(a)))
            pg.draw.line(surf, _GOOD, (cx, cy), (x1, y1), 1)
        th = st["pitch"]
        c, s = math.cos(th), math.sin(th)
        body = [(-3.0, -20.0), (3.0, -20.0), (3.0, 22.0), (-3.0, 22.0)]
        pts = [(cx + int(round(u * c + w * s)), cy - int(round(-u * s + w * c))) for u, w in body]
        gfx.aapolygon(surf, pts, _WHITE)
        gfx.filled_polygon(surf, pts, _WHITE)
        if st["throttle"] > 0.0:
            a = th + st["gimbal"]
            bx, by = cx - 20 * s, cy + 20 * c
            x2 = bx - 10 * math.sin(a)
            y2 = by + 10 * math.cos(a)
            pg.draw.line(surf, (255, 150, 40), (int(bx), int(by)), (int(x2), int(y2)), 3)

    def _draw_map(self, surf: Any, st: dict[str, float]) -> None:
        pg = self.pg
        w, h = 120, 150
        x0, y0 = WIDTH - w - 10, 10
        self._panel(surf, (x0, y0, w, h))
        h_top = max(self.initial_altitude, max(p[1] for p in self._track)) * 1.05
        x_half = max(
            self._map_range,
            250.0,
            1.25 * max(abs(p[0]) for p in self._track),
            0.25 * h_top,
        )
        self._map_range = x_half
        inner = (x0 + 8, y0 + 18, w - 16, h - 28)

        def to_map(px: float, py: float) -> tuple[int, int]:
            u = inner[0] + (px / x_half * 0.5 + 0.5) * inner[2]
            v = inner[1] + inner[3] * (1.0 - py / h_top)
            return int(round(u)), int(round(v))

        self._text(surf, f"{h_top:.0f} m", (x0 + 8, y0 + 4), _LABEL, self._font_small)
        gy = inner[1] + inner[3]
        pg.draw.line(surf, (150, 160, 120), (inner[0], gy), (inner[0] + inner[2], gy), 2)
        pad = to_map(0.0, 0.0)
        pad_w = max(3, int(self.pad_radius / x_half * 0.5 * inner[2]))
        pg.draw.line(surf, (244, 196, 40), (pad[0] - pad_w, gy), (pad[0] + pad_w, gy), 3)
        pts = [to_map(px, py) for px, py in self._track]
        if len(pts) >= 2:
            pg.draw.aalines(surf, (255, 255, 255), False, pts)
        cx, cy = to_map(st["x"], max(st["altitude"], 0.0))
        gfx = pg.gfxdraw
        gfx.filled_circle(surf, cx, cy, 3, (255, 160, 40))
        gfx.aacircle(surf, cx, cy, 3, (255, 255, 255))

    def _draw_wind(self, surf: Any, st: dict[str, float]) -> None:
        pg = self.pg
        gfx = pg.gfxdraw
        w, h = 120, 60
        x0, y0 = WIDTH - w - 10, 168
        self._panel(surf, (x0, y0, w, h))
        self._text(surf, "WIND", (x0 + 8, y0 + 5), _LABEL, self._font_small)
        total = st["wind"] + st["gust"]
        self._text(
            surf,
            f"{_signed(total)} m/s",
            (x0 + w - 8, y0 + 4),
            _VALUE,
            self._font_small,
            align="right",
        )
        self._text(
            surf,
            f"steady {_signed(st['wind'])}  gust {_signed(st['gust'])}",
            (x0 + 8, y0 + h - 15),
            _LABEL,
            self._font_small,
        )
        cy = y0 + 30
        cx = x0 + w // 2
        pg.draw.line(surf, (90, 96, 110), (x0 + 10, cy), (x0 + w - 10, cy), 1)
        pg.draw.line(surf, (90, 96, 110), (cx, cy - 5), (cx, cy + 5), 1)
        for value, colour, thick in ((st["wind"], (120, 200, 255), 5), (total, (255, 255, 255), 2)):
            length = max(min(value / 10.0, 1.0), -1.0) * (w / 2 - 14)
            if abs(length) < 2:
                continue
            tip = cx + length
            sgn = 1 if length > 0 else -1
            pg.draw.line(surf, colour, (cx, cy), (int(tip - sgn * 5), cy), thick)
            tri = [(int(tip), cy), (int(tip - sgn * 8), cy - 5), (int(tip - sgn * 8), cy + 5)]
            gfx.aapolygon(surf, tri, colour)
            gfx.filled_polygon(surf, tri, colour)

    def _draw_touchdown(self, surf: Any, st: dict[str, float]) -> None:
        speed = st["landing_speed"]
        if speed < 0.0:
            return
        lateral, miss, tilt = st["landing_lateral_speed"], st["landing_miss"], st["landing_tilt"]
        ok = speed <= self.soft_speed
        parts = [f"down {speed:.2f} m/s"]
        if lateral >= 0.0:
            ok = ok and lateral <= self.max_lateral
            parts.append(f"across {lateral:.2f} m/s")
        if miss >= 0.0:
            ok = ok and miss <= self.pad_radius
            parts.append(f"off centre {miss:.1f} m")
        if tilt >= 0.0:
            ok = ok and tilt <= self.max_tilt
            parts.append(f"tilt {tilt:.1f}\u00b0")
        w, x0, y0 = 120, WIDTH - 130, 336
        self._panel(surf, (x0, y0, w, 24 + 17 * len(parts)))
        title = "TOUCHDOWN" if ok else "OUT OF LIMITS"
        self._text(surf, title, (x0 + w // 2, y0 + 6), _GOOD if ok else _BAD, align="centre")
        for i, line in enumerate(parts):
            self._text(surf, line, (x0 + 8, y0 + 26 + 17 * i), _VALUE, self._font_small)

    # -- window --------------------------------------------------------------------------------

    def _show(self, frame: Any) -> None:
        pg = self.pg
        if self._screen is None:
            pg.display.init()
            pg.display.set_caption("SoftLandingPlanar")
            self._screen = pg.display.set_mode((WIDTH, HEIGHT))
            self._clock = pg.time.Clock()
        self._screen.blit(frame, (0, 0))
        pg.event.pump()
        pg.display.flip()
        self._clock.tick(FPS)


__all__ = ["HEIGHT", "WIDTH", "PlanarRenderer", "camera"]

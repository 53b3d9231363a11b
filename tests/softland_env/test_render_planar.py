"""The planar renderer on synthetic state rows (the slot layout passed in, as a family does)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("pygame")

from softland_env.planar.render import HEIGHT, WIDTH, PlanarRenderer, camera

SLOTS = {
    "x": 0,
    "altitude": 1,
    "lateral_speed": 2,
    "speed": 3,
    "pitch": 4,
    "pitch_rate": 5,
    "mass": 6,
    "flow": 7,
    "gimbal": 8,
    "time": 9,
    "fuel_used": 10,
    "landing_speed": 16,
    "rcs_impulse": 23,
    "gust_x": 27,
    "landing_lateral_speed": 29,
    "landing_miss": 30,
    "landing_tilt": 31,
}
WIND = 7
PARAMS = SimpleNamespace(
    pad_radius=10.0,
    max_flow=325.0,
    initial_altitude=2000.0,
    initial_mass=20000.0,
    dry_mass=15000.0,
    gimbal_limit=5.0,
)


def state(altitude=80.0, x=3.0, tilt_deg=0.0, flow=0.0, gimbal_deg=0.0, time=12.0):
    row = np.zeros(40)
    row[16] = row[29:33] = -1.0  # not landed
    row[0], row[1], row[3] = x, altitude, 15.0
    row[4] = math.radians(tilt_deg)
    row[6] = 16500.0
    row[7] = flow
    row[8] = math.radians(gimbal_deg)
    row[9] = time
    return row


def physical(wind=3.0):
    row = np.zeros(12)
    row[WIND] = wind
    return row


def draw(row, renderer=None):
    r = renderer or PlanarRenderer(PARAMS, slots=SLOTS, wind_index=WIND)
    try:
        return r.draw(row, None, physical())
    finally:
        r.close()


def flame_pixels(img):
    """Orange-to-yellow pixels: red high, blue low (the sky and the stage have none; the windsock,
    the pad's ring and the read-outs' bars have a few, the same with and without a flame)."""
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return int(np.count_nonzero((r > 220) & (g > 90) & (b < 120) & (r - b > 130)))


def test_picture_is_rgb_of_the_renderer_size():
    img = draw(state())
    assert img.shape == (HEIGHT, WIDTH, 3)
    assert img.dtype == np.uint8
    assert img.std() > 10  # not a blank frame


def test_tilt_changes_the_picture():
    upright = draw(state(tilt_deg=0.0))
    tilted = draw(state(tilt_deg=12.0))
    assert np.count_nonzero(np.any(upright != tilted, axis=-1)) > 500


def test_throttle_lights_the_flame_and_lengthens_it():
    off = flame_pixels(draw(state(flow=0.0)))
    low = flame_pixels(draw(state(flow=0.6 * PARAMS.max_flow)))
    full = flame_pixels(draw(state(flow=PARAMS.max_flow)))
    assert low > off + 200
    assert full > low


def test_gimbal_turns_the_flame():
    left = draw(state(flow=PARAMS.max_flow, gimbal_deg=-5.0))
    right = draw(state(flow=PARAMS.max_flow, gimbal_deg=5.0))
    cols = np.arange(WIDTH)

    def flame_centre(img):
        r, g, b = (img[..., k].astype(int) for k in range(3))
        mask = (r > 220) & (g > 90) & (b < 120) & (r - b > 130)
        lower = mask[HEIGHT // 2 :]  # the plume's far end, below the stage
        return float((lower.sum(axis=0) * cols).sum() / max(lower.sum(), 1))

    # a positive gimbal tilts the thrust toward +x: the plume leaves toward -x
    assert flame_centre(right) < flame_centre(left)


def test_drawing_is_deterministic():
    row = state(altitude=300.0, tilt_deg=-4.0, flow=280.0, gimbal_deg=2.0)
    a = draw(row)
    b = draw(row)
    np.testing.assert_array_equal(a, b)
    # the same renderer twice on one row gives the same picture too
    r = PlanarRenderer(PARAMS, slots=SLOTS, wind_index=WIND)
    np.testing.assert_array_equal(r.draw(row, None, physical()), r.draw(row, None, physical()))
    r.close()


def test_touchdown_and_high_altitude_rows_draw():
    landed = state(altitude=0.0, flow=0.0, time=14.0)
    landed[16], landed[29], landed[30], landed[31] = 1.1, 0.3, 2.0, 1.0
    assert draw(landed).shape == (HEIGHT, WIDTH, 3)
    assert draw(state(altitude=2000.0, x=-400.0, tilt_deg=20.0)).shape == (HEIGHT, WIDTH, 3)


def test_wind_from_the_physical_row_and_the_gust_show():
    row = state()
    calm = PlanarRenderer(PARAMS, slots=SLOTS, wind_index=WIND).draw(row, None, physical(0.0))
    windy = PlanarRenderer(PARAMS, slots=SLOTS, wind_index=WIND).draw(row, None, physical(8.0))
    assert np.any(calm != windy)


def test_thruster_puffs_show_when_commanded():
    row = state(altitude=40.0)
    r = PlanarRenderer(PARAMS, slots=SLOTS, wind_index=WIND)
    quiet = r.draw(row, None, physical(), thrusters=0.0)
    firing = r.draw(row, None, physical(), thrusters=1.0)
    assert np.count_nonzero(np.any(quiet != firing, axis=-1)) > 30


def test_missing_slots_are_refused():
    with pytest.raises(ValueError, match="gimbal"):
        PlanarRenderer(PARAMS, slots={k: v for k, v in SLOTS.items() if k != "gimbal"})


def test_camera_is_continuous_and_zooms_in_near_the_ground():
    hs = np.linspace(0.0, 2500.0, 5001)
    cams = np.array([camera(0.0, h) for h in hs])
    assert cams[0, 0] > 3.0 * cams[-1, 0]  # px/m at touchdown against high up
    assert np.max(np.abs(np.diff(cams[:, 2]))) < 5.0  # the bottom row's altitude moves smoothly
    # the ground is in view at touchdown
    scale, _, bottom = camera(0.0, 0.0)
    assert bottom < 0.0

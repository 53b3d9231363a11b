"""Headless rendering of a SoftLanding state: numpy only for ``rgb_array``, pygame for ``human``."""

from __future__ import annotations

from typing import Any

import numpy as np

from softland_env import transition as tr
from softland_env.params import EnvParams

WIDTH, HEIGHT = 360, 480
GROUND = 440  # pixel row of the pad

# 3x5 bitmap digits, for the altitude and speed read-outs.
_GLYPHS = {
    "0": "111101101101111",
    "1": "010110010010111",
    "2": "111001111100111",
    "3": "111001111001111",
    "4": "101101111001001",
    "5": "111100111001111",
    "6": "111100111101111",
    "7": "111001001001001",
    "8": "111101111101111",
    "9": "111101111001111",
    ".": "000000000000010",
    "-": "000000111000000",
    "m": "000000111111101",
    "s": "000011010110000",
    "/": "001001010100100",
    " ": "000000000000000",
}


def _text(
    img: np.ndarray, x: int, y: int, text: str, color: tuple[int, int, int], scale: int = 3
) -> None:
    for ch in text:
        glyph = _GLYPHS.get(ch, _GLYPHS[" "])
        for idx, bit in enumerate(glyph):
            if bit == "1":
                r, c = divmod(idx, 3)
                img[y + r * scale : y + (r + 1) * scale, x + c * scale : x + (c + 1) * scale] = (
                    color
                )
        x += 4 * scale


class Renderer:
    """Draws the stage, its flame, the ground, and altitude/speed gauges with read-outs."""

    def __init__(self, stage: EnvParams, human: bool = False) -> None:
        self.stage = stage
        self.human = human
        self._screen: Any = None  # pygame's display surface, once shown
        self._clock: Any = None
        sky = np.linspace(0, 1, HEIGHT)[:, None]
        self._background = np.zeros((HEIGHT, WIDTH, 3), dtype=np.uint8)
        self._background[..., 0] = (90 + 80 * sky).astype(np.uint8)
        self._background[..., 1] = (140 + 70 * sky).astype(np.uint8)
        self._background[..., 2] = (220 - 10 * sky).astype(np.uint8)
        self._background[GROUND:] = (70, 80, 60)
        self._background[GROUND - 4 : GROUND, 120:240] = (60, 60, 60)  # landing pad

    def draw(
        self, state: np.ndarray, cfg: np.ndarray, physical: np.ndarray | None = None
    ) -> np.ndarray | None:
        img = self._background.copy()
        h = float(state[tr.S_ALTITUDE])
        v = float(state[tr.S_SPEED])
        throttle = float(state[tr.S_FLOW]) / float(cfg[tr.C_MAX_FLOW])
        frac = min(max(h / self.stage.initial_altitude, 0.0), 1.0)
        bottom = int(GROUND - 4 - frac * (GROUND - 120))
        top = bottom - 70
        img[max(top, 0) : bottom, 170:190] = (235, 235, 235)  # the stage
        img[max(top, 0) : max(top + 6, 0), 170:190] = (40, 40, 40)  # interstage
        img[bottom - 4 : bottom, 160:200] = (50, 50, 50)  # legs
        if throttle > 0:
            flame = int(20 + 60 * throttle)
            f0, f1 = bottom, min(bottom + flame, HEIGHT)
            img[f0:f1, 174:186] = (255, 160, 30)
            img[f0 : min(f0 + flame // 2, HEIGHT), 177:183] = (255, 240, 120)
        # gauges: altitude (left, blue) and speed (right, red; full at 200 m/s)
        img[40:420, 20:32] = (230, 230, 230)
        img[int(420 - 380 * frac) : 420, 20:32] = (40, 80, 200)
        vf = min(max(v / 200.0, 0.0), 1.0)
        img[40:420, 328:340] = (230, 230, 230)
        img[int(420 - 380 * vf) : 420, 328:340] = (200, 50, 40)
        _text(img, 40, 12, f"{h:7.1f} m", (20, 20, 60))
        _text(img, 190, 12, f"{v:6.1f} m/s", (120, 20, 20))
        if not self.human:
            return img
        self._show(img)
        return None

    def _show(self, img: np.ndarray) -> None:
        try:
            import pygame
        except ImportError as exc:  # pragma: no cover - depends on the machine
            from gymnasium.error import DependencyNotInstalled

            raise DependencyNotInstalled(
                'render_mode="human" needs pygame: pip install pygame'
            ) from exc
        if self._screen is None:
            pygame.init()
            pygame.display.init()
            self._screen = pygame.display.set_mode((WIDTH, HEIGHT))
            self._clock = pygame.time.Clock()
        surf = pygame.surfarray.make_surface(np.transpose(img, (1, 0, 2)))
        self._screen.blit(surf, (0, 0))
        pygame.event.pump()
        pygame.display.flip()
        self._clock.tick(25)

    def close(self) -> None:
        if self._screen is not None:
            import pygame

            pygame.display.quit()
            pygame.quit()
            self._screen = None

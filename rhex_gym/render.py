"""pygame rendering of the Biped RHex on its track (imported only when rendering).

Each ground has its own look: the paper's compliant grounds a brown shaded by stiffness
(darker is stiffer), sand a speckled tan, mud a dark wet brown, slippery ground a pale blue
glaze; footprints in penetrable ground are drawn at their depth. An overlay gives x, speed,
the ground under the body, the gait and, under the terrain-label wrapper, its label.
"""

from __future__ import annotations

import math
import os

import numpy as np

try:
    import pygame
except ImportError as e:  # pragma: no cover - depends on the install
    raise ImportError('rendering needs pygame-ce: pip install "rhex_gym[render]"') from e

from .world.grounds import ground_name

WIDTH, HEIGHT = 640, 360  # [px]
SCALE = 800.0  # [px/m]
GROUND_Y = 260  # screen row of the surface y = 0 [px]
SKY = (235, 240, 245)
BODY = (200, 60, 40)
LEG = (40, 40, 40)
FOOT = (30, 90, 200)
HOLD = (230, 160, 0)
TEXT = (20, 20, 20)
SAND = (222, 196, 140)
SAND_GRAIN = (170, 140, 90)
MUD = (92, 64, 40)
MUD_SHEEN = (120, 92, 64)
ICE = (205, 232, 250)
ICE_GLAZE = (255, 255, 255)


def stiffness_shade(k: float) -> tuple[int, int, int]:
    """Darker for stiffer ground, on a log scale from 1e3 (light) to 1e6 N/m (dark)."""
    s = min(1.0, max(0.0, (math.log10(max(k, 1.0)) - 3.0) / 3.0))
    return (int(200 - 150 * s), int(170 - 110 * s), int(120 - 80 * s))


def ground_look(seg) -> tuple[tuple[int, int, int], str]:
    """(fill colour, texture: "sand", "mud", "ice" or "") of a segment."""
    if seg.bearing is not None:
        return (MUD, "mud") if seg.viscosity > 0 else (SAND, "sand")
    if seg.friction is not None:
        return ICE, "ice"
    return stiffness_shade(seg.stiffness), ""


def segment_label(seg) -> str:
    name = ground_name(seg)
    return name if name != "custom" else f"{seg.stiffness / 1000:.0f} kN/m"


class Renderer:
    def __init__(self, mode: str, fps: int):
        self.mode, self.fps = mode, fps
        if mode == "human":
            pygame.display.init()
            self.screen = pygame.display.set_mode((WIDTH, HEIGHT))
            pygame.display.set_caption("rhex_gym BipedRHex-v2")
            self.clock = pygame.time.Clock()
        else:
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
            self.screen = pygame.Surface((WIDTH, HEIGHT))
            self.clock = None
        pygame.font.init()
        self.font = pygame.font.Font(None, 20)

    def _text(self, text: str, pos: tuple[int, int]) -> None:
        self.screen.blit(self.font.render(text, True, TEXT), pos)

    def _ground(self, track, cam_x: float, to_px) -> None:
        surf = self.screen
        x_lo, x_hi = cam_x - WIDTH / (2 * SCALE), cam_x + WIDTH / (2 * SCALE)
        for start, end, seg in zip(track.starts, track.ends, track.segments, strict=True):
            if end < x_lo or start > x_hi:
                continue
            left, _ = to_px(max(start, x_lo), 0.0)
            right, _ = to_px(min(end, x_hi), 0.0)
            colour, texture = ground_look(seg)
            pygame.draw.rect(surf, colour, (left, GROUND_Y, right - left + 1, HEIGHT - GROUND_Y))
            if texture == "sand":  # grains fixed to the ground, so they scroll with it
                for gx in range(int(math.floor(max(start, x_lo) / 0.02)),
                                int(math.ceil(min(end, x_hi) / 0.02))):
                    px, _ = to_px(gx * 0.02, 0.0)
                    for row in range(3):
                        py = GROUND_Y + 8 + 22 * row + (gx * 7 + row * 5) % 11
                        pygame.draw.circle(surf, SAND_GRAIN, (px, py), 2)
            elif texture == "mud":
                for gx in range(int(math.floor(max(start, x_lo) / 0.05)),
                                int(math.ceil(min(end, x_hi) / 0.05))):
                    px, _ = to_px(gx * 0.05, 0.0)
                    pygame.draw.line(surf, MUD_SHEEN, (px, GROUND_Y + 14), (px + 18, GROUND_Y + 14))
            elif texture == "ice":
                pygame.draw.rect(surf, ICE_GLAZE, (left, GROUND_Y, right - left + 1, 5))
            if start >= x_lo:  # a boundary: the name of the ground that starts here
                self._text(segment_label(seg), (left + 3, GROUND_Y + 70))
                pygame.draw.line(surf, (60, 60, 60), (left, GROUND_Y), (left, HEIGHT), 1)
        for x in range(math.ceil(x_lo), math.floor(x_hi) + 1):  # 1 m ticks
            px, _ = to_px(float(x), 0.0)
            pygame.draw.line(surf, (90, 90, 90), (px, GROUND_Y), (px, GROUND_Y + 8), 1)

    def draw(self, env) -> np.ndarray | None:
        sim, track = env.sim, env.track
        surf = self.screen
        surf.fill(SKY)
        cam_x = sim.body_x() if sim is not None else 0.0
        if not math.isfinite(cam_x):
            cam_x = 0.0

        def to_px(x: float, y: float) -> tuple[int, int]:
            return int(WIDTH / 2 + (x - cam_x) * SCALE), int(GROUND_Y - y * SCALE)

        if track is not None:
            self._ground(track, cam_x, to_px)
        if sim is not None:
            st = sim.state()
            if np.all(np.isfinite(st.body)) and np.all(np.isfinite(st.feet)):
                hip = to_px(st.body[0], st.body[1])
                for foot, contact in zip(st.feet, sim.contacts, strict=True):
                    depth = getattr(contact, "footprint", 0.0)
                    if contact.in_contact and depth < 0.0:  # the footprint, at its depth
                        hx, hy = to_px(contact.hold_x, depth)
                        pygame.draw.rect(surf, (60, 45, 30), (hx - 6, GROUND_Y, 12, hy - GROUND_Y))
                    fp = to_px(foot[0], foot[1])
                    pygame.draw.line(surf, LEG, hip, fp, 4)
                    pygame.draw.circle(surf, FOOT, fp, 5)
                    if contact.in_contact:
                        hx, _ = to_px(contact.hold_x, 0.0)
                        pygame.draw.polygon(surf, HOLD, [(hx, GROUND_Y), (hx - 5, GROUND_Y + 8),
                                                         (hx + 5, GROUND_Y + 8)])
                pygame.draw.circle(surf, BODY, hip, 14)
                self._overlay(env, st, track)
        if self.mode == "human":
            pygame.event.pump()
            pygame.display.flip()
            self.clock.tick(self.fps)
            return None
        return np.transpose(pygame.surfarray.array3d(surf), (1, 0, 2)).copy()

    def _overlay(self, env, st, track) -> None:
        lines = [f"x {st.body[0]:.2f} m   speed {st.body[2]:.2f} m/s"]
        if track is not None:
            lines.append(f"ground: {segment_label(track.segment_at(st.body[0]))}")
        gait = getattr(env, "_frame_gait", None)
        names = getattr(env, "gait_names", ())
        if gait is not None:
            lib = dict(getattr(env, "gait_library", ()))
            name = next((n for n in names if lib.get(n) == gait), "custom")
            lines.append(f"gait: {name} ({gait.period:.2f} s, duty {gait.duty:.2f}, "
                         f"sweep {gait.sweep:.2f})")
        label = getattr(env, "render_label", None)
        if label is not None:
            lines.append(f"label: {label or 'none yet'}")
        for k, text in enumerate(lines):
            self._text(text, (8, 8 + 18 * k))

    def close(self) -> None:
        if self.mode == "human":
            pygame.display.quit()

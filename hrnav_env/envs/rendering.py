"""Pygame renderer of ``HRCrossing-v0``: floor, agents, predicted paths, crossing and risk.

:class:`Renderer` draws one frame from a plain ``state`` dict (built by the environment)
either off-screen (``"rgb_array"``: returns an ``(size, size, 3)`` ``uint8`` array, works
headless) or into a window (``"human"``: ticks a clock at ``fps``, returns ``None``).

``pygame`` is imported only when a :class:`Renderer` is constructed, so the environment
itself does not depend on it (``pip install hrnav[render]``).

The frame shows, in world metres mapped to the screen with y up:

* the floor (a 1 m grid) and its walls;
* the robot (blue disc, heading hand, velocity arrow of 1 s of travel) and its goal
  (flag with the dashed goal-tolerance circle);
* the pedestrian (vermillion disc, heading hand, speed arrow), the faint personal-space
  circle of radius ``discomfort_radius`` around it, its goal (a cross) and, when tracked,
  the estimated pose (hollow outline);
* recent trails of both agents;
* both predicted straight paths: dashed rays of :data:`RAY_LENGTH` m along the robot's
  heading and the pedestrian's *estimated* heading (true heading when untracked); an
  optional ``robot_estimate`` entry ``{x, y, theta}`` (odometry) moves the robot's ray
  to the pose the crossing estimate was computed from;
* the crossing-point mean with its 1-sigma and 2-sigma covariance ellipses;
* a vertical risk gauge (green to vermillion, with the value), a shield indicator
  (amber ring around the robot and ``SHIELD v a→b`` tag), a red border on collision and
  a HUD with time and step.

The colours follow the Okabe-Ito colour-blind-safe palette.

Pure helpers (:func:`fit_view`, :func:`world_to_screen`, :func:`screen_to_world`,
:func:`covariance_ellipse`, :func:`clip_segment`, :func:`clip_polygon`,
:func:`risk_color`) do not need pygame and are unit-tested on their own.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

Point = tuple[float, float]
Segment = tuple[Point, Point]
Color = tuple[int, int, int]

RENDER_MODES = ("human", "rgb_array")
MISSING_PYGAME = "rendering needs pygame: pip install hrnav[render]"

#: Length of the dashed predicted-path rays (m).
RAY_LENGTH = 15.0
#: Points per covariance-ellipse polygon.
ELLIPSE_POINTS = 48

# --- Okabe-Ito palette -------------------------------------------------------------------
BLUE: Color = (0, 114, 178)
VERMILLION: Color = (213, 94, 0)
ORANGE: Color = (230, 159, 0)
GREEN: Color = (0, 158, 115)
YELLOW: Color = (240, 228, 66)
PURPLE: Color = (204, 121, 167)
SKY: Color = (86, 180, 233)
BLACK: Color = (20, 20, 20)
WHITE: Color = (255, 255, 255)

CANVAS_BG: Color = (238, 238, 235)
OUTSIDE_BG: Color = (226, 226, 222)
FLOOR_BG: Color = (252, 252, 249)
GRID: Color = (222, 222, 218)
GRID_OUTSIDE: Color = (212, 212, 208)
WALL: Color = (70, 70, 75)
TEXT: Color = (30, 30, 34)
TEXT_DIM: Color = (95, 95, 100)
ELLIPSE_EDGE: Color = (140, 55, 110)
MEAN_MARK: Color = (75, 20, 60)
COLLISION_RED: Color = (200, 30, 30)

#: Risk colour ramp: bluish green (0) -> yellow (0.5) -> vermillion (1).
_RISK_STOPS: tuple[tuple[float, Color], ...] = ((0.0, GREEN), (0.5, YELLOW), (1.0, VERMILLION))


# --- pure helpers ---------------------------------------------------------------------------
@dataclass(frozen=True)
class View:
    """Uniform world-to-screen map: ``sx = ox + scale * x``, ``sy = oy - scale * y``.

    ``scale`` is in pixels per metre; ``(ox, oy)`` is the screen position of the world
    origin. The y axis is flipped (world y up, screen y down).
    """

    scale: float
    ox: float
    oy: float


def fit_view(extent: Sequence[float], rect: Sequence[float]) -> View:
    """Fit the world rectangle ``extent = (x_min, y_min, x_max, y_max)`` (m) into the screen
    rectangle ``rect = (left, top, width, height)`` (px), keeping the aspect ratio and
    centring it; returns the :class:`View`.
    """
    x0, y0, x1, y1 = (float(v) for v in extent)
    left, top, w, h = (float(v) for v in rect)
    if not (x1 > x0 and y1 > y0):
        raise ValueError(f"extent must have x_max > x_min and y_max > y_min; got {extent!r}")
    if not (w > 0 and h > 0):
        raise ValueError(f"rect must have a positive width and height; got {rect!r}")
    scale = min(w / (x1 - x0), h / (y1 - y0))
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    return View(scale=scale, ox=left + 0.5 * w - scale * cx, oy=top + 0.5 * h + scale * cy)


def world_to_screen(x: float, y: float, view: View) -> Point:
    """Screen pixel coordinates (floats) of the world point ``(x, y)`` (m)."""
    return (view.ox + view.scale * x, view.oy - view.scale * y)


def screen_to_world(sx: float, sy: float, view: View) -> Point:
    """Inverse of :func:`world_to_screen`."""
    return ((sx - view.ox) / view.scale, (view.oy - sy) / view.scale)


def covariance_ellipse(
    mean: Sequence[float],
    cov: Sequence[Sequence[float]] | np.ndarray,
    n_sigma: float = 1.0,
    n_points: int = ELLIPSE_POINTS,
) -> list[Point]:
    """``n_points`` points on the ``n_sigma`` ellipse of a 2-D Gaussian ``N(mean, cov)``.

    The points satisfy ``(p - m)^T cov^-1 (p - m) = n_sigma^2`` (for an invertible ``cov``):
    with ``cov = V diag(l) V^T``, ``p = m + n_sigma V diag(sqrt(l)) (cos t, sin t)``. The
    covariance is symmetrised and negative eigenvalues (round-off) are clipped to zero,
    so a singular ``cov`` gives a segment and a zero ``cov`` gives ``n_points`` copies of
    the mean. Raises ``ValueError`` on non-finite input, a wrong shape, ``n_sigma < 0`` or
    ``n_points < 3``.
    """
    m = np.asarray(mean, dtype=float).reshape(-1)
    c = np.asarray(cov, dtype=float)
    if m.shape != (2,) or c.shape != (2, 2):
        raise ValueError(f"mean must have 2 entries and cov be 2x2; got {m.shape}, {c.shape}")
    if not (np.all(np.isfinite(m)) and np.all(np.isfinite(c))):
        raise ValueError("mean and cov must be finite")
    if not (math.isfinite(n_sigma) and n_sigma >= 0):
        raise ValueError(f"n_sigma must be a finite number >= 0; got {n_sigma!r}")
    if int(n_points) != n_points or n_points < 3:
        raise ValueError(f"n_points must be an integer >= 3; got {n_points!r}")
    c = 0.5 * (c + c.T)
    lam, vec = np.linalg.eigh(c)
    axes = vec * (n_sigma * np.sqrt(np.clip(lam, 0.0, None)))  # columns: semi-axis vectors
    t = np.linspace(0.0, 2.0 * np.pi, int(n_points), endpoint=False)
    pts = m[:, None] + axes @ np.vstack((np.cos(t), np.sin(t)))
    return [(float(px), float(py)) for px, py in pts.T]


def clip_segment(p0: Point, p1: Point, rect: Sequence[float]) -> Segment | None:
    """Clip the segment ``p0 -> p1`` to ``rect = (x_min, y_min, x_max, y_max)``
    (Liang-Barsky); ``None`` when it lies entirely outside.
    """
    x0, y0 = p0
    dx, dy = p1[0] - x0, p1[1] - y0
    xmin, ymin, xmax, ymax = rect
    t0, t1 = 0.0, 1.0
    for p, q in ((-dx, x0 - xmin), (dx, xmax - x0), (-dy, y0 - ymin), (dy, ymax - y0)):
        if p == 0.0:
            if q < 0.0:
                return None
            continue
        r = q / p
        if p < 0.0:
            if r > t1:
                return None
            t0 = max(t0, r)
        else:
            if r < t0:
                return None
            t1 = min(t1, r)
    return (x0 + t0 * dx, y0 + t0 * dy), (x0 + t1 * dx, y0 + t1 * dy)


def clip_polygon(points: Sequence[Point], rect: Sequence[float]) -> list[Point]:
    """Clip a closed polygon to ``rect = (x_min, y_min, x_max, y_max)``
    (Sutherland-Hodgman); may return fewer than 3 points when nothing is inside.
    """
    xmin, ymin, xmax, ymax = rect
    out = [(float(x), float(y)) for x, y in points]
    for axis, bound, keep_below in ((0, xmin, False), (0, xmax, True),
                                    (1, ymin, False), (1, ymax, True)):
        if not out:
            break
        src, out = out, []

        def inside(p, axis=axis, bound=bound, keep_below=keep_below):
            return p[axis] <= bound if keep_below else p[axis] >= bound

        prev = src[-1]
        for cur in src:
            cin, pin = inside(cur), inside(prev)
            if cin != pin:
                t = (bound - prev[axis]) / (cur[axis] - prev[axis])
                out.append((prev[0] + t * (cur[0] - prev[0]), prev[1] + t * (cur[1] - prev[1])))
            if cin:
                out.append(cur)
            prev = cur
    return out


def _lerp_color(a: Sequence[int], b: Sequence[int], t: float) -> Color:
    t = min(1.0, max(0.0, t))
    return (round(a[0] + (b[0] - a[0]) * t), round(a[1] + (b[1] - a[1]) * t),
            round(a[2] + (b[2] - a[2]) * t))


def risk_color(risk: float) -> Color:
    """Colour of a risk in [0, 1] on the green -> yellow -> vermillion ramp (clipped)."""
    r = float(risk)
    if not math.isfinite(r):
        r = 1.0
    r = min(1.0, max(0.0, r))
    for (r0, c0), (r1, c1) in itertools.pairwise(_RISK_STOPS):
        if r <= r1:
            return _lerp_color(c0, c1, (r - r0) / (r1 - r0))
    return _RISK_STOPS[-1][1]


def _finite(*values: Any) -> bool:
    try:
        return all(math.isfinite(float(v)) for v in values)
    except (TypeError, ValueError):
        return False


def _pedestrian_layers(st: dict) -> list[dict]:
    """The pedestrians of a state: its ``pedestrians`` list (HRCrowd-v0: dicts with
    ``pedestrian``, ``goal``, ``estimate``, ``crossing``, ``risk``, ``trail``) or the one
    pedestrian of the flat HRCrossing-v0 keys."""
    if st.get("pedestrians") is not None:
        return list(st["pedestrians"])
    return [{"pedestrian": st["pedestrian"], "goal": st.get("pedestrian_goal"),
             "estimate": st.get("pedestrian_estimate"), "crossing": st.get("crossing"),
             "trail": st.get("trail_pedestrian")}]


def _pose(d: dict | None, heading_key: str) -> tuple[float, float, float] | None:
    """``(x, y, heading)`` of a state entry such as ``robot_estimate``, or None if it is
    missing or not finite."""
    if d is None:
        return None
    pose = (d.get("x"), d.get("y"), d.get(heading_key))
    return tuple(float(v) for v in pose) if _finite(*pose) else None


# --- renderer -------------------------------------------------------------------------------
class Renderer:
    """Draws ``HRCrossing-v0`` states with pygame.

    Parameters
    ----------
    render_mode : str
        ``"rgb_array"`` (off-screen surface, no display needed; :meth:`render` returns an
        ``(size, size, 3)`` ``uint8`` array) or ``"human"`` (a window; :meth:`render` ticks
        the clock at ``fps`` and returns ``None``).
    bounds : (x_min, y_min, x_max, y_max)
        Floor rectangle (m).
    walls : list of ((x0, y0), (x1, y1))
        Wall segments (m).
    fps : float
        Frame rate of ``"human"`` mode (> 0).
    size : int
        Side of the square canvas (px), >= 200.

    Raises ``gymnasium.error.DependencyNotInstalled`` (an ``ImportError`` when gymnasium is
    absent) if pygame is missing.
    """

    def __init__(
        self,
        render_mode: str,
        bounds: tuple[float, float, float, float],
        walls: list[Segment],
        fps: float,
        size: int = 600,
    ):
        if render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES}; got {render_mode!r}")
        if len(bounds) != 4 or not _finite(*bounds):
            raise ValueError(f"bounds must be 4 finite numbers (m); got {bounds!r}")
        bx0, by0, bx1, by1 = (float(v) for v in bounds)
        if not (bx1 > bx0 and by1 > by0):
            raise ValueError(f"bounds must have x_max > x_min and y_max > y_min; got {bounds!r}")
        if not (_finite(fps) and float(fps) > 0):
            raise ValueError(f"fps must be a finite number > 0; got {fps!r}")
        if isinstance(size, bool) or int(size) != size or size < 200:
            raise ValueError(f"size must be an integer >= 200 (px); got {size!r}")
        self.render_mode = render_mode
        self.bounds = (bx0, by0, bx1, by1)
        self.walls: list[Segment] = [
            ((float(a[0]), float(a[1])), (float(b[0]), float(b[1]))) for a, b in walls
        ]
        self.fps = float(fps)
        self.size = int(size)

        if render_mode == "rgb_array" and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        ):
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        try:
            import pygame
            import pygame.gfxdraw
        except ImportError as exc:
            try:
                from gymnasium.error import DependencyNotInstalled
            except ImportError:  # pragma: no cover - gymnasium is a hard dependency
                raise ImportError(MISSING_PYGAME) from exc
            raise DependencyNotInstalled(MISSING_PYGAME) from exc
        self._pg = pygame
        self._gfx = pygame.gfxdraw
        self._closed = False
        self._window = None
        self._clock = None

        s = self.size
        self._pad = max(8, round(0.022 * s))
        self._top_h = max(24, round(0.055 * s))
        self._panel_w = max(80, round(0.17 * s))
        world_w = s - 2 * self._pad - self._panel_w
        world_h = s - self._top_h - self._pad
        self._world_rect = pygame.Rect(self._pad, self._top_h, world_w, world_h)
        self._panel_rect = pygame.Rect(
            self._world_rect.right + self._pad, self._top_h,
            s - self._world_rect.right - 2 * self._pad, world_h,
        )
        self.view = fit_view(self._world_extent(), tuple(self._world_rect))
        sx0, sy1 = screen_to_world(self._world_rect.left, self._world_rect.top, self.view)
        sx1, sy0 = screen_to_world(self._world_rect.right, self._world_rect.bottom, self.view)
        self._visible = (sx0, sy0, sx1, sy1)  # world rectangle shown on screen (m)
        c = 4.0
        self._canvas_clip = (-c, -c, s + c, s + c)

        self._init_fonts()
        self._surface = pygame.Surface((s, s))
        self._background = pygame.Surface((s, s))
        self._draw_background(self._background)

        if render_mode == "human":
            pygame.display.init()
            self._window = pygame.display.set_mode((s, s))
            pygame.display.set_caption("HRCrossing-v0")
            self._clock = pygame.time.Clock()

    @property
    def world_rect(self) -> tuple[int, int, int, int]:
        """Screen rectangle ``(left, top, width, height)`` (px) of the world view."""
        return tuple(self._world_rect)

    @property
    def gauge_rect(self) -> tuple[int, int, int, int]:
        """Screen rectangle ``(left, top, width, height)`` (px) of the risk bar."""
        return tuple(self._gauge_geometry())

    # --- setup ----------------------------------------------------------------------------
    def _world_extent(self) -> tuple[float, float, float, float]:
        x0, y0, x1, y1 = self.bounds
        for a, b in self.walls:
            for px, py in (a, b):
                if _finite(px, py):
                    x0, x1 = min(x0, px), max(x1, px)
                    y0, y1 = min(y0, py), max(y1, py)
        m = max(0.3, 0.02 * max(x1 - x0, y1 - y0))
        return (x0 - m, y0 - m, x1 + m, y1 + m)

    def _init_fonts(self) -> None:
        """Fonts, or ``None`` each when pygame's font module is unavailable (text skipped)."""
        self._font = self._font_small = self._font_big = None
        pg = self._pg
        try:
            pg.font.init()
            s = self.size
            names = "dejavusans,freesans,liberationsans,arial,helvetica"

            def make(px: int, bold: bool = False):
                try:
                    f = pg.font.SysFont(names, px, bold=bold)
                except Exception:  # any font back-end failure -> default
                    f = None
                return f if f is not None else pg.font.Font(None, round(px * 1.25))

            self._font = make(max(11, round(s / 40)))
            self._font_small = make(max(10, round(s / 50)))
            self._font_big = make(max(14, round(s / 26)), bold=True)
        except Exception:  # fonts are optional: never crash on them
            self._font = self._font_small = self._font_big = None
        self._arrow = self._glyph_or("→", "->")
        self._sigma = self._glyph_or("σ", "-sigma")

    def _glyph_or(self, text: str, fallback: str) -> str:
        f = self._font
        if f is None:
            return fallback
        try:
            metrics = f.metrics(text)
        except Exception:
            return fallback
        return text if metrics and all(m is not None for m in metrics) else fallback

    # --- primitives -----------------------------------------------------------------------
    def _s(self, x: float, y: float) -> Point:
        return world_to_screen(x, y, self.view)

    def _px(self, metres: float) -> float:
        return metres * self.view.scale

    def _text(self, surf, text: str, pos: Point, color: Color = TEXT, font=None,
              anchor: str = "topleft") -> Any:
        """Blit ``text``; returns its rect, or ``None`` when fonts are unavailable."""
        font = font or self._font
        if font is None:
            return None
        try:
            img = font.render(text, True, color)
        except Exception:  # missing glyphs etc.: skip the text
            return None
        rect = img.get_rect(**{anchor: (round(pos[0]), round(pos[1]))})
        surf.blit(img, rect)
        return rect

    def _line(self, surf, color, p0: Point, p1: Point, width: float = 1.0) -> None:
        """Anti-aliased line of ``width`` px between screen points (a polygon when thick)."""
        seg = clip_segment(p0, p1, self._canvas_clip)
        if seg is None:
            return
        (x0, y0), (x1, y1) = seg
        if width <= 1.5:
            self._pg.draw.aaline(surf, color, (x0, y0), (x1, y1))
            return
        dx, dy = x1 - x0, y1 - y0
        ln = math.hypot(dx, dy)
        if ln < 1e-9:
            return
        h = 0.5 * width
        nx, ny = -dy / ln * h, dx / ln * h
        poly = [(x0 + nx, y0 + ny), (x1 + nx, y1 + ny), (x1 - nx, y1 - ny), (x0 - nx, y0 - ny)]
        self._polygon(surf, color, poly, outline=color)

    def _polygon(self, surf, fill, points: Sequence[Point], outline=None) -> None:
        """Filled (``fill`` may carry alpha) and/or anti-aliased outlined polygon."""
        pts = clip_polygon(points, self._canvas_clip)
        if len(pts) < 3:
            return
        ipts = [(round(x), round(y)) for x, y in pts]
        if fill is not None:
            self._gfx.filled_polygon(surf, ipts, fill)
        if outline is not None:
            self._gfx.aapolygon(surf, ipts, outline)

    def _circle(self, surf, center: Point, radius_px: float, fill=None, outline=None,
                width: int = 1) -> None:
        """Disc/ring at a screen point; ``fill``/``outline`` may carry alpha."""
        if not _finite(center[0], center[1], radius_px):
            return
        x, y, r = round(center[0]), round(center[1]), max(1, round(radius_px))
        lim = 30000
        if abs(x) > lim or abs(y) > lim or r > lim:
            return
        if fill is not None:
            self._gfx.filled_circle(surf, x, y, r, fill)
            self._gfx.aacircle(surf, x, y, r, fill)
        if outline is not None:
            for k in range(max(1, int(width))):
                if r - k >= 1:
                    self._gfx.aacircle(surf, x, y, r - k, outline)

    def _pose_ray(self, surf, color, pose, fallback) -> None:
        """Dashed predicted straight path from ``pose`` (or ``fallback``, the true pose)."""
        x, y, th = pose if pose is not None else fallback
        if _finite(x, y, th):
            self._dashed(surf, color, (x, y), (x + RAY_LENGTH * math.cos(th),
                                               y + RAY_LENGTH * math.sin(th)), 0.35, 0.22)

    def _dashed(self, surf, color, p0: Point, p1: Point, dash_m: float, gap_m: float,
                width: float = 2.0) -> None:
        """Dashed line between world points, clipped to the visible world rectangle."""
        seg = clip_segment(p0, p1, self._visible)
        if seg is None:
            return
        # keep the dash phase anchored at p0 so dashes travel with the agent
        length = math.hypot(p1[0] - p0[0], p1[1] - p0[1])
        if length < 1e-12:
            return
        ux, uy = (p1[0] - p0[0]) / length, (p1[1] - p0[1]) / length
        t_start = (seg[0][0] - p0[0]) * ux + (seg[0][1] - p0[1]) * uy
        t_end = (seg[1][0] - p0[0]) * ux + (seg[1][1] - p0[1]) * uy
        period = dash_m + gap_m
        t = math.floor(t_start / period) * period
        while t < t_end:
            a, b = max(t, t_start), min(t + dash_m, t_end)
            if b > a:
                self._line(surf, color, self._s(p0[0] + a * ux, p0[1] + a * uy),
                           self._s(p0[0] + b * ux, p0[1] + b * uy), width)
            t += period

    def _dashed_circle(self, surf, color, center: Point, radius_m: float, n: int = 24) -> None:
        if radius_m <= 0:
            return
        for k in range(n):
            a0 = 2 * math.pi * k / n
            a1 = a0 + math.pi / n
            p0 = (center[0] + radius_m * math.cos(a0), center[1] + radius_m * math.sin(a0))
            p1 = (center[0] + radius_m * math.cos(a1), center[1] + radius_m * math.sin(a1))
            self._line(surf, color, self._s(*p0), self._s(*p1), 1.5)

    def _arrow_line(self, surf, color, p0: Point, p1: Point, width: float) -> None:
        """Arrow between screen points with a triangular head."""
        dx, dy = p1[0] - p0[0], p1[1] - p0[1]
        ln = math.hypot(dx, dy)
        if ln < 2.0:
            return
        ux, uy = dx / ln, dy / ln
        head = min(ln, max(6.0, 3.2 * width))
        base = (p1[0] - ux * head, p1[1] - uy * head)
        self._line(surf, color, p0, base, width)
        hw = 0.55 * head
        self._polygon(surf, color, [p1, (base[0] - uy * hw, base[1] + ux * hw),
                                    (base[0] + uy * hw, base[1] - ux * hw)], outline=color)

    # --- static layer -----------------------------------------------------------------------
    def _draw_background(self, surf) -> None:
        pg = self._pg
        surf.fill(CANVAS_BG)
        wr = self._world_rect
        pg.draw.rect(surf, OUTSIDE_BG, wr)
        surf.set_clip(wr)
        bx0, by0, bx1, by1 = self.bounds
        fx0, fy1 = self._s(bx0, by0)
        fx1, fy0 = self._s(bx1, by1)
        floor = pg.Rect(round(fx0), round(fy0), round(fx1 - fx0), round(fy1 - fy0))
        pg.draw.rect(surf, FLOOR_BG, floor)
        vx0, vy0, vx1, vy1 = self._visible
        for gx in range(math.ceil(vx0), math.floor(vx1) + 1):
            sx = round(self._s(gx, 0.0)[0])
            inside = bx0 <= gx <= bx1
            pg.draw.line(surf, GRID_OUTSIDE, (sx, wr.top), (sx, wr.bottom))
            if inside:
                pg.draw.line(surf, GRID, (sx, floor.top), (sx, floor.bottom - 1))
        for gy in range(math.ceil(vy0), math.floor(vy1) + 1):
            sy = round(self._s(0.0, gy)[1])
            inside = by0 <= gy <= by1
            pg.draw.line(surf, GRID_OUTSIDE, (wr.left, sy), (wr.right, sy))
            if inside:
                pg.draw.line(surf, GRID, (floor.left, sy), (floor.right - 1, sy))
        wall_w = max(3.0, self._px(0.1))
        for a, b in self.walls:  # segments arrive extended by the wall radius: corners close
            self._line(surf, WALL, self._s(*a), self._s(*b), wall_w)
        surf.set_clip(None)
        pg.draw.rect(surf, (180, 180, 176), wr, 1)
        self._scale_bar(surf)
        self._draw_panel_static(surf)

    def _scale_bar(self, surf) -> None:
        wr = self._world_rect
        L = self._px(1.0)
        x0, y = wr.left + 10, wr.bottom - 10
        self._pg.draw.line(surf, TEXT_DIM, (x0, y), (x0 + L, y), 2)
        for x in (x0, x0 + L):
            self._pg.draw.line(surf, TEXT_DIM, (x, y - 4), (x, y + 1), 2)
        self._text(surf, "1 m", (x0 + L + 6, y + 2), TEXT_DIM, self._font_small, "bottomleft")

    def _gauge_geometry(self):
        pr = self._panel_rect
        fh = self._font.get_linesize() if self._font is not None else 16
        top = pr.top + fh + 8
        bottom = pr.top + round(0.5 * pr.height)
        bar_w = max(16, round(0.26 * pr.width))
        bar = self._pg.Rect(pr.left + round(0.36 * pr.width), top, bar_w, bottom - top)
        return bar

    def _draw_panel_static(self, surf) -> None:
        pg = self._pg
        pr = self._panel_rect
        pg.draw.rect(surf, (248, 248, 246), pr, border_radius=6)
        pg.draw.rect(surf, (200, 200, 196), pr, 1, border_radius=6)
        self._text(surf, "risk", (pr.centerx, pr.top + 4), TEXT, self._font, "midtop")
        bar = self._gauge_geometry()
        # colour key strip to the left of the bar
        key = pg.Rect(bar.left - 8, bar.top, 5, bar.height)
        for yy in range(key.height):
            pg.draw.line(surf, risk_color(1.0 - yy / max(1, key.height - 1)),
                         (key.left, key.top + yy), (key.right - 1, key.top + yy))
        pg.draw.rect(surf, WHITE, bar)
        for frac in (0.0, 0.25, 0.5, 0.75, 1.0):
            y = round(bar.bottom - 1 - frac * (bar.height - 1))
            pg.draw.line(surf, TEXT_DIM, (bar.right, y), (bar.right + 4, y))
            if frac in (0.0, 0.5, 1.0):
                self._text(surf, f"{frac:g}", (bar.right + 6, y), TEXT_DIM, self._font_small,
                           "midleft")
        self._draw_legend(surf, bar.bottom + round(0.09 * pr.height))

    def _draw_legend(self, surf, y0: int) -> None:
        pr = self._panel_rect
        f = self._font_small
        line_h = (f.get_linesize() if f is not None else 14) + 4
        ix = pr.left + 8  # icon x
        tx = ix + 20  # text x
        s = self._sigma
        entries = [
            ("robot", "disc", BLUE),
            ("human", "disc", VERMILLION),
            ("tracked", "hollow", VERMILLION),
            ("paths", "dash", TEXT_DIM),
            (f"1{s}/2{s}", "ellipse", PURPLE),
            ("shield", "ring", ORANGE),
            ("goals", "goal", BLUE),
        ]
        rows = len(entries) + 1
        if y0 + rows * line_h > pr.bottom - 4:  # small canvas: tighten, then drop rows
            font_h = f.get_height() if f is not None else 12
            line_h = max(font_h, (pr.bottom - 4 - y0) // rows)
        y = y0
        for label, kind, color in entries:
            if y + line_h > pr.bottom - 2:
                return
            cy = y + line_h // 2
            c = (ix + 7, cy)
            if kind == "disc":
                self._circle(surf, c, 6, fill=color)
            elif kind == "hollow":
                self._circle(surf, c, 6, outline=color, width=2)
            elif kind == "dash":
                for k in range(3):
                    self._line(surf, color, (ix + k * 6, cy), (ix + k * 6 + 3.5, cy), 2)
            elif kind == "ellipse":
                self._gfx.filled_ellipse(surf, c[0], cy, 8, 5, (*PURPLE, 70))
                self._gfx.aaellipse(surf, c[0], cy, 8, 5, ELLIPSE_EDGE)
                self._gfx.aaellipse(surf, c[0], cy, 4, 2, ELLIPSE_EDGE)
            elif kind == "ring":
                self._circle(surf, c, 7, outline=ORANGE, width=3)
            elif kind == "goal":
                self._line(surf, BLUE, (ix + 2, cy + 6), (ix + 2, cy - 6), 2)
                self._polygon(surf, BLUE, [(ix + 3, cy - 6), (ix + 10, cy - 3), (ix + 3, cy)],
                              outline=BLUE)
                self._line(surf, VERMILLION, (ix + 10, cy - 1), (ix + 15, cy + 4), 2)
                self._line(surf, VERMILLION, (ix + 15, cy - 1), (ix + 10, cy + 4), 2)
            self._text(surf, label, (tx, cy), TEXT, f, "midleft")
            y += line_h
        if y + line_h <= pr.bottom - 2:
            self._text(surf, "grid 1 m", (pr.left + 8, y + line_h // 2), TEXT_DIM, f, "midleft")

    # --- frame ------------------------------------------------------------------------------
    def render(self, state: dict) -> np.ndarray | None:
        """Draw ``state``; an ``(size, size, 3)`` ``uint8`` array in ``"rgb_array"`` mode,
        ``None`` in ``"human"`` mode (after showing the frame and ticking the clock).
        """
        if self._closed:
            raise RuntimeError("Renderer.render() called after close()")
        pg = self._pg
        surf = self._surface
        surf.blit(self._background, (0, 0))
        surf.set_clip(self._world_rect)
        try:
            self._draw_world(surf, state)
        finally:
            surf.set_clip(None)
        self._draw_gauge(surf, state.get("risk", 0.0))
        self._draw_hud(surf, state)
        if state.get("collision"):
            w = max(4, round(0.012 * self.size))
            pg.draw.rect(surf, COLLISION_RED, surf.get_rect(), w)

        if self.render_mode == "rgb_array":
            return np.transpose(pg.surfarray.array3d(surf), (1, 0, 2))
        if self._window is not None:
            pg.event.pump()  # keep the window responsive; the env's close() shuts it
            self._window.blit(surf, (0, 0))
            pg.display.flip()
            self._clock.tick(self.fps)
        return None

    def _draw_world(self, surf, st: dict) -> None:
        robot = st["robot"]
        rx, ry, rth = float(robot["x"]), float(robot["y"]), float(robot["theta"])
        layers = _pedestrian_layers(st)
        many = len(layers) > 1

        # personal space around each pedestrian (centre distance)
        dr = float(st.get("discomfort_radius") or 0.0)
        for lay in layers:
            px, py = float(lay["pedestrian"]["x"]), float(lay["pedestrian"]["y"])
            if dr > 0 and _finite(px, py, dr):
                c = self._s(px, py)
                self._circle(surf, c, self._px(dr), fill=(*VERMILLION, 22))
                self._circle(surf, c, self._px(dr), outline=(*VERMILLION, 110))

        self._draw_goals(surf, st)
        for lay in layers:
            self._draw_pedestrian_goal(surf, lay.get("goal"))
        self._draw_trail(surf, st.get("trail_robot") or (), BLUE)
        for lay in layers:
            self._draw_trail(surf, lay.get("trail") or (), VERMILLION)

        # predicted straight paths (from the estimates when the state carries them)
        self._pose_ray(surf, BLUE, _pose(st.get("robot_estimate"), "theta"), (rx, ry, rth))
        for lay in layers:
            ped = lay["pedestrian"]
            self._pose_ray(surf, VERMILLION, _pose(lay.get("estimate"), "heading"),
                           (float(ped["x"]), float(ped["y"]), float(ped["heading"])))

        for lay in layers:
            self._draw_crossing(surf, lay.get("crossing"))

        for lay in layers:
            ped = lay["pedestrian"]
            px, py, pth = float(ped["x"]), float(ped["y"]), float(ped["heading"])
            self._draw_agent(surf, px, py, pth, float(ped["radius"]),
                             float(ped.get("speed", 0.0)), VERMILLION)
            tracked = _pose(lay.get("estimate"), "heading")
            if tracked is not None:  # tracked pose, on top: outline only
                ex, ey, eth = tracked
                c = self._s(ex, ey)
                r = max(3.0, self._px(float(ped["radius"])))
                ghost = (130, 50, 0)
                self._circle(surf, c, r + 1, outline=ghost, width=2)
                self._line(surf, ghost, (c[0] + r * math.cos(eth), c[1] - r * math.sin(eth)),
                           (c[0] + (r + 7) * math.cos(eth), c[1] - (r + 7) * math.sin(eth)), 2)
            if many and _finite(px, py, lay.get("risk")):
                # each pedestrian's own risk p_k beside it (the gauge shows the combined cost)
                c = self._s(px, py)
                r = max(3.0, self._px(float(ped["radius"])))
                risk = float(lay["risk"])
                self._text(surf, f"{risk:.2f}", (c[0] + r + 3, c[1] - r - 3),
                           _lerp_color(risk_color(min(1.0, max(0.0, risk))), BLACK, 0.35),
                           self._font, "bottomleft")
        shield = st.get("shield")
        self._draw_agent(surf, rx, ry, rth, float(robot["radius"]), float(robot.get("v", 0.0)),
                         BLUE)
        if shield and shield.get("active") and _finite(rx, ry):
            c = self._s(rx, ry)
            r = self._px(float(robot["radius"])) + max(4, self._px(0.12))
            self._circle(surf, c, r, outline=ORANGE, width=max(3, round(self._px(0.08))))

    def _draw_agent(self, surf, x, y, heading, radius, speed, color) -> None:
        if not _finite(x, y, heading, radius):
            return
        c = self._s(x, y)
        r = max(3.0, self._px(radius))
        dark = _lerp_color(color, BLACK, 0.35)
        self._circle(surf, c, r, fill=color)
        self._circle(surf, c, r, outline=dark)
        ux, uy = math.cos(heading), -math.sin(heading)  # screen direction
        self._line(surf, WHITE, c, (c[0] + 0.92 * r * ux, c[1] + 0.92 * r * uy),
                   max(2.0, 0.16 * r))
        if _finite(speed) and abs(speed) > 0.02:
            sgn = 1.0 if speed > 0 else -1.0
            start = (c[0] + sgn * r * ux, c[1] + sgn * r * uy)
            end = (start[0] + self._px(speed) * ux, start[1] + self._px(speed) * uy)
            self._arrow_line(surf, dark, start, end, 2.5)

    def _draw_goals(self, surf, st: dict) -> None:
        g = st.get("robot_goal")
        if g is not None and _finite(g[0], g[1]):
            gx, gy = float(g[0]), float(g[1])
            tol = float(st.get("goal_tolerance") or 0.0)
            if tol > 0:
                self._circle(surf, self._s(gx, gy), self._px(tol), fill=(*BLUE, 28))
                self._dashed_circle(surf, BLUE, (gx, gy), tol)
            base = self._s(gx, gy)
            pole = max(14.0, self._px(0.7))
            top = (base[0], base[1] - pole)
            self._line(surf, _lerp_color(BLUE, BLACK, 0.3), base, top, 2.5)
            fw = 0.6 * pole
            self._polygon(surf, BLUE, [top, (top[0] + fw, top[1] + 0.25 * pole),
                                       (top[0], top[1] + 0.5 * pole)], outline=BLUE)
            self._circle(surf, base, 2.5, fill=_lerp_color(BLUE, BLACK, 0.3))

    def _draw_pedestrian_goal(self, surf, g) -> None:
        if g is not None and _finite(g[0], g[1]):
            c = self._s(float(g[0]), float(g[1]))
            a = max(6.0, self._px(0.25))
            w = max(3.0, self._px(0.08))
            self._line(surf, VERMILLION, (c[0] - a, c[1] - a), (c[0] + a, c[1] + a), w)
            self._line(surf, VERMILLION, (c[0] - a, c[1] + a), (c[0] + a, c[1] - a), w)

    def _draw_trail(self, surf, trail, color) -> None:
        pts = [self._s(float(p[0]), float(p[1])) for p in trail if _finite(p[0], p[1])]
        n = len(pts)
        if n < 2:
            return
        for i in range(1, n):
            t = i / (n - 1)  # 0 oldest -> 1 newest
            col = _lerp_color(FLOOR_BG, color, 0.25 + 0.55 * t)
            self._line(surf, col, pts[i - 1], pts[i], 1.0 + 1.5 * t)

    def _draw_crossing(self, surf, crossing) -> None:
        if not crossing or not crossing.get("valid"):
            return
        mean, cov = crossing.get("mean"), crossing.get("cov")
        try:
            m = (float(mean[0]), float(mean[1]))
            c = np.asarray(cov, dtype=float).reshape(2, 2)
        except (TypeError, ValueError, IndexError):
            return
        if not (_finite(*m) and np.all(np.isfinite(c))):
            return
        outlines = []
        for n_sigma, fill, width in ((2.0, (*PURPLE, 45), 1), (1.0, (*PURPLE, 85), 2)):
            try:
                pts = covariance_ellipse(m, c, n_sigma, ELLIPSE_POINTS)
            except ValueError:
                return
            spts = [self._s(x, y) for x, y in pts]
            extent = max(math.hypot(x - spts[0][0], y - spts[0][1]) for x, y in spts)
            if extent < 2.0:  # sub-pixel ellipse: the mean marker says it all
                continue
            self._polygon(surf, fill, spts)
            clipped = clip_polygon(spts, self._canvas_clip)
            if len(clipped) >= 3:
                outlines.append((clipped, width if extent > 24.0 else 1))
        # mean: a small plus under the outlines, so that a small ellipse stays readable
        sx, sy = self._s(*m)
        a = max(3.0, self._px(0.08))
        self._line(surf, MEAN_MARK, (sx - a, sy), (sx + a, sy), 1.0)
        self._line(surf, MEAN_MARK, (sx, sy - a), (sx, sy + a), 1.0)
        for clipped, width in outlines:
            if width > 1:
                self._pg.draw.lines(surf, ELLIPSE_EDGE, True, clipped, width)
            self._pg.draw.aalines(surf, ELLIPSE_EDGE, True, clipped)

    def _draw_gauge(self, surf, risk) -> None:
        bar = self._gauge_geometry()
        try:
            r = float(risk)
        except (TypeError, ValueError):
            r = float("nan")
        shown = min(1.0, max(0.0, r)) if math.isfinite(r) else 0.0
        h = round(shown * (bar.height - 2))
        col = risk_color(shown)
        if h > 0:
            self._pg.draw.rect(surf, col, (bar.left + 1, bar.bottom - 1 - h, bar.width - 2, h))
        self._pg.draw.rect(surf, (120, 120, 120), bar, 1)
        label = f"{r:.2f}" if math.isfinite(r) else "n/a"
        self._text(surf, label, (self._panel_rect.centerx, bar.bottom + 6), TEXT,
                   self._font_big, "midtop")

    def _draw_hud(self, surf, st: dict) -> None:
        y = 0.5 * self._top_h
        robot = st.get("robot") or {}
        parts = []
        t = st.get("time")
        if _finite(t):
            parts.append(f"t = {float(t):5.2f} s")
        if st.get("step") is not None:
            parts.append(f"step {int(st['step'])}")
        if _finite(robot.get("v")):
            parts.append(f"v = {float(robot['v']):.2f} m/s")
        self._text(surf, "    ".join(parts), (self._pad, y), TEXT, self._font, "midleft")
        x = self.size - self._pad
        if st.get("collision"):
            x = self._tag(surf, "COLLISION", x, y, COLLISION_RED, WHITE)
        shield = st.get("shield")
        if shield and shield.get("active"):
            vb, va = shield.get("v_before"), shield.get("v_after")
            txt = "SHIELD"
            if _finite(vb, va):
                txt = f"SHIELD v {float(vb):.2f}{self._arrow}{float(va):.2f}"
            self._tag(surf, txt, x, y, ORANGE, BLACK)

    def _tag(self, surf, text: str, right: float, cy: float, bg: Color, fg: Color) -> float:
        """Rounded label ending at ``right``; returns the x where the next tag may end."""
        f = self._font
        if f is None:
            return right
        try:
            img = f.render(text, True, fg)
        except Exception:
            return right
        w, h = img.get_width() + 12, img.get_height() + 4
        rect = self._pg.Rect(round(right - w), round(cy - h / 2), w, h)
        self._pg.draw.rect(surf, bg, rect, border_radius=5)
        surf.blit(img, img.get_rect(center=rect.center))
        return rect.left - 8

    # --- teardown ---------------------------------------------------------------------------
    def close(self) -> None:
        """Close the window (``"human"``); idempotent. Fonts and pygame stay initialised
        so other renderers in the process keep working.
        """
        if self._closed:
            return
        self._closed = True
        if self._window is not None:
            self._window = None
            try:
                self._pg.display.quit()
            except Exception:  # closing must not raise
                pass

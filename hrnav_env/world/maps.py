"""Floor layouts: wall segments for pymunk and a free-space test for scenario sampling.

Pure Python (``math`` only), so scenario sampling can be tested without physics.

* ``"open"``: a ``floor_size`` x ``floor_size`` square around ``floor_center``, walled on
  its four sides.
* ``"corridor"``: two corridors of free width ``corridor_width`` crossing in a plus at the
  floor centre, one along x and one along y, each running to the floor border where it is
  closed by a wall. The outline is the 12-sided plus polygon.
* ``"none"``: no walls; the floor square only bounds where scenarios put agents.

Walls are segments whose *inner face* is the geometric outline: a segment of radius
``wall_radius`` is laid ``wall_radius`` outside it, so the free space is exactly the outline.
"""

from __future__ import annotations

import math

from .config import WorldConfig

Segment = tuple[tuple[float, float], tuple[float, float]]


class FloorMap:
    """Geometry of one map: ``walls`` (segment centre lines, m) and free-space queries."""

    def __init__(self, cfg: WorldConfig):
        self.kind = cfg.map
        self.cx, self.cy = float(cfg.floor_center[0]), float(cfg.floor_center[1])
        self.half = 0.5 * float(cfg.floor_size)
        self.half_width = 0.5 * float(cfg.corridor_width)
        self.wall_radius = float(cfg.wall_radius)
        self.walls: list[Segment] = self._build_walls()

    @property
    def center(self) -> tuple[float, float]:
        """Floor centre (m)."""
        return (self.cx, self.cy)

    def outline(self) -> list[tuple[float, float]]:
        """Counter-clockwise outline of the free space in world coordinates (m); empty for
        ``"none"`` (no walls)."""
        if self.kind == "none":
            return []
        return [(self.cx + x, self.cy + y) for x, y in self._outline()]

    def _outline(self) -> list[tuple[float, float]]:
        """Counter-clockwise outline of the free space relative to the centre (m)."""
        h, w = self.half, self.half_width
        if self.kind == "open":
            return [(-h, -h), (h, -h), (h, h), (-h, h)]
        # plus shape, counter-clockwise starting at the bottom arm's right edge
        return [(w, -h), (w, -w), (h, -w), (h, w), (w, w), (w, h),
                (-w, h), (-w, w), (-h, w), (-h, -w), (-w, -w), (-w, -h)]

    def _build_walls(self) -> list[Segment]:
        if self.kind == "none":
            return []
        pts = self._outline()
        r = self.wall_radius
        segs: list[Segment] = []
        n = len(pts)
        for i in range(n):
            (ax, ay), (bx, by) = pts[i], pts[(i + 1) % n]
            # outward normal of a counter-clockwise edge is (dy, -dx)/len; shift the centre
            # line outwards by r, and extend it by r at both ends so the corners close.
            dx, dy = bx - ax, by - ay
            ln = math.hypot(dx, dy)
            ux, uy = dx / ln, dy / ln
            ox, oy = uy * r, -ux * r
            a = (self.cx + ax + ox - ux * r, self.cy + ay + oy - uy * r)
            b = (self.cx + bx + ox + ux * r, self.cy + by + oy + uy * r)
            segs.append((a, b))
        return segs

    def is_free(self, x: float, y: float, margin: float) -> bool:
        """Is a disc of radius ``margin`` (m) centred at ``(x, y)`` clear of all walls?

        For ``"none"`` this tests the floor square, so scenarios stay on the floor. On the
        corridor map it is conservative in the inner corners (a disc tucked into a
        corner diagonally counts as blocked).
        """
        dx, dy = abs(x - self.cx), abs(y - self.cy)
        lim = self.half - margin
        if dx > lim or dy > lim:
            return False
        if self.kind != "corridor":
            return True
        lim_w = self.half_width - margin
        # clear if it fits in the horizontal or the vertical arm; this is conservative
        # only at the four inner corners, where a disc could also touch diagonally
        return dy <= lim_w or dx <= lim_w

    def segment_free(self, x0: float, y0: float, x1: float, y1: float, margin: float) -> bool:
        """Is a disc of radius ``margin`` clear of the walls all along a straight segment?

        Checked at points spaced at most ``margin`` apart (at least the end points);
        exact for the convex ``"open"``/``"none"`` floors, a dense sample for the plus.
        """
        if not (self.is_free(x0, y0, margin) and self.is_free(x1, y1, margin)):
            return False
        if self.kind != "corridor":
            return True  # the free set is convex: both end points clear -> segment clear
        n = max(1, math.ceil(math.hypot(x1 - x0, y1 - y0) / max(margin, 0.05)))
        for i in range(1, n):
            t = i / n
            if not self.is_free(x0 + t * (x1 - x0), y0 + t * (y1 - y0), margin):
                return False
        return True

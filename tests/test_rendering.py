"""The pygame renderer: pure geometry helpers, rgb_array frames, human mode, video."""

import copy
import math
import os
import subprocess
import sys

os.environ["SDL_VIDEODRIVER"] = "dummy"
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import numpy as np
import pytest

from hrnav_env.envs.rendering import (
    MISSING_PYGAME,
    Renderer,
    View,
    clip_polygon,
    clip_segment,
    covariance_ellipse,
    fit_view,
    risk_color,
    screen_to_world,
    world_to_screen,
)

BOUNDS = (-6.0, -2.0, 8.0, 12.0)  # the default 14 m floor around (1, 5)
_R = 0.05
WALLS = [
    ((-6.0 - _R, -2.0 - _R), (8.0 + _R, -2.0 - _R)),
    ((8.0 + _R, -2.0 - _R), (8.0 + _R, 12.0 + _R)),
    ((8.0 + _R, 12.0 + _R), (-6.0 - _R, 12.0 + _R)),
    ((-6.0 - _R, 12.0 + _R), (-6.0 - _R, -2.0 - _R)),
]
SIZE = 400


def make_state(**over):
    """A mid-encounter state of the paper's geometry (crossing near (0.35, 7.77))."""
    state = {
        "robot": {"x": 1.6, "y": 1.9, "theta": 1.78, "radius": 0.3, "v": 0.8},
        "robot_goal": (-0.5, 11.0),
        "goal_tolerance": 0.4,
        "pedestrian": {"x": 1.5, "y": 8.5, "heading": 3.69, "radius": 0.3, "speed": 1.2},
        "pedestrian_goal": (-4.0, 6.5),
        "pedestrian_estimate": {"x": 1.6, "y": 8.45, "heading": 3.72},
        "crossing": {"valid": True, "mean": (0.35, 7.77), "cov": ((0.45, 0.18), (0.18, 0.25))},
        "risk": 0.4,
        "shield": {"active": False, "v_before": 0.8, "v_after": 0.8},
        "time": 2.4,
        "step": 20,
        "collision": False,
        "discomfort_radius": 1.1,
        "trail_robot": [(2.0 - 0.02 * i, 0.1 * i) for i in range(19)],
        "trail_pedestrian": [(4.0 - 0.13 * i, 10.0 - 0.08 * i) for i in range(19)],
    }
    state.update(over)
    return state


@pytest.fixture(scope="module")
def pygame():
    return pytest.importorskip("pygame")


@pytest.fixture(scope="module")
def renderer(pygame):
    r = Renderer("rgb_array", BOUNDS, WALLS, fps=25, size=SIZE)
    yield r
    r.close()


def _box(rect):
    left, top, w, h = rect
    return slice(top, top + h), slice(left, left + w)


# --- pure helpers ----------------------------------------------------------------------------
def test_world_to_screen_maps_bounds_with_y_up():
    rect = (10, 20, 300, 300)
    view = fit_view(BOUNDS, rect)
    x0, y0 = world_to_screen(BOUNDS[0], BOUNDS[1], view)  # bottom-left corner
    x1, y1 = world_to_screen(BOUNDS[2], BOUNDS[3], view)  # top-right corner
    assert x0 == pytest.approx(10) and y0 == pytest.approx(320)
    assert x1 == pytest.approx(310) and y1 == pytest.approx(20)
    assert view.scale == pytest.approx(300 / 14)
    sx, sy = world_to_screen(1.0, 5.0, view)  # floor centre -> rect centre
    assert (sx, sy) == pytest.approx((160, 170))
    assert screen_to_world(sx, sy, view) == pytest.approx((1.0, 5.0))
    # larger y goes up the screen
    assert world_to_screen(0.0, 1.0, view)[1] < world_to_screen(0.0, 0.0, view)[1]


def test_fit_view_keeps_aspect_and_centres():
    view = fit_view((0, 0, 20, 10), (0, 0, 200, 200))
    assert view.scale == pytest.approx(10)
    assert world_to_screen(10, 5, view) == pytest.approx((100, 100))
    assert world_to_screen(0, 0, view) == pytest.approx((0, 150))
    with pytest.raises(ValueError):
        fit_view((0, 0, 0, 1), (0, 0, 10, 10))
    assert isinstance(view, View)


@pytest.mark.parametrize("n_sigma", [1.0, 2.0, 3.5])
def test_covariance_ellipse_satisfies_quadratic_form(n_sigma):
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.normal(size=(2, 2))
        cov = a @ a.T + 0.05 * np.eye(2)
        mean = rng.normal(size=2) * 5
        pts = np.array(covariance_ellipse(mean, cov, n_sigma, 48))
        assert pts.shape == (48, 2)
        d = pts - mean
        q = np.einsum("ni,ij,nj->n", d, np.linalg.inv(cov), d)
        np.testing.assert_allclose(q, n_sigma**2, rtol=0, atol=1e-9)


def test_covariance_ellipse_axes_of_diagonal_cov():
    pts = np.array(covariance_ellipse((1.0, -2.0), ((4.0, 0.0), (0.0, 0.25)), 2.0, 64))
    d = pts - np.array([1.0, -2.0])
    # semi-axes n_sigma * sqrt(eigenvalue): 4 m along x, 1 m along y
    assert np.max(np.abs(d[:, 0])) == pytest.approx(4.0, abs=1e-12)
    assert np.max(np.abs(d[:, 1])) == pytest.approx(1.0, abs=1e-3)
    np.testing.assert_allclose(d.mean(axis=0), 0.0, atol=1e-12)


def test_covariance_ellipse_degenerate_and_invalid():
    pts = covariance_ellipse((3.0, 4.0), ((0.0, 0.0), (0.0, 0.0)), 1.0, 48)
    assert len(pts) == 48 and all(p == pytest.approx((3.0, 4.0)) for p in pts)
    # rank-1: a segment along (1, 1)/sqrt(2), half-length sqrt(2)
    seg = np.array(covariance_ellipse((0, 0), ((1.0, 1.0), (1.0, 1.0)), 1.0, 48))
    np.testing.assert_allclose(seg[:, 0], seg[:, 1], atol=1e-12)
    assert np.max(np.hypot(seg[:, 0], seg[:, 1])) == pytest.approx(math.sqrt(2))
    # slightly negative round-off eigenvalue: clipped, no NaN
    assert np.all(np.isfinite(covariance_ellipse((0, 0), ((1.0, 0.0), (0.0, -1e-18)))))
    with pytest.raises(ValueError):
        covariance_ellipse((0, 0), ((np.nan, 0), (0, 1)))
    with pytest.raises(ValueError):
        covariance_ellipse((0, 0), ((1, 0), (0, 1)), n_points=2)


def test_clipping_helpers():
    rect = (0, 0, 10, 10)
    (a, b) = clip_segment((-5, 5), (15, 5), rect)
    assert a == pytest.approx((0, 5)) and b == pytest.approx((10, 5))
    assert clip_segment((-5, -5), (-1, 20), rect) is None
    assert clip_segment((2, 2), (3, 3), rect) == ((2, 2), (3, 3))
    square = [(-5, -5), (15, -5), (15, 15), (-5, 15)]
    clipped = clip_polygon(square, rect)
    assert sorted(clipped) == sorted([(0, 0), (10, 0), (10, 10), (0, 10)])
    assert clip_polygon([(20, 20), (30, 20), (25, 30)], rect) == []


def test_risk_color_ramp():
    g, r = risk_color(0.0), risk_color(1.0)
    assert g[1] > g[0] and r[0] > r[1]  # green at 0, red/vermillion at 1
    assert risk_color(-3) == g and risk_color(7) == r
    assert risk_color(float("nan")) == r


# --- frames -----------------------------------------------------------------------------------
def test_rgb_array_frame(renderer):
    frame = renderer.render(make_state())
    assert frame.shape == (SIZE, SIZE, 3) and frame.dtype == np.uint8
    assert frame.std() > 10 and len(np.unique(frame.reshape(-1, 3), axis=0)) > 50
    # the robot's blue body is drawn where the robot is
    sx, sy = world_to_screen(1.6, 1.9, renderer.view)
    r, _, b = frame[round(sy) + 3, round(sx) + 3].astype(int)  # off the white heading hand
    assert b > r + 60


def test_frame_changes_with_robot_and_risk(renderer):
    base = renderer.render(make_state())
    moved = make_state()
    moved["robot"] = {**moved["robot"], "x": 4.0, "y": 3.0}
    assert np.any(renderer.render(moved) != base)

    low = renderer.render(make_state(risk=0.1))
    high = renderer.render(make_state(risk=0.9))
    diff = np.any(low != high, axis=2)
    gauge = np.zeros_like(diff)
    gauge[_box(renderer.gauge_rect)] = True
    assert diff[gauge].sum() > 0.5 * renderer.gauge_rect[2] * renderer.gauge_rect[3] * 0.7
    # apart from the gauge, only the printed value (below the bar) differs
    _, cols = np.nonzero(diff & ~gauge)
    wl, _, ww, _ = renderer.world_rect
    assert cols.size == 0 or cols.min() > wl + ww
    # the bar fill takes the risk colour: green-ish low, vermillion-ish high
    gl, gt, gw, gh = renderer.gauge_rect
    lo_px = low[gt + gh - 4, gl + gw // 2].astype(int)
    hi_px = high[gt + gh - 4, gl + gw // 2].astype(int)
    assert lo_px[1] > lo_px[0] and hi_px[0] > hi_px[1]


def test_invalid_crossing_has_no_ellipse(renderer):
    valid = renderer.render(make_state())
    invalid = renderer.render(make_state(crossing={**make_state()["crossing"], "valid": False}))
    none = renderer.render(make_state(crossing=None))
    assert np.array_equal(invalid, none)
    pts = covariance_ellipse((0.35, 7.77), ((0.45, 0.18), (0.18, 0.25)), 2.0, 48)
    spts = np.array([world_to_screen(x, y, renderer.view) for x, y in pts])
    (x0, y0), (x1, y1) = spts.min(axis=0).astype(int), spts.max(axis=0).astype(int)
    region = (slice(y0, y1 + 1), slice(x0, x1 + 1))
    changed = np.any(valid[region] != invalid[region], axis=2)
    assert changed.mean() > 0.3  # the ellipse fills a good part of its bounding box
    # ... and nothing changes far from it
    outside = np.ones(valid.shape[:2], bool)
    outside[y0 - 2:y1 + 3, x0 - 2:x1 + 3] = False
    assert not np.any(valid[outside] != invalid[outside])


@pytest.mark.parametrize(
    "crossing",
    [
        {"valid": True, "mean": (0.35, 7.77), "cov": ((0.0, 0.0), (0.0, 0.0))},
        {"valid": True, "mean": (0.35, 7.77), "cov": ((1.0, 1.0), (1.0, 1.0))},
        {"valid": True, "mean": (0.35, 7.77), "cov": ((1e9, 0.0), (0.0, 1e-9))},
        {"valid": True, "mean": (1e7, -1e7), "cov": ((1.0, 0.0), (0.0, 1.0))},
        {"valid": True, "mean": (float("nan"), 0.0), "cov": ((1.0, 0.0), (0.0, 1.0))},
        {"valid": True, "mean": (0.0, 0.0), "cov": ((float("inf"), 0.0), (0.0, 1.0))},
    ],
)
def test_degenerate_crossings_render(renderer, crossing):
    frame = renderer.render(make_state(crossing=crossing))
    assert frame.shape == (SIZE, SIZE, 3)


def test_optional_parts_and_extremes(renderer):
    st = make_state(
        pedestrian_estimate=None, shield=None, trail_robot=[], trail_pedestrian=[],
        risk=float("nan"), collision=True,
    )
    st["robot"] = {**st["robot"], "x": 100.0, "v": -0.5}  # far off-screen, reversing
    frame = renderer.render(st)
    assert frame.shape == (SIZE, SIZE, 3)
    # collision: a red border
    r, g, b = frame[1, SIZE // 2].astype(int)
    assert r > 150 and g < 80 and b < 80


def test_shield_indicator(renderer):
    off = renderer.render(make_state())
    on = renderer.render(make_state(shield={"active": True, "v_before": 0.8, "v_after": 0.2}))
    sx, sy = world_to_screen(1.6, 1.9, renderer.view)
    ring = renderer.view.scale * 0.3 + max(4, renderer.view.scale * 0.12)
    box = (slice(round(sy - ring - 4), round(sy + ring + 5)),
           slice(round(sx - ring - 4), round(sx + ring + 5)))
    assert np.any(on[box] != off[box])  # ring around the robot
    top = renderer.world_rect[1]
    assert np.any(on[:top] != off[:top])  # "SHIELD v 0.80→0.20" tag in the HUD


def test_hud_changes_with_time(renderer):
    a = renderer.render(make_state(time=1.0, step=8))
    b = renderer.render(make_state(time=9.5, step=79))
    top = renderer.world_rect[1]
    if renderer._font is None:
        pytest.skip("no fonts available")
    assert np.any(a[:top] != b[:top])


def test_surface_and_fonts_are_reused(renderer):
    surf, font = renderer._surface, renderer._font
    renderer.render(make_state())
    renderer.render(make_state(risk=0.8))
    assert renderer._surface is surf and renderer._font is font


# --- modes, errors, video ---------------------------------------------------------------
def test_human_mode_with_dummy_driver(pygame):
    r = Renderer("human", BOUNDS, WALLS, fps=1000, size=240)
    try:
        assert r.render(make_state()) is None
        assert pygame.display.get_surface() is not None
        assert r.render(make_state(risk=0.9, collision=True)) is None
    finally:
        r.close()
    r.close()  # idempotent
    with pytest.raises(RuntimeError):
        r.render(make_state())


@pytest.mark.parametrize(
    "kwargs",
    [
        {"render_mode": "ansi"},
        {"bounds": (0, 0, 0, 1)},
        {"bounds": (0, 0, float("nan"), 1)},
        {"fps": 0},
        {"size": 50},
    ],
)
def test_bad_arguments(pygame, kwargs):
    args = {"render_mode": "rgb_array", "bounds": BOUNDS, "walls": WALLS, "fps": 25, **kwargs}
    with pytest.raises(ValueError):
        Renderer(**args)


def test_missing_pygame_message(monkeypatch):
    from gymnasium.error import DependencyNotInstalled

    monkeypatch.setitem(sys.modules, "pygame", None)
    monkeypatch.setitem(sys.modules, "pygame.gfxdraw", None)
    with pytest.raises(DependencyNotInstalled, match=r"pip install hrnav\[render\]"):
        Renderer("rgb_array", BOUNDS, WALLS, fps=25)
    assert MISSING_PYGAME == "rendering needs pygame: pip install hrnav[render]"


def test_module_import_does_not_import_pygame():
    code = ("import sys, hrnav_env.envs.rendering as r; "
            "assert 'pygame' not in sys.modules, 'pygame imported eagerly'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_video_is_written(renderer, tmp_path):
    imageio = pytest.importorskip("imageio")
    pytest.importorskip("imageio_ffmpeg")
    frames = []
    for k in range(10):
        st = make_state(risk=k / 9, time=0.12 * k, step=k)
        st["robot"] = {**st["robot"], "y": 1.9 + 0.1 * k}
        frames.append(renderer.render(st))
    assert all(f.shape == (SIZE, SIZE, 3) and f.dtype == np.uint8 for f in frames)
    path = tmp_path / "episode.mp4"
    try:
        # SIZE is a multiple of 16: no resizing by the ffmpeg writer
        imageio.mimsave(path, frames, fps=10)
    except (ImportError, OSError, RuntimeError, ValueError) as exc:  # no ffmpeg backend
        pytest.skip(f"video backend unavailable: {exc}")
    assert path.exists() and path.stat().st_size > 1000


def test_render_does_not_mutate_state(renderer):
    st = make_state(shield={"active": True, "v_before": 0.8, "v_after": 0.2})
    before = copy.deepcopy(st)
    renderer.render(st)
    assert st == before


def test_robot_ray_from_optional_estimate(renderer):
    plain = renderer.render(make_state())
    shifted = renderer.render(make_state(robot_estimate={"x": 1.0, "y": 1.9, "theta": 1.5}))
    assert np.any(plain != shifted)

"""Figures 8-14 of Palm & Lilienthal (2024), Section 6, regenerated from :mod:`hrnav_env.core`.

:func:`make_figures` writes one PNG per paper figure and returns a :class:`FigureInfo` for
each (number, file, caption, pixel size) so that a report can embed and describe them.
Every PNG is exactly ``FIGSIZE_IN * DPI`` = 800 x 600 pixels: the figures are saved with a
fixed size and DPI and without ``bbox_inches="tight"`` (which would crop to the content and
make the size depend on the labels).

What each figure shows (static scenario: ``PAPER_INPUT``, headings noisy, positions known):

* **Figure 8** (``fig08_surface_exact``) -- control surfaces ``x_c(phi_R, phi_H)`` and
  ``y_c(phi_R, phi_H)`` of the exact crossing (eq 3-5) around the mean headings, with the
  Monte-Carlo draws of the headings as dots at their crossing values (black ``x_c``, red
  ``y_c``, as in the paper);
* **Figure 9** (``fig09_surface_fuzzy30``) -- the same for the Takagi-Sugeno crossing model
  (eq 7) with 30 deg sectors and generalised-bell sets (the shape of the paper's 30 and 7.5
  deg columns of Table 1), dots at the fuzzy values of the same draws; below them the
  *difference* surfaces fuzzy minus exact as maps, where the paper's "very high deviation"
  at 30 deg is visible (the surfaces themselves look alike at this scale);
* **Figure 10** (``fig10_surface_fuzzy7_5``) -- the same with 7.5 deg sectors;
* **Figure 11** (``fig11_sigma_input``) -- the heading sample cloud ``(phi_R, phi_H)`` with
  the 5 input sigma points ``s1 .. s5`` (eq 38-39; ``s1`` the mean) and the 1- and 2-sigma
  ellipses of the input covariance;
* **Figure 12** (``fig12_sigma_output``) -- the crossing points of the same draws with the
  images ``S1 .. S5`` of the sigma points (eq 41) and the 2-sigma ellipses of the
  unscented-transform covariance (eq 42) and of the Monte-Carlo sample covariance;
* **Figure 13** (``fig13_moving``) -- the moving scenario of Section 6.2 in the floor plane:
  both trajectories, the agents at ``t1 .. t5`` with their heading lines to the crossing
  of that instant, and the crossings with their sigma-point 2-sigma ellipses;
* **Figure 14** (``fig14_moving_std``) -- ``sigma_xc`` and ``sigma_yc`` over time by sigma
  points and by linearization, with Monte-Carlo values at ``t1 .. t5``.

**Deviation from the paper, Figures 11-12.** The paper's sigma points use Merwe's scaled set
with ``alpha = 1e-3`` (the library default), which places ``s2 .. s5`` within about
``alpha * sqrt(2) * sigma ~ 3e-5`` rad of the mean -- invisible next to a cloud of width
0.02 rad. The plotted set therefore uses ``alpha = 1, beta = 2, kappa = 0`` (points at
``sqrt(2)`` sigma, :data:`PLOT_SIGMA_PARAMS`), and so does the unscented covariance drawn in
Figure 12; for this nearly linear problem it differs from the ``alpha = 1e-3`` one by well
under a percent.

matplotlib is an optional dependency (``pip install "hrnav[paper]"``); it is imported only
when :func:`make_figures` runs, and only its object-oriented API is used (no ``pyplot``), so
no display is needed and no global backend state is touched.
"""

from __future__ import annotations

import math
import pathlib
import struct
from dataclasses import dataclass

import numpy as np

from hrnav_env.core._checks import check_int, check_positive
from hrnav_env.core.estimate import estimate_crossing
from hrnav_env.core.fuzzy import get_model
from hrnav_env.core.geometry import crossing_point
from hrnav_env.core.monte_carlo import monte_carlo_crossing
from hrnav_env.core.sigma_points import sigma_points, unscented_transform
from hrnav_env.paper.scenario import PAPER_INPUT, MovingScenario, input_cov

#: Figure size (inches) and resolution: every PNG is 800 x 600 pixels.
FIGSIZE_IN = (8.0, 6.0)
DPI = 100

#: Merwe parameters of the sigma points *drawn* in Figures 11-12 (see the module docstring).
PLOT_SIGMA_PARAMS = {"kind": "merwe", "alpha": 1.0, "beta": 2.0, "kappa": 0.0}

#: Membership shape of Figures 9-10: the paper's Table 1 columns 1-4 are bell sets.
FUZZY_MEMBERSHIP = "bell"
_ROBOT_COLOUR = "tab:blue"
_HUMAN_COLOUR = "tab:orange"
_CROSS_COLOUR = "tab:red"


@dataclass(frozen=True)
class FigureInfo:
    """One written figure.

    Attributes
    ----------
    number : str
        The paper's figure number, e.g. ``"8"``.
    name : str
        File stem, e.g. ``"fig08_surface_exact"``.
    path : pathlib.Path
        The PNG file.
    caption : str
        What is plotted and any deviation from the paper.
    width_px, height_px : int
        Pixel size read back from the PNG header.
    """

    number: str
    name: str
    path: pathlib.Path
    caption: str
    width_px: int
    height_px: int


# ----------------------------------------------------------------------------- validation


def _import_figure():
    """matplotlib's ``Figure`` class, imported only when figures are drawn."""
    try:
        # registers the "3d" projection on matplotlib versions that do not do it by themselves
        import mpl_toolkits.mplot3d  # noqa: F401
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise ImportError(
            "hrnav_env.paper.figures needs matplotlib; install it with "
            'pip install "hrnav[paper]" (or pip install matplotlib)'
        ) from exc
    return Figure


# ----------------------------------------------------------------------------- helpers


def _png_size(path: pathlib.Path) -> tuple[int, int]:
    """Width and height from the PNG's IHDR chunk (bytes 16-24)."""
    with open(path, "rb") as fh:
        head = fh.read(24)
    return struct.unpack(">II", head[16:24])


def _exact(x: np.ndarray) -> np.ndarray:
    """Exact crossing point (eq 3-5), (..., 2)."""
    return crossing_point(x).point


def _with_headings(headings: np.ndarray) -> np.ndarray:
    """6-input rows with the given ``(phi_R, phi_H)`` and the paper's fixed positions."""
    x = np.broadcast_to(PAPER_INPUT, (*headings.shape[:-1], 6)).copy()
    x[..., :2] = headings
    return x


def _ellipse(mean: np.ndarray, cov: np.ndarray, k: float, n: int = 200) -> np.ndarray:
    """Points (n, 2) of the ``k``-sigma ellipse ``(x - m)^T cov^-1 (x - m) = k^2``."""
    vals, vecs = np.linalg.eigh(cov)
    t = np.linspace(0.0, 2.0 * np.pi, n)
    circle = np.stack((np.cos(t), np.sin(t)), axis=-1)
    # eigh keeps the axes orthonormal; clipping guards round-off negatives of a singular cov
    return mean + k * (circle * np.sqrt(np.clip(vals, 0.0, None))) @ vecs.T


def _new_figure(Figure):
    return Figure(figsize=FIGSIZE_IN, dpi=DPI)


def _save(fig, out_dir: pathlib.Path, number: str, name: str, caption: str) -> FigureInfo:
    path = out_dir / f"{name}.png"
    fig.savefig(path, dpi=DPI, format="png")
    width, height = _png_size(path)
    return FigureInfo(number=number, name=name, path=path, caption=caption,
                      width_px=width, height_px=height)


# ----------------------------------------------------------------------------- figures


def heading_grid(window: float, grid: int) -> tuple[np.ndarray, np.ndarray]:
    """``(phi_R, phi_H)`` meshes (grid, grid) over ``+-window`` around the mean headings."""
    phi_r = np.linspace(PAPER_INPUT[0] - window, PAPER_INPUT[0] + window, grid)
    phi_h = np.linspace(PAPER_INPUT[1] - window, PAPER_INPUT[1] + window, grid)
    return np.meshgrid(phi_r, phi_h, indexing="ij")


def surface_difference(fn, window: float, grid: int) -> np.ndarray:
    """``fn - exact`` crossing (grid, grid, 2) over :func:`heading_grid` (positions fixed)."""
    pr, ph = heading_grid(window, grid)
    x = _with_headings(np.stack((pr, ph), axis=-1))
    return fn(x) - _exact(x)


def _surface_figure(Figure, fn, draws: np.ndarray, window: float, grid: int, title: str,
                    difference: bool = False):
    """Two 3-D control surfaces ``x_c, y_c`` of ``fn`` over the heading window, with dots.

    ``fn`` maps 6-input rows (..., 6) to crossing points (..., 2): eq 4 (exact) or eq 7
    (fuzzy). ``draws`` are the (N, 6) Monte-Carlo inputs, drawn at ``fn`` of themselves.
    With ``difference`` a second row maps ``fn - exact`` over the same window, with the
    draws' headings as dots, on one symmetric colour scale per coordinate.
    """
    pr, ph = heading_grid(window, grid)
    surf = fn(_with_headings(np.stack((pr, ph), axis=-1)))
    dots = fn(draws)

    fig = _new_figure(Figure)
    fig.suptitle(title, fontsize=11)
    rows = 2 if difference else 1
    for i, (sym, colour, cmap) in enumerate(
            (("x_{c}", "black", "Blues"), ("y_{c}", "red", "Greens"))):
        # computed_zorder=False: mplot3d's depth sort would otherwise bury the dots, which lie
        # exactly on the surface, under its polygons
        ax = fig.add_subplot(rows, 2, i + 1, projection="3d", computed_zorder=False)
        ax.plot_surface(pr, ph, surf[..., i], cmap=cmap, alpha=0.75, linewidth=0.2,
                        edgecolor="0.5", antialiased=True, zorder=1)
        ax.scatter(draws[:, 0], draws[:, 1], dots[:, i], color=colour, s=2,
                   depthshade=False, zorder=2)
        ax.set_title(rf"${sym}(\varphi_R, \varphi_H)$", fontsize=10)
        ax.set_xlabel(r"$\varphi_R$ (rad)", fontsize=9)
        ax.set_ylabel(r"$\varphi_H$ (rad)", fontsize=9)
        ax.set_zlabel(rf"${sym}$ (m)", fontsize=9)
        ax.tick_params(labelsize=7)
        ax.view_init(elev=25, azim=-60)
        # the 3-D box leaves wide empty margins in a half-width panel; enlarge it a little
        ax.set_box_aspect(None, zoom=0.95)
    if not difference:
        fig.subplots_adjust(left=0.0, right=0.94, bottom=0.0, top=1.0, wspace=0.12)
        return fig
    diff = surface_difference(fn, window, grid)
    fig.subplots_adjust(left=0.02, right=0.93, bottom=0.08, top=0.93, wspace=0.35,
                        hspace=0.25)
    for i, sym in enumerate(("x_{c}", "y_{c}")):
        ax = fig.add_subplot(2, 2, 3 + i)
        lim = max(float(np.max(np.abs(diff[..., i]))), 1e-12)
        mesh = ax.pcolormesh(pr, ph, diff[..., i], cmap="RdBu_r", vmin=-lim, vmax=lim,
                             shading="auto")
        ax.scatter(draws[:, 0], draws[:, 1], s=1, color="black", alpha=0.5)
        cb = fig.colorbar(mesh, ax=ax, fraction=0.08, pad=0.03)
        cb.ax.tick_params(labelsize=7)
        cb.set_label("m", fontsize=8)
        ax.set_title(rf"fuzzy $-$ exact ${sym}$", fontsize=9)
        ax.set_xlabel(r"$\varphi_R$ (rad)", fontsize=8)
        ax.set_ylabel(r"$\varphi_H$ (rad)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_aspect("equal")
    return fig


def _sigma_input_figure(Figure, heading_mean, heading_cov, points, cloud, title):
    fig = _new_figure(Figure)
    ax = fig.add_subplot(1, 1, 1)
    ax.scatter(cloud[:, 0], cloud[:, 1], s=3, color="0.55", alpha=0.6,
               label=f"Monte-Carlo draws ({cloud.shape[0]})")
    for k, style in ((1.0, "-"), (2.0, "--")):
        e = _ellipse(heading_mean, heading_cov, k)
        ax.plot(e[:, 0], e[:, 1], style, color="tab:blue", lw=1.3, label=f"{k:g}-sigma ellipse")
    ax.scatter(points[:, 0], points[:, 1], s=60, color=_CROSS_COLOUR, edgecolor="black",
               zorder=3, label="sigma points")
    _label_points(ax, points, "s", heading_mean)
    _finish_plane(ax, r"$\varphi_R$ (rad)", r"$\varphi_H$ (rad)", title)
    return fig


def _label_points(ax, points: np.ndarray, prefix: str, centre: np.ndarray) -> None:
    """Label ``points`` ``prefix1 ..`` away from ``centre`` so labels never sit on the mean."""
    for i, p in enumerate(points):
        d = p - centre
        n = np.hypot(*d)
        # the centre point has no outward direction: put its label up-right
        off = (10.0, 8.0) if n == 0 else tuple(14.0 * d / n)
        ax.annotate(f"${prefix}_{i + 1}$", p, xytext=off, textcoords="offset points",
                    ha="center", va="center", fontsize=11, zorder=4,
                    bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none",
                          "alpha": 0.75})


def _sigma_output_figure(Figure, images, ut_mean, ut_cov, cloud_out, title):
    mc_mean = cloud_out.mean(axis=0)
    mc_cov = np.cov(cloud_out, rowvar=False)
    fig = _new_figure(Figure)
    ax = fig.add_subplot(1, 1, 1)
    ax.scatter(cloud_out[:, 0], cloud_out[:, 1], s=3, color="0.55", alpha=0.6,
               label=f"crossings of the draws ({cloud_out.shape[0]})")
    e = _ellipse(ut_mean, ut_cov, 2.0)
    ax.plot(e[:, 0], e[:, 1], "-", color="tab:blue", lw=1.5,
            label="2-sigma, unscented transform (eq 42)")
    e = _ellipse(mc_mean, mc_cov, 2.0)
    ax.plot(e[:, 0], e[:, 1], "--", color="black", lw=1.3, label="2-sigma, Monte-Carlo sample")
    ax.scatter(images[:, 0], images[:, 1], s=60, color=_CROSS_COLOUR, edgecolor="black",
               zorder=3, label="sigma-point images")
    _label_points(ax, images, "S", images[0])
    _finish_plane(ax, r"$x_c$ (m)", r"$y_c$ (m)", title)
    return fig


def _finish_plane(ax, xlabel: str, ylabel: str, title: str) -> None:
    """Labels, equal aspect, legend and grid shared by the two sigma-point figures."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=11)
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="upper left", fontsize=8, framealpha=0.9)
    ax.grid(alpha=0.3)


#: Distance (points) of a position label from its marker, and the directions tried.
_LABEL_OFFSET_PT = 11.0
_LABEL_DIRECTIONS = 24


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points p (K, 2) from segments a -> b (M, 2): (K, M)."""
    ab = b - a
    den = np.maximum(np.einsum("md,md->m", ab, ab), 1e-12)
    t = np.clip(np.einsum("kmd,md->km", p[:, None, :] - a[None], ab) / den, 0.0, 1.0)
    nearest = a[None] + t[..., None] * ab[None]
    return np.hypot(*np.moveaxis(p[:, None, :] - nearest, -1, 0))


def label_offsets(anchors: np.ndarray, segments: np.ndarray, radius: float,
                  n_directions: int = _LABEL_DIRECTIONS) -> np.ndarray:
    """Offsets (n, 2) of length ``radius`` that put each label clear of the drawing.

    All in display units. For each anchor in turn, of ``n_directions`` directions the one
    whose label centre is farthest from every segment (M, 2, 2) -- lines, trajectories,
    ellipse pieces -- and from the other anchors and the labels placed so far.
    """
    ang = 2.0 * np.pi * np.arange(n_directions) / n_directions
    dirs = radius * np.stack((np.cos(ang), np.sin(ang)), axis=-1)
    placed: list[np.ndarray] = []
    out = np.empty((len(anchors), 2))
    for i, anchor in enumerate(anchors):
        cand = anchor + dirs
        score = _segment_distance(cand, segments[:, 0], segments[:, 1]).min(axis=1)
        others = [q for j, q in enumerate(anchors) if j != i] + placed
        if others:
            d = np.hypot(*np.moveaxis(cand[:, None] - np.asarray(others)[None], -1, 0))
            score = np.minimum(score, d.min(axis=1))
        k = int(np.argmax(score))
        out[i] = dirs[k]
        placed.append(cand[k])
    return out


def _polyline_segments(xy: np.ndarray) -> np.ndarray:
    return np.stack((xy[:-1], xy[1:]), axis=1)


def _moving_figure(Figure, track, at_t, cross_exact, est, title):
    """Floor plan of the moving scenario. Heading lines end at the exact crossing of the
    mean paths (eq 4); the ellipses are centred on the sigma-point mean, which differs from
    it by millimetres here. The position labels are placed by :func:`label_offsets`."""
    fig = _new_figure(Figure)
    # legend to the right of the plot: the equal-aspect floor plan is taller than wide
    ax = fig.add_axes((0.09, 0.08, 0.56, 0.85))
    ax.plot(track[:, 2], track[:, 3], "-", color=_ROBOT_COLOUR, lw=2, label="robot trajectory")
    ax.plot(track[:, 4], track[:, 5], "-", color=_HUMAN_COLOUR, lw=2, label="human trajectory")
    for i, x in enumerate(at_t):
        c = cross_exact[i]
        for j, colour in ((2, _ROBOT_COLOUR), (4, _HUMAN_COLOUR)):
            ax.plot([x[j], c[0]], [x[j + 1], c[1]], "--", color=colour, lw=0.7, alpha=0.8,
                    gid="heading line")
        e = _ellipse(est.mean[i], est.cov[i], 2.0)
        ax.plot(e[:, 0], e[:, 1], "-", color=_CROSS_COLOUR, lw=1.2,
                label="crossing, 2-sigma ellipse\n(sigma points)" if i == 0 else None)
    ax.scatter(at_t[:, 2], at_t[:, 3], s=25, color=_ROBOT_COLOUR, edgecolor="black", zorder=3,
               label="robot at $t_1 .. t_5$")
    ax.scatter(at_t[:, 4], at_t[:, 5], s=25, color=_HUMAN_COLOUR, edgecolor="black", zorder=3,
               label="human at $t_1 .. t_5$")
    ax.scatter(est.mean[:, 0], est.mean[:, 1], s=12, color=_CROSS_COLOUR, zorder=3)
    ax.plot([], [], "--", color="0.4", lw=0.8, label="heading lines")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title, fontsize=11)
    ax.set_aspect("equal", adjustable="box")
    ax.margins(0.08)
    # fix the data-to-pixel map now, so that labels can be placed against the drawn lines
    ax.autoscale_view()
    ax.apply_aspect()
    to_px = ax.transData.transform
    segs = [_polyline_segments(to_px(track[:, j:j + 2])) for j in (2, 4)]
    for i, x in enumerate(at_t):
        for j in (2, 4):
            segs.append(to_px(np.array([x[j:j + 2], cross_exact[i]]))[None])
        segs.append(_polyline_segments(to_px(_ellipse(est.mean[i], est.cov[i], 2.0, 48))))
    segments = np.concatenate(segs)
    pt = fig.dpi / 72.0
    anchors = np.concatenate((at_t[:, 2:4], at_t[:, 4:6]))
    offsets = label_offsets(to_px(anchors), segments, _LABEL_OFFSET_PT * pt) / pt
    n = len(at_t)
    for i in range(2 * n):
        colour = _ROBOT_COLOUR if i < n else _HUMAN_COLOUR
        # white box above the lines: the label stays legible where a line still passes by
        ax.annotate(f"$t_{i % n + 1}$", anchors[i], xytext=tuple(offsets[i]),
                    textcoords="offset points", ha="center", va="center", fontsize=8,
                    color=colour, zorder=5, gid="position label",
                    bbox={"boxstyle": "round,pad=0.05", "fc": "white", "ec": "none",
                          "alpha": 0.8})
    for i, x in enumerate(at_t):
        c = cross_exact[i]
        # crossing labels point away from the agents, where no heading line runs
        d = c - 0.5 * (x[2:4] + x[4:6])
        d = d / max(float(np.hypot(*d)), 1e-12)
        ax.annotate(f"$x_c(t_{i + 1})$", est.mean[i], xytext=tuple(14.0 * d),
                    textcoords="offset points", ha="right" if d[0] < 0 else "left",
                    va="center", fontsize=8, color=_CROSS_COLOUR)
    ax.legend(loc="upper left", bbox_to_anchor=(1.03, 1.0), fontsize=8, framealpha=0.9)
    ax.grid(alpha=0.3)
    return fig


def _moving_std_figure(Figure, grid_t, sp, lin, times, mc, title):
    fig = _new_figure(Figure)
    axes = fig.subplots(2, 1, sharex=True)
    for i, (ax, sym) in enumerate(zip(axes, ("x_c", "y_c"), strict=True)):
        # the two methods agree to a fraction of a millimetre here: a wide solid line under a
        # thin dashed one keeps both visible
        ax.plot(grid_t, sp.std[:, i], "-", color="tab:blue", lw=3.5, alpha=0.55,
                label="sigma points")
        ax.plot(grid_t, lin.std[:, i], "--", color="black", lw=1.2, label="linearization")
        ax.errorbar(times, mc.std[:, i], yerr=2.0 * mc.std_se[:, i], fmt="o", color=_CROSS_COLOUR,
                    capsize=4, ms=5, label=f"Monte Carlo ({mc.n_samples}), ±2 s.e.")
        for t in times:
            ax.axvline(t, color="0.8", lw=0.8, zorder=0)
        ax.set_ylabel(rf"$\sigma_{{{sym}}}$ (m)")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, framealpha=0.9)
    axes[1].set_xlabel("t (s)")
    axes[1].set_xticks(np.arange(0.0, grid_t[-1] + 1e-9, 0.5))
    secondary = axes[0].secondary_xaxis("top")
    secondary.set_xticks(list(times), [f"$t_{i + 1}$" for i in range(len(times))])
    axes[0].set_title(title, fontsize=11, pad=22)
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.09, top=0.88, hspace=0.08)
    return fig


# ----------------------------------------------------------------------------- entry point


def moving_figure(Figure, moving: MovingScenario, heading_std: float):
    """Figure 13 of ``moving`` (not saved): see :func:`make_figures`."""
    times = np.asarray(moving.times, dtype=np.float64)
    track = moving.inputs_at(moving.time_grid(until=float(times.max())))
    at_t = moving.inputs_at(times)
    est_t = estimate_crossing(at_t, input_cov(heading_std), "sigma_point")
    return _moving_figure(Figure, track, at_t, _exact(at_t), est_t,
                          "Figure 13: moving robot and human")


def make_figures(out_dir, *, seed: int = 0, samples: int = 2000, heading_std: float = 0.02,
                 moving: MovingScenario | None = None, window: float = 0.3,
                 grid: int = 41, width_fraction: float | None = None) -> list[FigureInfo]:
    """Write the paper's Figures 8-14 as 800 x 600 PNGs into ``out_dir``.

    Parameters
    ----------
    out_dir : str or path-like
        Output directory, created if needed; existing files of the same names are replaced.
    seed : int >= 0
        Seeds the heading draws of Figures 8-12 (``numpy.random.default_rng(seed)``) and the
        Monte Carlo of Figure 14; the same seed gives the same pictures.
    samples : int >= 10
        Monte-Carlo draws: the dots of Figures 8-12 and the "measured" values of Figure 14.
    heading_std : float > 0
        Standard deviation (rad) of both headings; positions are known (the paper's
        2-input case).
    moving : MovingScenario or None
        Scenario of Figures 13-14; ``None`` is the paper's :class:`MovingScenario`.
    window : float > 0
        Half-width (rad) of the heading ranges of the control surfaces (Figures 8-10),
        centred on the mean headings. Beyond about 0.6 rad the grid reaches parallel
        headings, where the crossing has a pole.
    grid : int >= 5
        Grid points per heading axis of the control surfaces.
    width_fraction : float > 0 or None
        Bell width ``a`` of Figures 9-10 as a fraction of the sector size; ``None``: the
        fuzzy model's default (``sector / 2``). The report passes the width it fitted.

    Returns
    -------
    list of FigureInfo
        Figures 8, 9, 10, 11, 12, 13, 14 in that order.

    Notes
    -----
    Exact crossing: eq 3-5 (:func:`~hrnav_env.core.geometry.crossing_point`); fuzzy
    crossing: eq 7 (:meth:`~hrnav_env.core.fuzzy.TSCrossingModel.point`, Gaussian sets);
    sigma points and unscented transform: eq 38-42
    (:func:`~hrnav_env.core.sigma_points.sigma_points`,
    :func:`~hrnav_env.core.sigma_points.unscented_transform`); linearization:
    eq 13-24 via :func:`~hrnav_env.core.estimate.estimate_crossing`.
    """
    seed = check_int(seed, "seed", 0)
    samples = check_int(samples, "samples", 10)
    grid = check_int(grid, "grid", 5)
    window = check_positive(window, "window")
    heading_std = check_positive(heading_std, "heading_std")
    if width_fraction is not None:
        width_fraction = check_positive(width_fraction, "width_fraction")
    if moving is None:
        moving = MovingScenario()
    elif not isinstance(moving, MovingScenario):
        raise TypeError(f"moving must be a MovingScenario or None; got {type(moving).__name__}")
    Figure = _import_figure()
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    cov6 = input_cov(heading_std)
    rng = np.random.default_rng(seed)
    # one set of draws for Figures 8-12, so the dots of every panel are the same inputs
    headings = PAPER_INPUT[:2] + heading_std * rng.standard_normal((samples, 2))
    draws = _with_headings(headings)
    infos: list[FigureInfo] = []

    def fuzzy(sector: float):
        options = {} if width_fraction is None else {"width": width_fraction * sector}
        return get_model(sector, FUZZY_MEMBERSHIP, **options)

    surfaces = (
        ("8", "fig08_surface_exact", _exact, "exact crossing (eq 4)", "the exact crossing"),
        ("9", "fig09_surface_fuzzy30", fuzzy(30.0).point,
         "fuzzy, 30° sectors (eq 7)", "the Takagi-Sugeno model (eq 7), 30° sectors"),
        ("10", "fig10_surface_fuzzy7_5", fuzzy(7.5).point,
         "fuzzy, 7.5° sectors (eq 7)", "the Takagi-Sugeno model (eq 7), 7.5° sectors"),
    )
    width_text = ("a = sector / 2 (the default)" if width_fraction is None
                  else f"a = {width_fraction:g} × sector")
    for number, name, fn, short, long in surfaces:
        fuzzy_fig = number != "8"
        fig = _surface_figure(Figure, fn, draws, window, grid,
                              f"Figure {number}: control surface, {short}",
                              difference=fuzzy_fig)
        fuzzy_note = ""
        if fuzzy_fig:
            d = np.hypot(*np.moveaxis(surface_difference(fn, window, grid), -1, 0))
            dd = np.hypot(*np.moveaxis(fn(draws) - _exact(draws), -1, 0))
            fuzzy_note = (f" Generalised-bell membership functions, {width_text}; the dots "
                          "are the fuzzy values of the same draws. Bottom: the difference "
                          "fuzzy minus exact, with the draws' headings as dots; its largest "
                          f"size is {d.max():.3f} m over the window and {dd.max():.3f} m over "
                          "the draws.")
        caption = (f"Control surfaces x_c and y_c of {long} over phi_R = "
                   f"{PAPER_INPUT[0]:g} ± {window:g} rad and phi_H = {PAPER_INPUT[1]:g} ± "
                   f"{window:g} rad (positions fixed), with {samples} "
                   f"Monte-Carlo heading draws (std {heading_std:g} rad) as black (x_c) and "
                   f"red (y_c) dots.{fuzzy_note} The paper does not state the plotted range.")
        infos.append(_save(fig, out, number, name, caption))

    # sigma points over the two uncertain inputs only (positions are known): 5 points, eq 38-39
    heading_mean = PAPER_INPUT[:2]
    heading_cov = cov6[:2, :2]
    points2, _, _ = sigma_points(heading_mean, heading_cov, **PLOT_SIGMA_PARAMS)
    p = PLOT_SIGMA_PARAMS
    sp_label = f"Merwe α={p['alpha']:g}, β={p['beta']:g}, κ={p['kappa']:g}"
    fig = _sigma_input_figure(Figure, heading_mean, heading_cov, points2, headings,
                              f"Figure 11: input sigma points ({sp_label})")
    caption = (f"Heading draws (phi_R, phi_H), std {heading_std:g} rad, with the 5 input sigma "
               f"points s1 (mean) .. s5 and the 1- and 2-sigma ellipses. The points use "
               f"{sp_label} (spread sqrt(2) sigma) instead of the paper's α=1e-3, whose points "
               f"lie within ~{1e-3 * math.sqrt(2.0) * heading_std:.0e} rad of the mean and "
               f"would be invisible.")
    infos.append(_save(fig, out, "11", "fig11_sigma_input", caption))

    images = _exact(_with_headings(points2))
    ut_mean, ut_cov = unscented_transform(_exact, PAPER_INPUT, cov6, **PLOT_SIGMA_PARAMS)
    fig = _sigma_output_figure(Figure, images, ut_mean, ut_cov, _exact(draws),
                               f"Figure 12: output sigma points ({sp_label})")
    caption = (f"Exact crossings (x_c, y_c) of the {samples} heading draws, the images S1 .. S5 "
               f"of the sigma points of Figure 11, and the 2-sigma ellipses of the "
               f"unscented-transform covariance (eq 42, same {sp_label} set) and of the "
               f"Monte-Carlo sample covariance.")
    infos.append(_save(fig, out, "12", "fig12_sigma_output", caption))

    times = np.asarray(moving.times, dtype=np.float64)
    grid_t = moving.time_grid(until=float(times.max()))
    track = moving.inputs_at(grid_t)
    at_t = moving.inputs_at(times)
    fig = moving_figure(Figure, moving, heading_std)
    caption = (f"Robot and human trajectories (Section 6.2, heading mode "
               f"'{moving.heading_mode}'), their positions at t1 .. t5 = "
               f"{', '.join(f'{t:g}' for t in times)} s with dashed heading lines to the "
               f"crossing of that instant, and the crossings with 2-sigma ellipses "
               f"(sigma points, heading std {heading_std:g} rad, positions known).")
    infos.append(_save(fig, out, "13", "fig13_moving", caption))

    sp = estimate_crossing(track, cov6, "sigma_point")
    lin = estimate_crossing(track, cov6, "linearization")
    # plain sample moments are the paper's "measured" values; the parallel margin of this
    # scenario is large, so they are not dominated by near-parallel outliers
    mc = monte_carlo_crossing(at_t, cov6, n_samples=samples, seed=seed, robust=False)
    fig = _moving_std_figure(Figure, grid_t, sp, lin, times, mc,
                             "Figure 14: std of the crossing over time, moving robot and human")
    steps = ("" if moving.heading_mode == "fixed" else
             f" The jumps every {moving.update_period:g} s are the heading updates.")
    caption = (f"Standard deviations of x_c and y_c over time: sigma points (solid) and "
               f"linearization (dashed) every {moving.dt:g} s, Monte Carlo ({samples} draws, "
               f"plain sample std) at t1 .. t5 with ±2 standard-error bars.{steps}")
    infos.append(_save(fig, out, "14", "fig14_moving_std", caption))
    return infos

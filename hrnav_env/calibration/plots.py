"""Figures of the calibration study: reliability diagram and crossing-ellipse coverage.

Both functions write an 800 x 600 PNG (the size and DPI of :mod:`hrnav_env.paper.figures`,
saved without ``bbox_inches="tight"`` so the size does not depend on the labels) and return
its path. matplotlib is imported only when a figure is drawn, and only its object-oriented
API with the Agg canvas is used (no ``pyplot``, no display, no global backend state).

The output path is checked before anything is drawn: it must end in ``.png`` and its
directory must already exist (a mistyped directory is an error, not created silently).
"""

from __future__ import annotations

import pathlib
from collections.abc import Mapping

import numpy as np

from hrnav_env.calibration.metrics import expected_gaussian_coverage, wilson_bounds
from hrnav_env.paper.figures import DPI, FIGSIZE_IN

_TABLE_KEYS = ("edges", "count", "mean_predicted", "observed_rate", "lo", "hi")
_COVERAGE_KEYS = ("coverage_1sigma", "coverage_2sigma")
#: Episode-bootstrap bounds of the observed rate (metrics.bin_gap_intervals), optional.
_EPISODE_KEYS = ("obs_lo", "obs_hi")


def _check_path(path) -> pathlib.Path:
    try:
        out = pathlib.Path(path)
    except TypeError:
        raise ValueError(f"path must be a file path ending in .png; got {path!r}") from None
    if out.suffix.lower() != ".png":
        raise ValueError(f"path must end in .png; got {str(out)!r}")
    if out.is_dir():
        raise ValueError(f"path must be a file, not a directory; got {str(out)!r}")
    if not out.parent.is_dir():
        raise ValueError(f"path's directory {str(out.parent)!r} does not exist")
    return out


def _new_figure():
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise ImportError(
            "hrnav_env.calibration.plots needs matplotlib; install it with "
            'pip install "hrnav[paper]" (or pip install matplotlib)'
        ) from exc
    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: pathlib.Path) -> pathlib.Path:
    fig.savefig(path, dpi=DPI, format="png")
    return path


def _check_curves(curves) -> dict[str, dict]:
    if not isinstance(curves, Mapping) or not curves:
        raise ValueError("curves must be a non-empty dict label -> reliability_table(...)")
    out = {}
    for label, table in curves.items():
        if not isinstance(table, Mapping) or any(k not in table for k in _TABLE_KEYS):
            raise ValueError(f"curves[{label!r}] must be a reliability_table(...) dict with "
                             f"keys {list(_TABLE_KEYS)}")
        t = {k: np.asarray(table[k], dtype=np.float64) for k in _TABLE_KEYS}
        if all(k in table for k in _EPISODE_KEYS):
            # the episode-bootstrap interval of the observed rate, where the study has it
            t.update((k, np.asarray(table[k], dtype=np.float64)) for k in _EPISODE_KEYS)
        n_bins = t["edges"].size - 1
        if n_bins < 1 or any(t[k].shape != (n_bins,) for k in _TABLE_KEYS[1:]):
            raise ValueError(f"curves[{label!r}]: every per-bin array must have "
                             f"len(edges) - 1 entries")
        out[str(label)] = t
    return out


def reliability_diagram(curves, path, title: str | None = None) -> pathlib.Path:
    """Reliability diagram of one or more methods, written as an 800 x 600 PNG.

    ``curves``: dict label -> :func:`~hrnav_env.calibration.metrics.reliability_table`.
    Upper panel: observed event rate against mean predicted probability per non-empty bin,
    with its 95 % interval, and the diagonal of perfect calibration. The interval is the
    episode bootstrap's where the tables carry it (``obs_lo``, ``obs_hi``: steps of one
    episode are correlated) and the Wilson interval otherwise; the title says which. Lower
    panel: the number of steps per bin (log scale). Returns ``path``.
    """
    tables = _check_curves(curves)
    out = _check_path(path)
    fig = _new_figure()
    top, bottom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": (3, 1)})
    top.plot([0.0, 1.0], [0.0, 1.0], color="0.5", linestyle="--", linewidth=1.0,
             label="perfect calibration")
    n_curves = len(tables)
    episodes = all("obs_lo" in t for t in tables.values())
    for i, (label, t) in enumerate(tables.items()):
        has = t["count"] > 0
        x, obs = t["mean_predicted"][has], t["observed_rate"][has]
        lo, hi = (t["obs_lo"], t["obs_hi"]) if episodes else (t["lo"], t["hi"])
        yerr = np.maximum(np.vstack((obs - lo[has], hi[has] - obs)), 0.0)
        line = top.errorbar(x, obs, yerr=yerr, marker="o", markersize=4, capsize=2,
                            linewidth=1.2, label=label)
        # side-by-side bars inside each bin, one slot per method
        edges = t["edges"]
        width = np.diff(edges) / n_curves
        left = edges[:-1] + i * width
        bottom.bar(left[has], t["count"][has], width=width[has], align="edge",
                   color=line[0].get_color(), alpha=0.8)
    top.set_xlim(0.0, 1.0)
    top.set_ylim(0.0, 1.0)
    top.set_ylabel("observed event rate")
    kind = "episode-bootstrap" if episodes else "Wilson"
    top.set_title(f"{title} (95 % {kind} intervals)" if title
                  else f"Reliability (95 % {kind} intervals)")
    top.legend(loc="upper left", fontsize=9)
    top.grid(True, alpha=0.3)
    bottom.set_yscale("log")
    bottom.set_xlabel("mean predicted probability")
    bottom.set_ylabel("steps per bin")
    bottom.grid(True, axis="y", alpha=0.3)
    return _save(fig, out)


def _coverage_rows(rows) -> list[tuple[str, dict]]:
    if isinstance(rows, Mapping):
        items = list(rows.items())
    else:
        try:
            items = [(r["method"], r) for r in rows]
        except (TypeError, KeyError):
            raise ValueError("rows must be a dict label -> summarize_crossing(...) or a list "
                             "of such dicts with a 'method' key") from None
    if not items:
        raise ValueError("rows must hold at least one method")
    for label, row in items:
        if not isinstance(row, Mapping) or any(k not in row for k in _COVERAGE_KEYS):
            raise ValueError(f"rows[{label!r}] must have keys {list(_COVERAGE_KEYS)}")
        for k in _COVERAGE_KEYS:
            v = row[k]
            if isinstance(v, bool) or not (
                    isinstance(v, (int, float, np.floating, np.integer)) and 0.0 <= v <= 1.0):
                raise ValueError(f"rows[{label!r}][{k!r}] must be a fraction in [0, 1]; "
                                 f"got {v!r}")
    return [(str(label), row) for label, row in items]


def coverage_plot(rows, path, title: str | None = None) -> pathlib.Path:
    """Bar chart of 1- and 2-sigma ellipse coverage per method, written as an 800 x 600 PNG.

    ``rows``: dict label -> :func:`~hrnav_env.calibration.metrics.summarize_crossing` (or a
    list of such dicts with a ``"method"`` key). The Gaussian targets (39.3 %, 86.5 %) are
    drawn as horizontal lines; where a row has ``n``, its bars get Wilson 95 % intervals.
    Returns ``path``.
    """
    items = _coverage_rows(rows)
    out = _check_path(path)
    fig = _new_figure()
    ax = fig.subplots(1, 1)
    x = np.arange(len(items))
    width = 0.38
    for j, (key, level, colour) in enumerate(
            (("coverage_1sigma", 1, "tab:blue"), ("coverage_2sigma", 2, "tab:orange"))):
        frac = np.array([float(r[key]) for _, r in items])
        n = np.array([r.get("n", 0) for _, r in items], dtype=np.float64)
        lo, hi = wilson_bounds(np.rint(frac * n), n)
        # rows without a count get no error bar (NaN draws nothing)
        yerr = np.vstack((frac - lo, hi - frac))
        ax.bar(x + (j - 0.5) * width, frac, width=width, color=colour, alpha=0.85,
               yerr=yerr, capsize=3, label=f"{level}-sigma coverage")
        target = expected_gaussian_coverage(level)
        ax.axhline(target, color=colour, linestyle="--", linewidth=1.2,
                   label=f"{level}-sigma target {100.0 * target:.1f} %")
    ax.set_xticks(x, [label for label, _ in items], rotation=20 if len(items) > 4 else 0)
    ax.set_ylim(0.0, 1.05)
    ax.set_ylabel("fraction of realised crossings inside the ellipse")
    ax.set_title(title or "Crossing-point ellipse coverage (95 % Wilson intervals)")
    ax.legend(loc="upper left", fontsize=9)
    ax.grid(True, axis="y", alpha=0.3)
    return _save(fig, out)

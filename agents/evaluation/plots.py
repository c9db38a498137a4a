"""Figures of an evaluation (matplotlib's object API with the Agg canvas: no pyplot, no
global backend): outcome rates, the collision vs time trade-off, trajectories, the sweep.

:data:`PLOT_STYLE`, :func:`new_figure` and :func:`save_figure` are shared with the
benchmark's figures (:mod:`agents.benchmark.report`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .episodes import EpisodeResult

#: Okabe-Ito colour-blind-safe palette (policies, in order), and outcome colours.
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000",
           "#F0E442")
MARKERS = ("o", "s", "D", "^", "v", "P", "X", "h")
OUTCOME_COLORS = {"success": "#009E73", "collision": "#D55E00", "timeout": "#999999"}
OUTCOME_HATCHES = {"success": "", "collision": "//", "timeout": ".."}


# ======================================================================================
# plots (matplotlib's object API with the Agg canvas: no pyplot, no global backend)
# ======================================================================================

PLOT_STYLE = {
    "font.size": 10, "axes.titlesize": 10, "axes.labelsize": 10, "xtick.labelsize": 9,
    "ytick.labelsize": 9, "legend.fontsize": 9, "axes.spines.top": False,
    "axes.spines.right": False, "savefig.dpi": 150, "savefig.bbox": "tight",
    "font.family": "DejaVu Sans", "axes.grid": False,
}


def new_figure(w: float, h: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig, path: Path) -> Path:
    fig.savefig(path, dpi=150)
    return path


def plot_rates(summaries: dict[str, dict], path: Path) -> Path:
    """Grouped bars: success / collision / timeout rate per policy with Wilson 95 % CIs."""
    import matplotlib as mpl

    names = list(summaries)
    keys = ("success", "collision", "timeout")
    with mpl.rc_context(PLOT_STYLE):
        fig = new_figure(max(4.5, 1.25 * len(names) + 1.5), 3.4)
        ax = fig.add_subplot()
        width = 0.26
        x = np.arange(len(names))
        for j, key in enumerate(keys):
            rates = np.array([100 * summaries[n][key]["rate"] for n in names])
            lo = np.array([100 * summaries[n][key]["ci"][0] for n in names])
            hi = np.array([100 * summaries[n][key]["ci"][1] for n in names])
            pos = x + (j - 1) * width
            ax.bar(pos, rates, width, color=OUTCOME_COLORS[key], hatch=OUTCOME_HATCHES[key],
                   edgecolor="white" if key == "success" else "black", linewidth=0.4,
                   label=key, yerr=np.vstack([rates - lo, hi - rates]), capsize=2.5,
                   error_kw={"elinewidth": 0.9, "ecolor": "black"})
            for px, r, h in zip(pos, rates, hi, strict=True):
                ax.text(px, h + 1.5, f"{r:.0f}" if r >= 10 else f"{r:.1f}", ha="center",
                        va="bottom", fontsize=7.5)
        ax.set_xticks(x, names, rotation=20 if len(names) > 4 else 0,
                      ha="right" if len(names) > 4 else "center")
        ax.set_ylabel("episodes (%)")
        ax.set_ylim(0, 109)
        ax.set_yticks(range(0, 101, 20))
        ax.yaxis.grid(True, color="0.9", linewidth=0.6)
        ax.set_axisbelow(True)
        n = next(iter(summaries.values()))["n"]
        ax.set_title(f"Episode outcomes ({n} episodes per policy, 95 % Wilson CIs)")
        ax.legend(ncols=3, loc="upper center", bbox_to_anchor=(0.5, -0.16 if len(names) <= 4
                                                                else -0.25), frameon=False)
        return save_figure(fig, path)


def plot_tradeoff(summaries: dict[str, dict], path: Path) -> Path:
    """Time to goal (successes) vs collision rate per policy, both with 95 % CIs."""
    import matplotlib as mpl

    with mpl.rc_context(PLOT_STYLE):
        fig = new_figure(5.2, 3.8)
        ax = fig.add_subplot()
        for i, (name, s) in enumerate(summaries.items()):
            c = s["collision"]
            t = s["time_to_goal"]
            if not math.isfinite(t["mean"]):
                continue
            xr = 100 * c["rate"]
            xerr = [[xr - 100 * c["ci"][0]], [100 * c["ci"][1] - xr]]
            yerr = [[t["mean"] - t["ci"][0]], [t["ci"][1] - t["mean"]]]
            ax.errorbar(xr, t["mean"], xerr=xerr, yerr=yerr, fmt=MARKERS[i % len(MARKERS)],
                        color=PALETTE[i % len(PALETTE)], markersize=7, capsize=3,
                        elinewidth=1.1, markeredgecolor="black", markeredgewidth=0.5,
                        label=name)
        ax.set_xlabel("collision rate (% of episodes)")
        ax.set_ylabel("time to goal on successes (s)")
        ax.set_xlim(left=-0.04 * max(1.0, ax.get_xlim()[1]))
        ax.grid(True, color="0.9", linewidth=0.6)
        ax.set_axisbelow(True)
        ax.set_title("Safety vs efficiency (95 % CIs; lower left is better)")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False,
                  borderaxespad=0)
        return save_figure(fig, path)


def _ellipse_points(mean, cov, k: float, n: int = 64) -> np.ndarray | None:
    cov = np.asarray(cov, dtype=float)
    if not np.all(np.isfinite(cov)):
        return None
    w, v = np.linalg.eigh(0.5 * (cov + cov.T))
    w = np.clip(w, 0.0, None)
    a = np.linspace(0.0, 2.0 * np.pi, n)
    circle = np.stack([np.cos(a), np.sin(a)])
    return (np.asarray(mean, dtype=float)[:, None] + k * (v * np.sqrt(w)) @ circle).T


def _time_cmap():
    import matplotlib as mpl
    from matplotlib.colors import ListedColormap

    # viridis without its palest yellows, which vanish on a white background
    return ListedColormap(mpl.colormaps["viridis"](np.linspace(0.0, 0.88, 256)),
                          name="viridis_dark")


def plot_trajectories(results: dict[str, list[EpisodeResult]], path: Path,
                      every: float = 1.0, max_per_policy: int = 4) -> Path:
    """Example episodes: one row per policy, one column per (shared) seed.

    Robot (solid line, circles) and pedestrian (dashed line, triangles) true paths, the
    markers every ``every`` seconds coloured by time (the same colour is the same instant),
    starts (open circles) and goals (stars), the estimated crossing mean (+) with its 1-
    and 2-sigma covariance ellipses at the same instants while the crossing is valid, and
    the collision point if any. An inset zooms on the crossing region, where the ellipses
    (typically 0.1-0.5 m) are readable.
    """
    import matplotlib as mpl
    from matplotlib.lines import Line2D

    rows = {name: [r for r in res if r.trajectory is not None][:max_per_policy]
            for name, res in results.items()}
    rows = {k: v for k, v in rows.items() if v}
    if not rows:
        raise ValueError("no recorded trajectories (run with n_trajectories > 0)")
    ncols = max(len(v) for v in rows.values())
    t_max = max(float(r.trajectory["t"][-1]) for v in rows.values() for r in v)
    cmap = _time_cmap()
    norm = mpl.colors.Normalize(0.0, max(t_max, 1e-6))
    # a shared window per column (same seed): every policy's paths on that seed
    limits = []
    for j in range(ncols):
        pts = [np.vstack([r.trajectory["robot"][:, :2], r.trajectory["pedestrian"][:, :2],
                          np.asarray(r.trajectory["robot_goal"])[None],
                          np.asarray(r.trajectory["ped_goal"])[None]])
               for v in rows.values() if j < len(v) for r in [v[j]]]
        p = np.vstack(pts)
        p = p[np.all(np.isfinite(p), axis=1)]
        lo, hi = p.min(axis=0) - 0.8, p.max(axis=0) + 0.8
        c, h = 0.5 * (lo + hi), 0.5 * max(hi - lo)
        limits.append((c - h, c + h))
    with mpl.rc_context({**PLOT_STYLE, "axes.spines.top": True, "axes.spines.right": True}):
        fig = new_figure(3.0 * ncols + 1.0, 3.0 * len(rows) + 0.7)
        axes = fig.subplots(len(rows), ncols, squeeze=False)
        for i, (name, eps) in enumerate(rows.items()):
            for j in range(ncols):
                ax = axes[i][j]
                if j >= len(eps):
                    ax.set_axis_off()
                    continue
                r = eps[j]
                _draw_episode(ax, r, cmap, norm, every)
                (x0, y0), (x1, y1) = limits[j]
                ax.set_xlim(x0, x1)
                ax.set_ylim(y0, y1)
                ax.set_aspect("equal")
                ax.tick_params(labelsize=8)
                _crossing_inset(ax, r, cmap, norm, every)
                outcome = (f"success, {r.time_to_goal:.1f} s" if r.success else
                           "collision" if r.collision else "timeout")
                ax.set_title(f"seed {r.seed}: {outcome}", fontsize=9)
                if j == 0:
                    ax.set_ylabel(f"{name}\ny (m)", fontsize=10)
                if i == len(rows) - 1:
                    ax.set_xlabel("x (m)")
        sm = mpl.cm.ScalarMappable(norm=norm, cmap=cmap)
        fig.colorbar(sm, ax=axes, label="time (s)", shrink=min(0.6, 2.2 / len(rows)),
                     pad=0.01, aspect=25)
        handles = [
            Line2D([], [], color="0.25", lw=2.0, marker="o", ms=5, mec="black",
                   label="robot"),
            Line2D([], [], color="0.25", lw=1.2, ls=(0, (4, 2)), marker="^", ms=5,
                   mec="black", label="pedestrian"),
            Line2D([], [], color="black", marker="o", ls="none", ms=8, mfc="none",
                   label="start"),
            Line2D([], [], color="black", marker="*", ls="none", ms=11, mfc="white",
                   label="robot goal"),
            Line2D([], [], color="black", marker="*", ls="none", ms=11, mfc="0.6",
                   label="pedestrian goal"),
            Line2D([], [], color="0.25", marker="+", ls="none", ms=7, mew=1.2,
                   label="crossing mean"),
            Line2D([], [], color="0.25", lw=1.0, label="1σ ellipse"),
            Line2D([], [], color="0.25", lw=0.8, ls=(0, (1, 1)), label="2σ ellipse"),
            Line2D([], [], color="#D55E00", marker="X", ls="none", ms=9, mec="black",
                   label="collision"),
        ]
        fig.legend(handles=handles, loc="outside lower center", ncols=5, frameon=False)
        return save_figure(fig, path)


def _marks(t: np.ndarray, every: float) -> np.ndarray:
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    return np.arange(0, len(t), max(1, round(every / dt)))


def _draw_episode(ax, r: EpisodeResult, cmap, norm, every, inset: bool = False):
    tr = r.trajectory
    t = tr["t"]
    marks = _marks(t, every)
    ms = 14 if inset else 18
    for key, ls, lw, marker in (("robot", "-", 1.8, "o"), ("pedestrian", (0, (4, 2)), 1.1,
                                                           "^")):
        xy = tr[key][:, :2]
        ax.plot(xy[:, 0], xy[:, 1], color="0.3", lw=lw, ls=ls, zorder=3,
                solid_capstyle="round")
        ax.scatter(xy[marks, 0], xy[marks, 1], c=t[marks], cmap=cmap, norm=norm,
                   marker=marker, s=ms, edgecolors="black", linewidths=0.4, zorder=4)
        if not inset:
            ax.plot(xy[0, 0], xy[0, 1], marker="o", ms=8, mfc="none", mec="black", zorder=5)
    if not inset:
        ax.plot(*tr["robot_goal"], marker="*", ms=13, mfc="white", mec="black", zorder=5)
        ax.plot(*tr["ped_goal"], marker="*", ms=13, mfc="0.6", mec="black", zorder=5)
    valid = tr["crossing_valid"]
    for idx in marks:
        if not valid[idx]:
            continue
        col = cmap(norm(t[idx]))
        mean, cov = tr["crossing_mean"][idx], tr["crossing_cov"][idx]
        for sig, lw, ls in ((1.0, 1.0, "-"), (2.0, 0.8, (0, (1, 1)))):
            e = _ellipse_points(mean, cov, sig)
            if e is not None:
                ax.plot(e[:, 0], e[:, 1], color=col, lw=lw, ls=ls, zorder=2)
        ax.plot(mean[0], mean[1], marker="+", color=col, ms=7 if inset else 6, mew=1.2,
                zorder=2)
    if r.collision:
        x, y = tr["robot"][-1, :2]
        ax.plot(x, y, marker="X", ms=10 if inset else 12, color="#D55E00", mec="black",
                mew=0.6, zorder=6)


def _crossing_inset(ax, r: EpisodeResult, cmap, norm, every, size: float = 0.4):
    """Zoom on the crossing estimates, in the panel corner with the fewest path points."""
    tr = r.trajectory
    marks = _marks(tr["t"], every)
    sel = marks[tr["crossing_valid"][marks]]
    if sel.size == 0:
        return None
    means = tr["crossing_mean"][sel]
    stds = np.sqrt(np.clip(np.stack([tr["crossing_cov"][sel, 0, 0],
                                     tr["crossing_cov"][sel, 1, 1]], axis=1), 0.0, None))
    lo = (means - 2.2 * stds).min(axis=0)
    hi = (means + 2.2 * stds).max(axis=0)
    centre = 0.5 * (lo + hi)
    half = max(0.75, 0.55 * float(np.max(hi - lo)))
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    if half > 0.3 * (x1 - x0):  # the ellipses are already large: no zoom needed
        return None
    pts = np.vstack([tr["robot"][:, :2], tr["pedestrian"][:, :2],
                     np.asarray(tr["robot_goal"])[None], np.asarray(tr["ped_goal"])[None],
                     means])
    fx = (pts[:, 0] - x0) / (x1 - x0)
    fy = (pts[:, 1] - y0) / (y1 - y0)
    zoom_f = ((centre[0] - x0) / (x1 - x0), (centre[1] - y0) / (y1 - y0))
    best, best_key = None, None
    for cx in (0.02, 0.98 - size):
        for cy in (0.02, 0.98 - size):
            inside = np.sum((fx > cx - 0.03) & (fx < cx + size + 0.03)
                            & (fy > cy - 0.03) & (fy < cy + size + 0.03))
            covers = (cx - 0.05 < zoom_f[0] < cx + size + 0.05
                      and cy - 0.05 < zoom_f[1] < cy + size + 0.05)
            key = (int(covers), int(inside))
            if best_key is None or key < best_key:
                best, best_key = (cx, cy), key
    ins = ax.inset_axes([best[0], best[1], size, size])
    _draw_episode(ins, r, cmap, norm, every, inset=True)
    ins.set_xlim(centre[0] - half, centre[0] + half)
    ins.set_ylim(centre[1] - half, centre[1] + half)
    ins.set_aspect("equal")
    ins.set_xticks([])
    ins.set_yticks([])
    for sp in ins.spines.values():
        sp.set_linewidth(0.6)
        sp.set_edgecolor("0.35")
    ins.set_facecolor("white")
    ins.text(0.03, 0.03, f"{2 * half:.1f} m", transform=ins.transAxes, fontsize=6.5,
             color="0.3", va="bottom", ha="left")
    ax.indicate_inset_zoom(ins, edgecolor="0.45", alpha=0.9, linewidth=0.6)
    return ins



def plot_sweep(sweep_result: dict, path: Path) -> Path:
    """Collision and success rate (95 % CIs) vs pedestrian heading std, per policy/method."""
    import matplotlib as mpl
    from matplotlib.lines import Line2D

    rows = sweep_result["rows"]
    names = list(dict.fromkeys(r["policy"] for r in rows))
    methods = list(dict.fromkeys(r["uncertainty"] for r in rows))
    styles = ("-", "--", ":", "-.")
    n_series = len(names) * len(methods)
    with mpl.rc_context(PLOT_STYLE):
        fig = new_figure(9.0, 3.6)
        axes = fig.subplots(1, 2)
        for ax, key, label in ((axes[0], "collision", "collision rate (%)"),
                               (axes[1], "success", "success rate (%)")):
            for i, name in enumerate(names):
                for j, method in enumerate(methods):
                    sel = sorted((r for r in rows if r["policy"] == name
                                  and r["uncertainty"] == method),
                                 key=lambda r: r["heading_std"])
                    if not sel:
                        continue
                    # dodge series sideways on the log axis so error bars do not overlap
                    shift = 1.0 + 0.025 * ((i * len(methods) + j) - (n_series - 1) / 2)
                    x = np.array([r["heading_std"] for r in sel]) * shift
                    y = np.array([100 * r["summary"][key]["rate"] for r in sel])
                    lo = np.array([100 * r["summary"][key]["ci"][0] for r in sel])
                    hi = np.array([100 * r["summary"][key]["ci"][1] for r in sel])
                    ax.errorbar(x, y, yerr=np.vstack([y - lo, hi - y]),
                                color=PALETTE[i % len(PALETTE)], ls=styles[j % len(styles)],
                                marker=MARKERS[i % len(MARKERS)], ms=5, capsize=2.5, lw=1.4,
                                elinewidth=0.8, markeredgecolor="black",
                                markeredgewidth=0.4)
            hs = sweep_result["heading_stds"]
            ax.set_xscale("log")
            ax.set_xticks(hs, [f"{h:g}" for h in hs])
            ax.minorticks_off()
            ax.set_xlabel("pedestrian heading noise std (rad)")
            ax.set_ylabel(label)
            ax.grid(True, color="0.9", linewidth=0.6)
            ax.set_axisbelow(True)
        axes[1].set_ylim(top=100.5)
        axes[0].set_ylim(bottom=-0.5)
        handles = [Line2D([], [], color=PALETTE[i % len(PALETTE)], marker=MARKERS[i % 8],
                          markeredgecolor="black", markeredgewidth=0.4, lw=1.4, label=n)
                   for i, n in enumerate(names)]
        handles += [Line2D([], [], color="0.3", ls=styles[j % len(styles)], lw=1.4,
                           label=m) for j, m in enumerate(methods)]
        fig.legend(handles=handles, loc="outside right center", frameon=False)
        n = sweep_result["n_episodes"]
        fig.suptitle(f"Robustness to pedestrian heading noise ({n} episodes per point, "
                     "95 % Wilson CIs)", fontsize=10)
        return save_figure(fig, path)

"""Tables 1-3 of the paper's Section 6, computed with :mod:`hrnav_env.core` (numpy only).

Each table function returns plain dataclasses of numbers; :mod:`hrnav_env.paper.report`
turns them into Markdown and JSON next to the paper's printed values
(:mod:`hrnav_env.paper.reference`).

"Computed" values are the library's transformations: statistical linearization
(``P = J S J^T``, eq 13-24 and 29-33), the sigma-point transformation (eq 37-42), the
Takagi-Sugeno fuzzy linearization (eq 25-26) and the inverse (eq 27-28, 59). "Measured"
values are seeded Monte Carlo: ``samples`` input draws ``x = mean + L z``, ``z`` standard
normal from ``numpy.random.default_rng(seed)``, each intersected exactly (eq 3-5) or with
the fuzzy model (eq 7), and their sample statistics with standard errors. One set of
draws ``z`` serves every column of a table (common random numbers), so differences
between columns are not sampling noise.

Heavy tails: the crossing has Cauchy-like tails (a sine of the heading difference in the
denominator), so its sample variance converges only when near-parallel draws are
practically impossible. :func:`measure` checks the *parallel margin* (distance of the mean
heading difference from parallel in standard deviations, see
:mod:`hrnav_env.core.monte_carlo`) and uses the robust estimates (median, MAD scale,
Gnanadesikan-Kettenring correlation) below :data:`MIN_PARALLEL_MARGIN`, saying so in the
result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hrnav_env.core import estimate_crossing
from hrnav_env.core._checks import check_int, check_positive, psd_cholesky
from hrnav_env.core.fuzzy import TSCrossingModel, _check_membership, _check_sector, get_model
from hrnav_env.core.geometry import crossing_point
from hrnav_env.core.inverse import (
    linearization_inverse,
    linearization_inverse_cov,
    sigma_point_inverse,
)
from hrnav_env.core.monte_carlo import (
    MAD_STD_SE_FACTOR,
    parallel_margin,
    robust_moments,
    sample_moments,
)
from hrnav_env.core.sigma_points import sigma_points, sigma_weights

from . import reference as ref
from .reference import FINE_SECTORS, TABLE1_COLUMNS, TABLE2
from .scenario import (
    DEFAULT_HEADING_MODE,
    HEADING_MODES,
    PAPER_HEADING_STD,
    PAPER_INPUT,
    PAPER_POSITION_STD,
    MovingScenario,
    input_cov,
)

#: Below this parallel margin the plain sample moments are not trusted (see module docstring).
MIN_PARALLEL_MARGIN = 5.0

#: Largest number of (query, rule) pairs a fuzzy Monte-Carlo block evaluates at once.
_FUZZY_BLOCK = 2_000_000

#: Membership widths (Gaussian sigma, bell a) tried by :func:`fit_widths`, as fractions of
#: the sector size: 0.2 .. 0.75 in steps of 0.025 (0.5 is the fuzzy model's default).
WIDTH_FRACTIONS = tuple(round(0.2 + 0.025 * i, 3) for i in range(23))

#: Monte-Carlo draws per evaluation of :func:`fit_widths`. The fit separates residuals of
#: 10 % and more; at 2,000 draws a std has a relative standard error of about 1.6 %.
FIT_SAMPLES = 2000

#: Memberships whose width :func:`fit_widths` fits (the paper's two shapes).
FITTED_MEMBERSHIPS = ("gaussian", "bell")

#: Accepted :attr:`ReproductionConfig.width_fraction`: narrower sets leave gaps between the
#: rule centres, wider ones blur neighbouring sectors into one.
WIDTH_FRACTION_RANGE = (0.05, 2.0)


@dataclass(frozen=True)
class ReproductionConfig:
    """Settings of the reproduction (defaults: the paper's Section 6).

    Attributes
    ----------
    seed : int
        Seed of every Monte-Carlo draw (>= 0).
    samples : int
        Monte-Carlo draws per "measured" value (>= 100). The paper does not state its
        sample size; standard errors scale as ``1 / sqrt(samples)``.
    heading_std : float
        Heading noise (rad) of Tables 2-3 (paper: 0.02).
    position_std : float
        Noise of each position coordinate (m) in the 6-input row of Table 2 (paper: 0.02).
    table1_stds : tuple of float
        Input stds of Table 1 (paper: 0.02 and 0.05 rad).
    sectors : tuple of float
        Fuzzy sector sizes in degrees (paper: 60, 30, 15, 7.5).
    memberships : tuple of str
        Membership shapes of Table 1 (paper: Gaussian and generalised bell).
    filter_runs : int
        Independent Kalman-filter runs of the tracked moving scenario (>= 10).
    heading_mode : str
        How the moving scenario's headings follow the motion (see
        :mod:`hrnav_env.paper.scenario`; default ``"motion"``, the text read literally).
    width_fraction : float or None
        Width of the Gaussian (sigma) and bell (a) sets as a fraction of the sector size,
        for Table 1 and Figures 9-10. ``None`` (default): fitted per shape to the paper's
        fine-sector values (:func:`fit_widths`); ``0.5`` is the fuzzy model's default.
        Triangular sets always use their default width.
    """

    seed: int = 0
    samples: int = 100_000
    heading_std: float = PAPER_HEADING_STD
    position_std: float = PAPER_POSITION_STD
    table1_stds: tuple[float, ...] = (0.02, 0.05)
    sectors: tuple[float, ...] = (60.0, 30.0, 15.0, 7.5)
    memberships: tuple[str, ...] = ("gaussian", "bell")
    filter_runs: int = 500
    heading_mode: str = DEFAULT_HEADING_MODE
    width_fraction: float | None = None

    def __post_init__(self) -> None:
        check_int(self.seed, "seed", 0)
        check_int(self.samples, "samples", 100)
        check_int(self.filter_runs, "filter_runs", 10)
        check_positive(self.heading_std, "heading_std")
        check_positive(self.position_std, "position_std")
        if not self.table1_stds:
            raise ValueError("table1_stds must not be empty")
        for s in self.table1_stds:
            check_positive(s, "table1_stds entry")
        # the fuzzy model's own checks, reported under this config's field names
        for field_name, values, check in (("sectors", self.sectors, _check_sector),
                                          ("memberships", self.memberships,
                                           _check_membership)):
            if not values:
                raise ValueError(f"{field_name} must not be empty")
            for v in values:
                try:
                    check(v)
                except ValueError as exc:
                    raise ValueError(f"{field_name}: {exc}") from None
        MovingScenario(heading_mode=self.heading_mode)  # validates heading_mode
        if self.width_fraction is not None:
            lo, hi = WIDTH_FRACTION_RANGE
            f = check_positive(self.width_fraction, "width_fraction")
            if not lo <= f <= hi:
                raise ValueError(f"width_fraction must be in [{lo:g}, {hi:g}] (width / sector "
                                 f"size); got {self.width_fraction!r}")


# ----------------------------------------------------------------------------- moments


@dataclass(frozen=True)
class Moments:
    """Mean, covariance, stds and correlation of the crossing point, with standard errors.

    ``std_se`` and ``rho_se`` are ``None`` for computed (not sampled) values. ``estimator``
    is ``"exact"`` (computed), ``"sample"`` (plain sample moments) or ``"robust"``.
    """

    mean: np.ndarray
    cov: np.ndarray
    estimator: str = "exact"
    std_se: np.ndarray | None = None
    rho_se: float | None = None
    cov_se: np.ndarray | None = None
    n: int | None = None
    note: str = ""

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(np.maximum(np.diag(self.cov), 0.0))

    @property
    def rho(self) -> float:
        s = self.std
        return float(self.cov[0, 1] / (s[0] * s[1])) if s[0] > 0 and s[1] > 0 else 0.0

    def to_dict(self) -> dict:
        out = dict(mean=self.mean.tolist(), cov=self.cov.tolist(), std=self.std.tolist(),
                   rho=self.rho, estimator=self.estimator)
        if self.std_se is not None:
            out.update(std_se=np.asarray(self.std_se).tolist(), rho_se=self.rho_se,
                       cov_se=np.asarray(self.cov_se).tolist(), n=self.n)
        if self.note:
            out["note"] = self.note
        return out


def computed(mean, cov) -> Moments:
    """:class:`Moments` of a computed (not sampled) estimate."""
    return Moments(np.asarray(mean, dtype=float), np.asarray(cov, dtype=float))


def estimate(x, cov, method: str, **params) -> Moments:
    """:func:`hrnav_env.core.estimate_crossing` as :class:`Moments`."""
    est = estimate_crossing(x, cov, method, **params)
    return computed(est.mean, est.cov)


def draw_inputs(x, cov, samples: int, seed: int) -> np.ndarray:
    """``samples`` draws of ``N(x, cov)`` (samples, 6); zero-variance inputs stay exact.

    The standard-normal draws depend only on ``(samples, seed)``, so every table column
    drawn with the same pair shares them (common random numbers).
    """
    chol, ok = psd_cholesky(np.asarray(cov, dtype=float))
    if not ok:
        raise ValueError("cov must be positive semi-definite")
    z = np.random.default_rng(seed).standard_normal((samples, 6))
    return np.asarray(x, dtype=float) + z @ chol.T


def measure(points: np.ndarray, *, margin: float = math.inf) -> Moments:
    """Sample statistics of crossing points (N, 2) with standard errors.

    Plain moments (``ddof = 1``; std errors from fourth moments, correlation error
    ``(1 - rho^2) / sqrt(N)``) unless ``margin`` (the inputs' parallel margin) is below
    :data:`MIN_PARALLEL_MARGIN`, where the sample variance does not converge and the
    robust estimates are returned instead (Gaussian-reference standard errors).
    """
    n = points.shape[0]
    if margin < MIN_PARALLEL_MARGIN:
        loc, std, rho, cov, _ = robust_moments(points)
        se = MAD_STD_SE_FACTOR * std / math.sqrt(n)
        return Moments(loc, cov, "robust", se, (1 - rho**2) / math.sqrt(n),
                       np.full((2, 2), np.nan), n,
                       f"parallel margin {margin:.1f} < {MIN_PARALLEL_MARGIN:g}: the sample "
                       "variance does not converge; robust median / MAD / GK estimates")
    mu, cov, cov_se, _ = sample_moments(points)
    std = np.sqrt(np.diag(cov))
    std_se = np.diag(cov_se) / (2.0 * std)
    rho = cov[0, 1] / (std[0] * std[1])
    return Moments(mu, cov, "sample", std_se, (1 - rho**2) / math.sqrt(n), cov_se, n)


def measure_exact(x, cov, samples: int, seed: int) -> Moments:
    """Monte-Carlo "measured" moments of the exact crossing (eq 3-5) for ``N(x, cov)``."""
    pts = crossing_point(draw_inputs(x, cov, samples, seed)).point
    return measure(pts, margin=float(parallel_margin(np.asarray(x, float), cov)))


def fuzzy_points(model, draws: np.ndarray) -> np.ndarray:
    """Fuzzy crossing (eq 7) of input draws (N, 6), in blocks that bound the memory."""
    block = max(1, _FUZZY_BLOCK // model.active_rules)
    return np.concatenate([model.point(draws[i:i + block])
                           for i in range(0, draws.shape[0], block)])


def relative_error(ours: float, paper: float) -> float:
    """``(ours - paper) / |paper|`` (inf if the paper's value is 0)."""
    return (ours - paper) / abs(paper) if paper != 0 else math.inf


# ----------------------------------------------------------------------------- convergence

#: Heading stds (rad) of :func:`convergence_study`: the paper's two and two with heavy tails.
CONVERGENCE_STDS = (0.02, 0.05, 0.15, 0.3)


def convergence_study(config: ReproductionConfig | None = None) -> list[dict]:
    """Does the Monte-Carlo "measured" std converge? Plain vs robust std of ``x_c`` by sample size.

    At the static scenario, for each heading std in :data:`CONVERGENCE_STDS`: the parallel
    margin, the linearized std (eq 13), and the plain sample std and the robust (MAD) std
    of the first ``N/100``, ``N/10`` and ``N`` draws (``N = samples``, at least 100 each),
    plus which estimator :func:`measure` uses. With a large margin both settle on the same
    value; below :data:`MIN_PARALLEL_MARGIN` the plain std keeps growing with ``N`` (the
    variance does not exist) while the robust one settles.
    """
    config = ReproductionConfig() if config is None else config
    n_all = config.samples
    sizes = sorted({max(100, n_all // 100), max(100, n_all // 10), n_all})
    out = []
    for std in CONVERGENCE_STDS:
        cov = input_cov(std)
        pts = crossing_point(draw_inputs(PAPER_INPUT, cov, n_all, config.seed)).point
        margin = float(parallel_margin(PAPER_INPUT, cov))
        plain, robust = [], []
        for n in sizes:
            _, c, _, _ = sample_moments(pts[:n])
            _, rs, _, _, _ = robust_moments(pts[:n])
            plain.append(float(np.sqrt(c[0, 0])))
            robust.append(float(rs[0]))
        out.append(dict(heading_std=std, parallel_margin=margin,
                        linearization_std_xc=float(estimate(PAPER_INPUT, cov,
                                                            "linearization").std[0]),
                        sizes=sizes, sample_std_xc=plain, robust_std_xc=robust,
                        estimator=measure(pts[:100], margin=margin).estimator))
    return out


# ----------------------------------------------------------------------------- widths


@dataclass(frozen=True)
class WidthFit:
    """The membership width of one shape fitted to the paper's fine-sector columns.

    ``fraction`` is the width (Gaussian sigma, bell a) over the sector size at the smallest
    ``residual``: the RMS relative difference between our fuzzy *measured* std_xc, std_yc
    and the paper's, over the paper's columns ``columns`` (0-based) of this shape with a
    sector in :data:`~hrnav_env.paper.reference.FINE_SECTORS`. ``curve`` lists
    ``(fraction, residual)`` for every fraction tried.
    """

    membership: str
    fraction: float
    residual: float
    columns: tuple[int, ...]
    n_values: int
    curve: tuple[tuple[float, float], ...]

    def to_dict(self) -> dict:
        return dict(membership=self.membership, fraction=self.fraction,
                    residual=self.residual, paper_columns=[i + 1 for i in self.columns],
                    n_values=self.n_values, curve=[list(c) for c in self.curve])


def fit_widths(config: ReproductionConfig | None = None, columns=TABLE1_COLUMNS,
               cache: dict | None = None) -> dict[str, WidthFit]:
    """Fit the membership width of each shape to the paper's fuzzy "measured" stds.

    The paper does not give its widths, and its fine-sector fuzzy measured stds (e.g.
    0.061 at 15 deg and 0.225 at 7.5 deg against an exact 0.138) show a ripple that
    sets of width sector / 2 are too smooth to produce. For every shape of ``columns``
    (the paper's column reading) in :data:`FITTED_MEMBERSHIPS`, a 1-D grid search over
    :data:`WIDTH_FRACTIONS` minimises the RMS relative difference of our fuzzy measured
    std_xc and std_yc from the paper's over that shape's columns with a sector in
    :data:`~hrnav_env.paper.reference.FINE_SECTORS` (coarse sectors are dominated by the
    fuzzy model's offset, not its width). Monte Carlo with ``min(samples, FIT_SAMPLES)``
    draws of ``config.seed`` (the tables' draws: common random numbers). ``cache`` (a dict)
    shares evaluations between calls, e.g. for both column readings.
    """
    config = ReproductionConfig() if config is None else config
    cache = {} if cache is None else cache
    n = min(config.samples, FIT_SAMPLES)
    fits = {}
    for membership in FITTED_MEMBERSHIPS:
        cols = tuple(i for i, (_, m, sector) in enumerate(columns)
                     if m == membership and sector in FINE_SECTORS)
        if not cols:
            continue
        curve = []
        for frac in WIDTH_FRACTIONS:
            rel = []
            for i in cols:
                std, _, sector = columns[i]
                key = (std, membership, sector, frac, n, config.seed)
                if key not in cache:
                    model = TSCrossingModel(sector, membership, frac * sector)
                    draws = draw_inputs(PAPER_INPUT, input_cov(std), n, config.seed)
                    cache[key] = measure(fuzzy_points(model, draws)).std
                ours = cache[key]
                for q, quantity in enumerate(("std_xc", "std_yc")):
                    rel.append(relative_error(float(ours[q]),
                                              ref.TABLE1[("fuzzy", "measured", quantity)][i]))
            curve.append((frac, float(np.sqrt(np.mean(np.square(rel))))))
        best = min(curve, key=lambda c: c[1])
        fits[membership] = WidthFit(membership, best[0], best[1], cols, 2 * len(cols),
                                    tuple(curve))
    return fits


def table1_widths(config: ReproductionConfig,
                  fits: dict[str, WidthFit] | None = None) -> dict[str, float | None]:
    """Width fraction per membership of ``config`` (``None``: the fuzzy model's default).

    ``config.width_fraction`` if set, else the fitted fraction of ``fits`` (computed with
    :func:`fit_widths` when not given) for the shapes the paper prints.
    """
    out: dict[str, float | None] = {}
    for membership in config.memberships:
        if membership not in FITTED_MEMBERSHIPS:
            out[membership] = None
        elif config.width_fraction is not None:
            out[membership] = float(config.width_fraction)
        else:
            fits = fit_widths(config) if fits is None else fits
            fit = fits.get(membership)
            out[membership] = None if fit is None else fit.fraction
    return out


def fuzzy_model(sector: float, membership: str, fraction: float | None):
    """The shared fuzzy model of a sector and shape with width ``fraction * sector``."""
    if fraction is None:
        return get_model(float(sector), membership)
    return get_model(float(sector), membership, width=float(fraction) * float(sector))


# ----------------------------------------------------------------------------- Table 1


@dataclass(frozen=True)
class Table1Column:
    """One column of Table 1: a sector size, a membership shape and an input std.

    ``crossing_error`` is the distance (m) between the fuzzy and the exact crossing at the
    scenario; ``surface_rms`` the RMS of that distance over a ``+-3 sigma`` heading grid
    (21 x 21), i.e. where the draws fall; ``cov_error`` the relative Frobenius error of the
    fuzzy computed covariance against the exact linearization.
    """

    input_std: float
    membership: str
    sector_deg: float
    active_rules: int
    nonfuzzy_computed: Moments
    fuzzy_computed: Moments
    nonfuzzy_measured: Moments
    fuzzy_measured: Moments
    crossing_error: float
    surface_rms: float
    cov_error: float
    paper_index: int | None = None
    width_deg: float | None = None

    def to_dict(self) -> dict:
        return dict(
            input_std=self.input_std, membership=self.membership, sector_deg=self.sector_deg,
            width_deg=self.width_deg,
            active_rules=self.active_rules, paper_column=self.paper_index,
            nonfuzzy_computed=self.nonfuzzy_computed.to_dict(),
            fuzzy_computed=self.fuzzy_computed.to_dict(),
            nonfuzzy_measured=self.nonfuzzy_measured.to_dict(),
            fuzzy_measured=self.fuzzy_measured.to_dict(),
            crossing_error=self.crossing_error, surface_rms=self.surface_rms,
            cov_error=self.cov_error,
        )


def _surface_rms(model, x: np.ndarray, std: float, n: int = 21) -> float:
    g = np.linspace(-3.0 * std, 3.0 * std, n)
    grid = np.broadcast_to(x, (n, n, 6)).copy()
    grid[..., 0] += g[:, None]
    grid[..., 1] += g[None, :]
    d = model.point(grid) - crossing_point(grid).point
    return float(np.sqrt(np.mean(np.sum(d * d, axis=-1))))


def table1(config: ReproductionConfig | None = None,
           widths: dict[str, float | None] | None = None) -> list[Table1Column]:
    """Table 1: fuzzy vs non-fuzzy statistical linearization, computed and measured.

    For every input std, membership and sector of ``config``: the exact linearization
    (eq 13-24), the fuzzy linearization (eq 25-26) of :func:`~hrnav_env.core.fuzzy.get_model`,
    and Monte Carlo of the exact (eq 3-5) and the fuzzy (eq 7) crossing over the same draws.
    ``widths`` maps each membership to its width fraction (:func:`table1_widths`, computed
    when not given). Columns the paper prints (in the reading of
    :data:`~hrnav_env.paper.reference.TABLE1_COLUMNS`) carry its column index in
    ``paper_index``.
    """
    config = ReproductionConfig() if config is None else config
    widths = table1_widths(config) if widths is None else widths
    x = PAPER_INPUT
    out: list[Table1Column] = []
    for std in config.table1_stds:
        cov = input_cov(std)
        draws = draw_inputs(x, cov, config.samples, config.seed)
        margin = float(parallel_margin(x, cov))
        exact_pts = crossing_point(draws).point
        nonfuzzy_c = estimate(x, cov, "linearization")
        nonfuzzy_m = measure(exact_pts, margin=margin)
        exact_point = crossing_point(x).point
        for membership in config.memberships:
            for sector in config.sectors:
                model = fuzzy_model(sector, membership, widths.get(membership))
                f_mean, f_cov = model.linearize(x, cov)
                f_pts = fuzzy_points(model, draws)
                # the fuzzy consequents are bounded, so the fuzzy sample has no Cauchy tail
                fuzzy_m = measure(f_pts)
                paper_index = next((i for i, c in enumerate(TABLE1_COLUMNS)
                                    if np.isclose(c[0], std) and c[1] == membership
                                    and np.isclose(c[2], sector)), None)
                out.append(Table1Column(
                    input_std=float(std), membership=membership, sector_deg=float(sector),
                    active_rules=model.active_rules,
                    nonfuzzy_computed=nonfuzzy_c, fuzzy_computed=computed(f_mean, f_cov),
                    nonfuzzy_measured=nonfuzzy_m, fuzzy_measured=fuzzy_m,
                    crossing_error=float(np.linalg.norm(model.point(x) - exact_point)),
                    surface_rms=_surface_rms(model, x, std),
                    cov_error=float(np.linalg.norm(f_cov - nonfuzzy_c.cov)
                                    / np.linalg.norm(nonfuzzy_c.cov)),
                    paper_index=paper_index, width_deg=model.width_deg,
                ))
    return out


# ----------------------------------------------------------------------------- Table 2


@dataclass(frozen=True)
class Table2Row:
    """One row of Table 2: computed and measured crossing (or, for the inverse, input) moments."""

    key: str
    label: str
    computed: Moments
    measured: Moments | None
    paper_key: str | None = None
    detail: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return dict(key=self.key, label=self.label, paper_row=self.paper_key,
                    computed=self.computed.to_dict(),
                    measured=None if self.measured is None else self.measured.to_dict(),
                    detail=self.detail)


@dataclass(frozen=True)
class Table2:
    rows: list[Table2Row]
    sigma_sensitivity: list[dict]

    def row(self, key: str) -> Table2Row:
        return next(r for r in self.rows if r.key == key)

    def to_dict(self) -> dict:
        return dict(rows=[r.to_dict() for r in self.rows],
                    sigma_sensitivity=self.sigma_sensitivity)


def table2(config: ReproductionConfig | None = None) -> Table2:
    """Table 2: 2 and 6 inputs by sigma points and linearization; direct and inverse solution.

    Rows: 2 inputs by sigma points (eq 37-42) and by statistical linearization (eq 13-24);
    6 inputs (``position_std`` on each position coordinate) by both (eq 29-33, Section 5.7);
    the direct solution (linearization at ``heading_std``) and its inverse (eq 27-28 and the
    sigma-point inverse, eq 59), whose "measured" covariance is the sample covariance of
    heading draws with the recovered stds; plus the inverse of the paper's *printed* direct
    covariance. ``sigma_sensitivity`` lists the 2-input sigma-point stds for several
    ``alpha`` (and Julier's set) because eq 38's weights are ambiguous.
    """
    config = ReproductionConfig() if config is None else config
    x = PAPER_INPUT
    cov2 = input_cov(config.heading_std)
    cov6 = input_cov(config.heading_std, config.position_std)
    m2 = measure_exact(x, cov2, config.samples, config.seed)
    m6 = measure_exact(x, cov6, config.samples, config.seed)
    lin2 = estimate(x, cov2, "linearization")
    rows = [
        Table2Row("2in_sigma", "2 inputs, sigma points", estimate(x, cov2, "sigma_point"), m2,
                  "2 inputs, sigma points"),
        Table2Row("2in_lin", "2 inputs, stat. lin.", lin2, m2, "2 inputs, stat. lin."),
        Table2Row("6in_sigma", "6 inputs, sigma points", estimate(x, cov6, "sigma_point"), m6,
                  "6 inputs"),
        Table2Row("6in_lin", "6 inputs, stat. lin.", estimate(x, cov6, "linearization"), m6),
        Table2Row("direct", "Direct solution (stat. lin.)", lin2, m2, "direct solution"),
    ]

    # inverse: the heading stds that give the direct solution's output stds back
    inv = linearization_inverse(x, lin2.std)
    inv_sp = sigma_point_inverse(x, estimate(x, cov2, "sigma_point").std)
    rec = np.asarray(inv.input_std, dtype=float)
    rec_cov = np.diag(rec**2)
    rec_cov6 = np.diag([*rec**2, 0.0, 0.0, 0.0, 0.0])
    draws = draw_inputs(x, rec_cov6, config.samples, config.seed)
    closed_loop = measure(crossing_point(draws).point,
                          margin=float(parallel_margin(x, rec_cov6)))
    rows.append(Table2Row(
        "inverse", "Inverse solution (eq 27-28)", computed(x[:2], rec_cov),
        measure(draws[:, :2]), "inverse solution",
        detail=dict(
            target_output_std=lin2.std.tolist(),
            linearization_input_std=rec.tolist(), linearization_feasible=bool(inv.feasible),
            sigma_point_input_std=np.asarray(inv_sp.input_std).tolist(),
            sigma_point_converged=bool(inv_sp.converged),
            closed_loop_output_std=closed_loop.std.tolist(),
            closed_loop_output_std_se=np.asarray(closed_loop.std_se).tolist(),
        )))

    # the paper's own printed direct covariance, inverted
    p_direct = np.array(TABLE2["direct solution"]["P"])
    std_direct = np.sqrt(np.diag(p_direct))
    inv_p = linearization_inverse(x, std_direct)
    fit_p = linearization_inverse_cov(x, p_direct)
    rows.append(Table2Row(
        "inverse_of_printed", "Inverse of the paper's printed direct P",
        computed(x[:2], np.diag(np.asarray(inv_p.input_std) ** 2)), None, None,
        detail=dict(
            printed_direct_P=p_direct.tolist(),
            std_inverse_input_std=np.asarray(inv_p.input_std).tolist(),
            std_inverse_feasible=bool(inv_p.feasible),
            cov_fit_input_std=np.asarray(fit_p.input_std).tolist(),
            cov_fit_residual=float(fit_p.residual),
            cov_fit_relative_residual=float(fit_p.residual / np.linalg.norm(p_direct)),
        )))

    sens = []
    for kind, alpha in (("merwe", 1e-3), ("merwe", 1e-2), ("merwe", 0.1), ("merwe", 0.5),
                        ("merwe", 1.0), ("julier", 1.0)):
        params = dict(kind=kind) if kind == "julier" else dict(kind=kind, alpha=alpha)
        est = estimate(x, cov2, "sigma_point", **params)
        w0 = float(sigma_weights(2, "merwe", alpha)[1][0]) if kind == "merwe" else None
        sens.append(dict(kind=kind, alpha=alpha if kind == "merwe" else None,
                         w0_eq38=w0, std=est.std.tolist(), rho=est.rho))
    for alpha in (1e-2, 1e-3):
        mean, cov_l = literal_eq42(x, config.heading_std, alpha)
        m = computed(mean, cov_l)
        sens.append(dict(kind="eq 38/42 literal", alpha=alpha,
                         w0_eq38=float(sigma_weights(2, "merwe", alpha)[1][0]),
                         std=m.std.tolist(), rho=m.rho))
    return Table2(rows, sens)


def literal_eq42(x, heading_std: float, alpha: float, kappa: float = 0.0):
    """The paper's eq 38-42 taken literally for the 2-input case.

    Points ``x^0 = x`` and ``x +- sqrt(n / (1 - W0) P)`` columns with ``W0 = lambda / (n +
    lambda)``, ``lambda = alpha^2 (n + kappa) - n``, ``W^j = (1 - W0) / 2n``, and the *same*
    weights on the mean and the covariance (eq 42; the scaled transformation adds
    ``1 - alpha^2 + beta`` to the centre's covariance weight). Returns ``(mean, cov)``.
    """
    x = np.asarray(x, dtype=float)
    # the library's points (eq 38-39: spread sqrt(n / (1 - W0)) = sqrt(n + lambda)) ...
    heading_pts, wm, _ = sigma_points(x[:2], np.eye(2) * heading_std**2, "merwe", alpha,
                                      0.0, kappa)
    pts = np.broadcast_to(x, (heading_pts.shape[0], 6)).copy()
    pts[:, :2] = heading_pts
    images = crossing_point(pts).point
    # ... with the mean weights on the covariance too, as eq 42 is printed
    mean = wm @ images
    d = images - mean
    return mean, np.einsum("j,ja,jb->ab", wm, d, d)


# ----------------------------------------------------------------------------- Table 3


@dataclass(frozen=True)
class Table3Row:
    """One instant of the moving scenario: its inputs and the crossing's moments."""

    time: float
    inputs: np.ndarray
    sigma_point: Moments
    linearization: Moments
    measured: Moments
    valid: bool

    def to_dict(self) -> dict:
        return dict(time=self.time, inputs=self.inputs.tolist(),
                    sigma_point=self.sigma_point.to_dict(),
                    linearization=self.linearization.to_dict(),
                    measured=self.measured.to_dict(), valid=self.valid)


@dataclass(frozen=True)
class TrackedRow:
    """The crossing estimated from UKF-tracked agents at one instant (see :func:`tracked_rows`).

    ``computed_std`` is the median over the filter runs of the sigma-point crossing std from
    each run's posterior; ``measured`` the spread over the runs of the crossing at the
    posterior means; ``heading_std_filter`` / ``heading_std_actual`` the robot's posterior
    heading std (median) and the actual spread of its heading estimate.
    """

    time: float
    computed_std: np.ndarray
    measured: Moments
    bias: np.ndarray
    heading_std_filter: float
    heading_std_actual: float

    def to_dict(self) -> dict:
        return dict(time=self.time, computed_std=self.computed_std.tolist(),
                    measured=self.measured.to_dict(), bias=self.bias.tolist(),
                    heading_std_filter=self.heading_std_filter,
                    heading_std_actual=self.heading_std_actual)


@dataclass(frozen=True)
class Table3:
    heading_mode: str
    rows: list[Table3Row]
    alternatives: dict
    tracked: list[TrackedRow]
    tracker: dict
    heading_search: list[dict] = field(default_factory=list)

    def to_dict(self) -> dict:
        return dict(heading_mode=self.heading_mode, rows=[r.to_dict() for r in self.rows],
                    alternatives=self.alternatives,
                    tracked=[r.to_dict() for r in self.tracked], tracker=self.tracker,
                    heading_search=self.heading_search)


#: :func:`heading_search` scans heading pairs within this half-width (rad) of the reading's
#: headings -- enough to hold the printed start headings and the directions of motion of
#: every reading -- on a grid of this step (rad), then refines around the best pair.
HEADING_SEARCH_WINDOW = 0.7
HEADING_SEARCH_STEP = 0.005


def cov_residual(cov, target) -> np.ndarray:
    """Relative Frobenius distance ``|cov - target| / |target|`` of (..., 2, 2) matrices."""
    target = np.asarray(target, dtype=float)
    return np.linalg.norm(np.asarray(cov) - target, axis=(-2, -1)) / np.linalg.norm(target)


def heading_search(moving: MovingScenario, heading_std: float, printed=None) -> list[dict]:
    """Which heading pair comes closest to the paper's printed Table 3 covariance?

    At each instant of ``moving`` the positions are the scenario's; the headings
    ``(phi_R, phi_H)`` are scanned over a ``+-HEADING_SEARCH_WINDOW`` grid (step
    :data:`HEADING_SEARCH_STEP`) around the reading's headings and refined ten times finer
    around the best point; the covariance is the linearization at ``heading_std`` (the
    sigma points agree with it to 0.04 %). Returns per instant the best pair, its relative
    Frobenius residual to the printed ``P`` (:func:`cov_residual`) and the residual at the
    reading's own headings. A residual of a few per cent or more at the best pair means no
    heading pair reproduces the printed ``P``.
    """
    printed = [r["P"] for r in ref.TABLE3] if printed is None else printed
    cov = input_cov(heading_std)
    out = []
    for t, p_paper in zip(moving.times, printed, strict=True):
        x = moving.inputs_at(t)
        centre, half, step = x[:2], HEADING_SEARCH_WINDOW, HEADING_SEARCH_STEP
        for _ in range(2):
            g = np.arange(-half, half + 0.5 * step, step)
            pr, ph = np.meshgrid(centre[0] + g, centre[1] + g, indexing="ij")
            grid = np.broadcast_to(x, (*pr.shape, 6)).copy()
            grid[..., 0], grid[..., 1] = pr, ph
            res = cov_residual(estimate_crossing(grid, cov, "linearization").cov, p_paper)
            res = np.where(np.isfinite(res), res, np.inf)
            k = np.unravel_index(int(np.argmin(res)), res.shape)
            centre = grid[k][:2]
            half, step = 2.0 * step, step / 10.0
        best = grid[k]
        est = estimate_crossing(best, cov, "linearization")
        used = cov_residual(estimate_crossing(x, cov, "linearization").cov, p_paper)
        out.append(dict(time=float(t), used_headings=x[:2].tolist(),
                        best_headings=best[:2].tolist(), best_residual=float(res[k]),
                        used_residual=float(used), best_cov=est.cov.tolist(),
                        best_valid=bool(crossing_point(best).valid)))
    return out


#: Random walks of the trackers in :func:`tracked_rows` (rad/sqrt(s), (m/s)/sqrt(s), m/sqrt(s)):
#: wide enough for the velocity jumps of the moving scenario at every second.
TRACKER_WALKS = dict(heading_walk_std=0.05, speed_walk_std=0.1, position_walk_std=0.01)

# robot and human blocks of the 6-input order (phi_R, phi_H, x_R, y_R, x_H, y_H)
_BLOCKS = ((0, 2, 3), (1, 4, 5))


def tracked_rows(moving: MovingScenario, heading_std: float, position_std: float,
                 runs: int, seed: int) -> tuple[list[TrackedRow], dict]:
    """The moving scenario with the headings and positions *estimated* by unscented Kalman
    filters (eq 37-48) -- the pipeline ``HRCrossing-v0`` uses.

    Each agent is measured every ``moving.dt`` (on a grid through the table's instants)
    with noise ``heading_std`` on the heading and ``position_std`` on each coordinate and
    tracked by an :class:`~hrnav_env.core.kalman.AgentTracker` (state heading, position,
    speed; walks :data:`TRACKER_WALKS`), ``runs`` independent runs in one batch. At each
    instant the crossing is estimated from the two posteriors by sigma points over all six
    inputs (eq 37-42, Section 5.7). Computed vs measured then checks the whole chain: the
    filters' covariances against the actual spread of their estimates.
    """
    from hrnav_env.core.kalman import AgentTracker

    rng = np.random.default_rng(seed)
    first = min(moving.times) % moving.dt
    n_steps = round((max(moving.times) - first) / moving.dt)
    ts = first + moving.dt * np.arange(n_steps + 1)
    truth = moving.inputs_at(ts)
    noise = np.array([heading_std, position_std, position_std])
    speeds = (math.hypot(*moving.robot_velocity), math.hypot(*moving.human_velocity))
    trackers = [AgentTracker(heading_std, position_std, **TRACKER_WALKS) for _ in _BLOCKS]

    def measure_agent(k: int, block) -> np.ndarray:
        return truth[k, list(block)] + rng.standard_normal((runs, 3)) * noise

    for trk, block, v0 in zip(trackers, _BLOCKS, speeds, strict=True):
        trk.initialize(measure_agent(0, block), v0=v0)
    # the grid starts at first = t_1 mod dt, so every instant falls on a step
    wanted = {round((t - first) / moving.dt) for t in moving.times}
    if any(abs(first + k * moving.dt - t) > 1e-9 * max(1.0, t)
           for k, t in zip(sorted(wanted), sorted(moving.times), strict=True)):
        raise ValueError("moving.times must be equally offset from the dt grid "
                         f"(t mod dt the same for all); got {moving.times} with dt={moving.dt}")
    rows = []
    for k in range(1, len(ts)):
        for trk, block in zip(trackers, _BLOCKS, strict=True):
            trk.step(measure_agent(k, block), moving.dt)
        if k not in wanted:
            continue
        mean = np.empty((runs, 6))
        cov = np.zeros((runs, 6, 6))
        for trk, block in zip(trackers, _BLOCKS, strict=True):
            m, p = trk.heading_position_cov()
            mean[:, list(block)] = m
            cov[:, np.array(block)[:, None], np.array(block)[None, :]] = p
        est = estimate_crossing(mean, cov, "sigma_point")
        pts = crossing_point(mean).point
        meas = measure(pts)
        heading_err = np.angle(np.exp(1j * (mean[:, 0] - truth[k, 0])))
        rows.append(TrackedRow(
            time=float(ts[k]), computed_std=np.median(est.std, axis=0), measured=meas,
            bias=meas.mean - crossing_point(truth[k]).point,
            heading_std_filter=float(np.sqrt(np.median(cov[:, 0, 0]))),
            heading_std_actual=float(np.std(heading_err, ddof=1)),
        ))
    info = dict(runs=runs, dt=moving.dt, heading_std_meas=heading_std,
                position_std_meas=position_std, **TRACKER_WALKS)
    return rows, info


def moving_rows(moving: MovingScenario, heading_std: float, samples: int,
                seed: int) -> list[Table3Row]:
    """The crossing's computed and measured moments at each of ``moving.times``.

    2 inputs (heading noise ``heading_std`` on both headings, positions known, as the
    paper's "two-inputs-two-outputs" heading of Section 6.2): sigma points (eq 37-42,
    the forecast step of the paper's UKF, eq 41-42), linearization (eq 13) and Monte Carlo.
    """
    cov = input_cov(heading_std)
    rows = []
    for t in moving.times:
        xt = moving.inputs_at(t)
        rows.append(Table3Row(
            time=float(t), inputs=xt,
            sigma_point=estimate(xt, cov, "sigma_point"),
            linearization=estimate(xt, cov, "linearization"),
            measured=measure_exact(xt, cov, samples, seed),
            valid=bool(crossing_point(xt).valid),
        ))
    return rows


def table3(config: ReproductionConfig | None = None) -> Table3:
    """Table 3: robot and human in motion (Section 6.2) at ``t_1 .. t_5``.

    The main rows use ``config.heading_mode``; ``alternatives`` gives the computed stds of
    the other two heading readings (see :mod:`hrnav_env.paper.scenario`) so the report can
    show how much the open interpretation matters.
    """
    config = ReproductionConfig() if config is None else config
    moving = MovingScenario(heading_mode=config.heading_mode)
    rows = moving_rows(moving, config.heading_std, config.samples, config.seed)
    alternatives = {}
    for mode in HEADING_MODES:
        if mode == config.heading_mode:
            continue
        alt = MovingScenario(heading_mode=mode)
        cov = input_cov(config.heading_std)
        alternatives[mode] = [
            dict(time=float(t), std=estimate(alt.inputs_at(t), cov, "sigma_point").std.tolist())
            for t in alt.times
        ]
    tracked, tracker = tracked_rows(moving, config.heading_std, config.position_std,
                                    config.filter_runs, config.seed)
    return Table3(config.heading_mode, rows, alternatives, tracked, tracker,
                  heading_search(moving, config.heading_std))

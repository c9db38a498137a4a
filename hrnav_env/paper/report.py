"""The reproduction report: Tables 1-3 and Figures 8-14 beside the paper's, as Markdown and JSON.

``python -m hrnav_env.paper --out DIR`` (console script ``hrnav-paper``) computes the tables
(:mod:`hrnav_env.paper.tables`), draws the figures (:mod:`hrnav_env.paper.figures`) and writes

* ``DIR/report.md`` -- every table with the paper's value, ours and the relative difference,
  the figures, "Deviations and interpretations", and every difference above 10 % with its
  reason;
* ``DIR/report.json`` (``--json``) -- the same numbers, machine-readable;
* ``DIR/fig08_*.png`` .. ``DIR/fig14_*.png``.

It prints the tables (or, with ``--json``, the JSON) to stdout.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import platform
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from hrnav_env.cli import check_output_dir, int_at_least

from . import reference as ref
from .scenario import DEFAULT_HEADING_MODE, HEADING_MODES, MovingScenario
from .tables import (
    FIT_SAMPLES,
    HEADING_SEARCH_WINDOW,
    ReproductionConfig,
    Table1Column,
    Table2,
    Table3,
    WidthFit,
    convergence_study,
    fit_widths,
    relative_error,
    table1,
    table1_widths,
    table2,
    table3,
)

#: Relative difference above which a comparison is listed with its reason.
FLAG_THRESHOLD = 0.10

#: Tolerance of the acceptance check "2-input computed stds match Table 2".
TABLE2_TOLERANCE = 0.03


@dataclass(frozen=True)
class Comparison:
    """One number of the paper set beside ours."""

    table: str
    row: str
    column: str
    quantity: str
    paper: float
    ours: float
    reason: str = ""
    #: Denominator of :attr:`rel`; ``None``: ``|paper|``. Off-diagonal covariances use
    #: ``sqrt(P11 P22)`` of the paper's matrix, so a near-zero ``P12`` is not "100 % off"
    #: for a difference that is tiny on the scale of the matrix.
    scale: float | None = None

    @property
    def rel(self) -> float:
        if self.scale is not None:
            return (self.ours - self.paper) / self.scale
        return relative_error(self.ours, self.paper)

    @property
    def flagged(self) -> bool:
        return abs(self.rel) > FLAG_THRESHOLD

    def to_dict(self) -> dict:
        d = asdict(self)
        d["rel"] = self.rel if math.isfinite(self.rel) else None
        d["flagged"] = self.flagged
        return d


@dataclass
class Report:
    config: ReproductionConfig
    t1: list[Table1Column]
    t2: Table2
    t3: Table3
    figures: list
    comparisons: list[Comparison]
    checks: list[tuple[str, bool, str]]
    runtime_s: float
    convergence: list[dict]
    #: the membership widths: fitted for the reading used (``"used"``) and for the other
    #: reading of Table 1 (``"gaussian_first"``); empty when ``width_fraction`` is fixed
    width_fits: dict[str, dict[str, WidthFit]]
    widths: dict[str, float | None]
    #: the paper's qualitative claims, one per reading: (claim, reading, met, detail);
    #: informational, they do not set the exit code (see :func:`_claims`)
    claims: list[tuple[str, str, bool, str]]

    def to_dict(self) -> dict:
        return dict(
            paper="Palm & Lilienthal, Sensors 24 (2024) 3303",
            config=asdict(self.config),
            environment=_environment(),
            runtime_s=self.runtime_s,
            checks=[dict(name=n, passed=p, detail=d) for n, p, d in self.checks],
            claims=[dict(claim=c, reading=r, met=m, detail=d) for c, r, m, d in self.claims],
            table1_reading=[list(c) for c in ref.TABLE1_COLUMNS],
            widths=self.widths,
            width_fits={k: {m: f.to_dict() for m, f in v.items()}
                        for k, v in self.width_fits.items()},
            table1=[c.to_dict() for c in self.t1],
            table2=self.t2.to_dict(),
            table3=self.t3.to_dict(),
            figures=[dict(number=f.number, name=f.name, file=f.path.name, caption=f.caption,
                          width_px=f.width_px, height_px=f.height_px) for f in self.figures],
            comparisons=[c.to_dict() for c in self.comparisons],
            convergence=self.convergence,
            deviations=[dict(title=t, text=x) for t, x in DEVIATIONS],
        )


def _environment() -> dict:
    import hrnav_env

    return dict(hrnav=hrnav_env.__version__, python=platform.python_version(),
                numpy=np.__version__, platform=platform.platform())


# ----------------------------------------------------------------------------- reasons

#: Documented choices where the paper is ambiguous; rendered under "Deviations and
#: interpretations" and referenced (by number) from the reasons of flagged differences.
DEVIATIONS = (
    ("Sigma-point weights (eq 38)",
     "Eq 38 gives W0 = lambda / (n + lambda) with lambda = alpha^2 (n + kappa) - n and states "
     "-1 < W0 < 1, but with its own 'usual choice' alpha = 1e-2, kappa = 0 and n = 2 this "
     "W0 is -9999 (and -1e6 at alpha = 1e-3). We use the scaled unscented transformation "
     "(van der Merwe): the same points (spread sqrt(n / (1 - W0)) = alpha sqrt(n) per std, "
     "as in eq 38), mean weight W0 as printed, and covariance weight W0 + 1 - alpha^2 + "
     "beta with beta = 2, which keeps the covariance exact for linear maps; default "
     "alpha = 1e-3. The sensitivity table under Table 2 shows that the stds change by "
     "less than 0.04 % between alpha = 1e-3 and alpha = 1, Julier's set, and eq 38-42 "
     "taken literally (W0 = -9999 on both the mean and the covariance): for this nearly "
     "linear map the choice does not matter, although a W0 of -9999 is numerically "
     "fragile (the centre term cancels four terms of 2500 each)."),
    ("Table 1: the non-fuzzy column",
     "The paper's non-fuzzy computed std_xc varies between columns (0.143, 0.140, 0.138, "
     "0.125, 0.144 at 0.02 rad) although the scenario and the input std are the same and "
     "the non-fuzzy linearization does not depend on the sector size. We compute it once "
     "per input std at the stated scenario (0.1450 / 0.1248 m, rho 0.605 at 0.02 rad), "
     "which matches the paper's Table 2 and its columns 1 and 5; the paper's columns 2-4 "
     "presumably come from runs at other operating points or seeds that it does not state."),
    ("Table 1: which columns are which",
     "The printed header is garbled: '0.02 | Gauss, Bell Shaped (GB) | | | Gauss | 0.05 GB' "
     "over six columns. We read columns 1-4 as generalised-bell sets at 60, 30, 15 and 7.5 "
     "degrees, column 5 as Gaussian sets at 7.5 degrees (both 0.02 rad) and column 6 as bell "
     "sets at 7.5 degrees with 0.05 rad (its non-fuzzy std 0.366 is 2.5 times the 0.02 rad "
     "value). The text supports this reading and contradicts the other one (columns 1-4 "
     "Gaussian, column 5 bell): it says that at 0.02 rad Gaussian sets match better, 'see "
     "columns 4 and 5', and in the paper's own numbers the fuzzy measured std_xc is 79 % "
     "above the computed one in column 4 (0.225 / 0.126) but only 14 % in column 5 (0.164 "
     "/ 0.144), so column 5 is the Gaussian one. Our numbers agree: the evidence table under "
     "Table 1 sets both readings side by side. Both of our Table 1 grids use this reading; "
     "we compute the full grid (both shapes, all four sectors, both input stds) and "
     "compare where the paper prints a value."),
    ("Table 1: membership widths and rules",
     "The paper does not give the widths of its fuzzy sets. The fuzzy model's default "
     "(Gaussian sigma and bell a = sector / 2, bell b = 2) is too smooth for the paper's "
     "fine-sector fuzzy 'measured' values, e.g. 0.061 at 15 degrees against an exact 0.138. "
     "We therefore fit one width per shape, as a fraction of the sector size, to the "
     "paper's fuzzy measured std_xc and std_yc at 15 and 7.5 degrees (a 1-D grid search, "
     "RMS relative residual; the fitted values, the residuals and the same fit for the "
     "other column reading are given under Table 1) and use it for every sector of Table 1 "
     "and in Figures 9-10. The sets are normalised per axis (eq 7), with sub-area "
     "selection; rules whose two centres are parallel (no consequent, a pole of eq 5) do "
     "not fire. The fuzzy numbers at 60 and 30 degrees depend strongly on these choices: "
     "the fuzzy crossing there is far off the exact one, so they can only be compared "
     "qualitatively (both the paper and we find them poor)."),
    ("Table 1: fuzzy 'measured'",
     "Read as Monte Carlo through the fuzzy crossing model (eq 7) with the same heading "
     "draws as the non-fuzzy column. The fuzzy surface ripples between rule centres (see "
     "the difference surfaces of Figures 9-10), so its sample std can differ from the exact "
     "one in either direction even where the fuzzy linearization (eq 26) is accurate: "
     "narrower sets ripple more. With 0.02 rad heading noise the draws span about a third "
     "of a 7.5 degree sector and a sixth of a 15 degree one, which is why the 15 degree "
     "sample std falls below the exact one while the 7.5 degree one exceeds it, in the "
     "paper as in ours; one width cannot match both exactly (the fit's residual)."),
    ("Position noise in the 6-input case",
     "The text gives sigma_xR = 0.02; the printed 8 x 8 covariance has 0.0004 on all six "
     "input variances, so 0.02 m is applied to all four position coordinates "
     "(x_R, y_R, x_H, y_H), uncorrelated."),
    ("Table 2: the printed 6-input and 'direct solution' rows",
     "The 6-input row prints P(1,1) = 0.0235 (std 0.153, as the text under the 8 x 8 "
     "matrix says) but std_xc = 0.135 in the std column. The 'direct solution' row prints "
     "a third covariance (0.0234 / 0.0151) for the same 0.02 rad headings. We take the "
     "direct solution to be the statistical linearization at 0.02 rad (the same as row 2) "
     "and report both our inverse of it (exactly 0.02 / 0.02 rad) and our inverse of the "
     "paper's printed direct P (0.0211 / 0.0181 rad, the paper prints 0.0215 / 0.0217)."),
    ("Table 2: the 2-input measured covariance",
     "The paper's 2-input row prints the measured covariance [0.0264, 0.0146; 0.0166], "
     "digit for digit the 'direct solution' row's. It belongs to the direct row: "
     "sqrt(0.0264) = 0.162 is the direct row's measured std_xc, while the 2-input row's own "
     "measured std_xc is 0.144 (variance 0.0207, which ours, 0.0212, matches within 2.4 %). "
     "This is an inconsistency of the paper (a copied cell), not Monte-Carlo scatter: at "
     "any sample size that gives a std within 1 % of 0.144, the variance cannot be 0.0264."),
    ("Table 2: 'measured' of the inverse row",
     "The paper's inverse 'measured' covariance (1e-3 [[0.484, -0.019], [-0.019, 0.396]]) "
     "is read as the sample covariance of heading draws with the recovered stds; we "
     "report that and, as the check that matters, the Monte-Carlo output std those "
     "draws produce against the wanted output std (closed loop)."),
    ("Table 3: velocity update per second",
     "K_R = 1.2 and K_H = 0.9 multiply the y velocities once per second (25 steps of 0.04 "
     "s): per step, ydot_R would grow by 1.2^25 = 95 every second. Between updates the "
     "velocities are constant, so the positions are evaluated exactly at t = 0.58 .. 4.58 "
     "s (0.58 s is not a multiple of the 0.04 s step)."),
    ("Table 3: headings of the moving agents",
     "The printed start headings (1.78, 3.69 rad) are the static scenario's and lie 29 and "
     "11 degrees off the printed start velocities (2.29, 3.89 rad). We use the text read "
     "literally ('motion', the default): the printed start headings until the first update "
     "at 1 s, then the direction of motion. It is the closest reading at t_1. The "
     "alternatives -- the headings as the direction of motion throughout ('velocity', the "
     "crossing of the lines the agents move along) and the start headings throughout "
     "('fixed') -- are listed under Table 3. No reading reproduces the paper's P, and no "
     "heading pair does either: a search over all heading pairs within 0.7 rad of the "
     "reading's headings, at the stated positions and 0.02 rad noise, leaves a residual of "
     "several per cent at every instant (table under Table 3). The paper reports stds that "
     "fall at every instant from t_1 to t_5 (24 % / 39 %, x / y); so do the 'velocity' and "
     "'fixed' readings, but under the literal reading std_yc rises from t_1 to t_2 when the "
     "headings jump to the direction of motion at 1 s (see the claims)."),
    ("Table 3: 2 inputs and the Kalman filter",
     "Section 6.2 titles the example 'two-inputs-two-outputs': heading noise 0.02 rad on "
     "both headings, positions known. The 'computed' covariance is the sigma-point "
     "transformation of that noise (the forecast step of the paper's UKF, eq 41-42); "
     "'measured' is Monte Carlo at each instant. The paper does not state the measurement "
     "model or noise of its filter's update step (eq 43-48), so the filter is not "
     "reproduced as such; instead a second table runs the pipeline HRCrossing-v0 uses -- "
     "noisy measurements of both agents, one unscented Kalman filter per agent (eq 37-48), "
     "sigma points over the six filtered inputs -- and compares the filters' covariance "
     "with the actual spread of their estimates over independent runs."),
    ("Monte-Carlo sample size and heavy tails",
     "The paper does not state its sample size. Ours is given in the header with the "
     "standard errors. The crossing has Cauchy-like tails; at the scenario's 0.02 and 0.05 "
     "rad the parallel margin is 43 and 17 standard deviations, so no draw comes near "
     "parallel and the plain sample moments converge (the robust estimates agree within "
     "their errors). Below a margin of 5 the report switches to the robust estimates and "
     "says so in the table. The paper's measured values scatter around its computed ones "
     "by up to 18 % (Table 3, t_5, measured P(1,1) 0.0102 vs 0.0125), more than any "
     "sampling error at our sample sizes would explain (the 2-input row's 0.0264 is a "
     "copied cell, see the deviation on the 2-input measured covariance)."),
)

_DEV = {title: i + 1 for i, (title, _) in enumerate(DEVIATIONS)}


def _see(title: str) -> str:
    return f"see deviation {_DEV[title]} ({title})"


def _gap(a: float, b: float) -> str:
    return f"{relative_error(a, b):+.0%}"


def _table1_reason(column: Table1Column, fuzzy: bool, what: str, quantity: str) -> str:
    """Why a Table 1 number differs: from the paper's own numbers of the same column."""
    i = column.paper_index
    key = "fuzzy" if fuzzy else "nonfuzzy"
    q = {"std_xc": 0, "std_yc": 1}.get(quantity)

    def ours(kind: str, w: str) -> float:
        m = getattr(column, f"{kind}_{w}")
        return float(m.rho if q is None else m.std[q])

    def paper(kind: str, w: str) -> float:
        return ref.TABLE1[(kind, w, quantity)][i]

    if not fuzzy:
        text = _see("Table 1: the non-fuzzy column")
        if what == "measured":
            text = (f"the paper's measured value is "
                    f"{_gap(paper(key, what), paper(key, 'computed'))} off its computed one, "
                    f"ours {_gap(ours(key, what), ours(key, 'computed'))}; " + text)
        return text
    if column.sector_deg >= 30:
        return (f"coarse sectors: the fuzzy crossing is {column.crossing_error:.2f} m off the "
                "exact one and depends on the unstated membership widths; "
                + _see("Table 1: membership widths and rules"))
    if what == "computed":
        return (f"the paper's fuzzy value is {_gap(paper(key, what), paper('nonfuzzy', what))} "
                f"off its own non-fuzzy value of this column, ours "
                f"{_gap(ours(key, what), ours('nonfuzzy', what))}: the difference is that of "
                "the non-fuzzy column; " + _see("Table 1: the non-fuzzy column"))
    return (f"the paper's fuzzy measured value is {_gap(paper(key, what), paper(key, 'computed'))}"
            f" off its fuzzy computed one, ours {_gap(ours(key, what), ours(key, 'computed'))};"
            " ripple of the fuzzy surface between rule centres; "
            + _see("Table 1: fuzzy 'measured'"))


def _compare_table1(cols: list[Table1Column]) -> list[Comparison]:
    out = []
    quantities = (("std_xc", lambda m: m.std[0]), ("std_yc", lambda m: m.std[1]),
                  ("rho", lambda m: m.rho))
    for c in cols:
        if c.paper_index is None:
            continue
        name = f"{c.membership} {c.sector_deg:g} deg, {c.input_std:g} rad"
        for kind, fuzzy in (("non-fuzzy", False), ("fuzzy", True)):
            for what in ("computed", "measured"):
                m = getattr(c, f"{'fuzzy' if fuzzy else 'nonfuzzy'}_{what}")
                for q, get in quantities:
                    paper = ref.TABLE1[("fuzzy" if fuzzy else "nonfuzzy", what, q)][c.paper_index]
                    out.append(Comparison("Table 1", f"{kind} {what}", name, q, paper,
                                          float(get(m)), _table1_reason(c, fuzzy, what, q)))
    return out


def _cov_entries(m) -> tuple[tuple[str, float], ...]:
    return (("P11", m[0][0]), ("P12", m[0][1]), ("P22", m[1][1]))


def _cov_scale(q: str, printed) -> float | None:
    return math.sqrt(printed[0][0] * printed[1][1]) if q == "P12" else None


def _table2_reason(key: str, what: str, quantity: str) -> str:
    if key == "inverse":
        if what == "computed":
            return ("eq 27-28 return uncorrelated headings, here exactly the 0.02 / 0.02 rad "
                    "that produced the direct solution; the paper's Q is correlated (0.11) and "
                    "inverts its own, different direct P; "
                    + _see("Table 2: the printed 6-input and 'direct solution' rows"))
        return _see("Table 2: 'measured' of the inverse row")
    if key in ("6in_sigma", "direct"):
        return _see("Table 2: the printed 6-input and 'direct solution' rows")
    if what == "measured" and key == "2in_sigma" and quantity.startswith("P"):
        return ("the paper's covariance here is the direct-solution row's, copied; "
                + _see("Table 2: the 2-input measured covariance"))
    if what == "measured":
        return _see("Monte-Carlo sample size and heavy tails")
    return ""


def _compare_table2(t2: Table2) -> list[Comparison]:
    out = []
    for r in t2.rows:
        if r.paper_key is None:
            continue
        p = ref.TABLE2[r.paper_key]
        for what, ours in (("computed", r.computed), ("measured", r.measured)):
            if ours is None:
                continue
            i = 0 if what == "computed" else 1
            for q, v in (("std_xc", ours.std[0]), ("std_yc", ours.std[1])):
                out.append(Comparison("Table 2", r.label, what, q, p[q][i], float(v),
                                      _table2_reason(r.key, what, q)))
            printed = p["P" if what == "computed" else "covar"]
            if printed is not None:
                for (q, pv), (_, ov) in zip(_cov_entries(printed), _cov_entries(ours.cov),
                                            strict=True):
                    out.append(Comparison("Table 2", r.label, what, q, pv, float(ov),
                                          _table2_reason(r.key, what, q),
                                          _cov_scale(q, printed)))
    return out


def _compare_table3(t3: Table3) -> list[Comparison]:
    out = []
    reason = _see("Table 3: headings of the moving agents")
    for k, (r, p) in enumerate(zip(t3.rows, ref.TABLE3, strict=True)):
        for what, ours, i in (("computed", r.sigma_point, 0), ("measured", r.measured, 1)):
            for q, v in (("std_xc", ours.std[0]), ("std_yc", ours.std[1])):
                out.append(Comparison("Table 3", f"t{k + 1} = {r.time:.2f} s", what, q,
                                      p[q][i], float(v), reason))
            printed = p["P" if what == "computed" else "covar"]
            for (q, pv), (_, ov) in zip(_cov_entries(printed), _cov_entries(ours.cov),
                                        strict=True):
                out.append(Comparison("Table 3", f"t{k + 1} = {r.time:.2f} s", what, q, pv,
                                      float(ov), reason, _cov_scale(q, printed)))
    return out


# ----------------------------------------------------------------------------- checks


def _checks(t1: list[Table1Column], t2: Table2, t3: Table3) -> list[tuple[str, bool, str]]:
    checks = []
    sp = t2.row("2in_sigma").computed.std
    lin = t2.row("2in_lin").computed.std
    for name, ours, paper in (("sigma points", sp, (0.145, 0.126)),
                              ("linearization", lin, (0.144, 0.124))):
        rel = [abs(relative_error(float(o), p)) for o, p in zip(ours, paper, strict=True)]
        checks.append((f"Table 2, 2 inputs, {name}: computed stds within "
                       f"{TABLE2_TOLERANCE:.0%} of the paper",
                       max(rel) <= TABLE2_TOLERANCE,
                       f"ours {ours[0]:.4f} / {ours[1]:.4f}, paper {paper[0]} / {paper[1]}, "
                       f"largest difference {max(rel):.1%}"))
    m = t2.row("2in_sigma").measured
    z = np.abs(m.std - sp) / np.asarray(m.std_se)
    checks.append(("Table 2, 2 inputs: Monte Carlo agrees with the computed stds (< 3 SE)",
                   bool(np.all(z < 3.0)), f"|difference| / SE = {z[0]:.1f}, {z[1]:.1f}"))
    for membership in sorted({c.membership for c in t1}):
        for std in sorted({c.input_std for c in t1}):
            cols = sorted((c for c in t1 if c.membership == membership and c.input_std == std),
                          key=lambda c: -c.sector_deg)
            errs = [c.crossing_error for c in cols]
            rms = [c.surface_rms for c in cols]
            ok = all(a > b for a, b in itertools.pairwise(errs)) and \
                all(a > b for a, b in itertools.pairwise(rms))
            checks.append((f"Table 1, {membership}, {std:g} rad: fuzzy errors shrink with the "
                           "sector size", ok,
                           "crossing error " + ", ".join(f"{e:.4f}" for e in errs)
                           + " m; surface RMS " + ", ".join(f"{e:.4f}" for e in rms) + " m "
                           "(sectors " + ", ".join(f"{c.sector_deg:g}" for c in cols) + ")"))
    # Regression check of the moving scenario, true under every heading reading: after the
    # first heading update (t2 on) the headings follow the motion, so as the agents close
    # in the stds fall at every instant, and overall t5 < t1. Whether they also fall from
    # t1 to t2 depends on the reading: that is the paper's claim, see _claims.
    for i, q in enumerate(("std_xc", "std_yc")):
        s = [r.sigma_point.std[i] for r in t3.rows]
        checks.append((f"Table 3 ('{t3.heading_mode}'): computed {q} falls from t2 to t5 and "
                       "is smaller at t5 than at t1",
                       bool(all(a > b for a, b in itertools.pairwise(s[1:]))
                            and s[-1] < s[0]),
                       ", ".join(f"{v:.3f}" for v in s) + " (t1 .. t5)"))
    return checks


def _falls(s) -> bool:
    return all(a > b for a, b in itertools.pairwise(s))


def _claims(t1: list[Table1Column], t3: Table3) -> list[tuple[str, str, bool, str]]:
    """The paper's qualitative claims, tested on our numbers, per reading where one applies.

    Unlike :func:`_checks` these do not set the exit code: a claim that our reproduction
    does not meet (under the default reading or another) is a finding about the paper or
    about the reading, not a regression of the library. They are reported as met or not.
    """
    claims = []
    text = ("Table 3: the output stds decrease as the agents approach the crossing "
            "(Section 6.2; the paper's std_xc and std_yc fall at every instant t1 -> t5)")
    by_mode = {t3.heading_mode: [r.sigma_point.std.tolist() for r in t3.rows]}
    by_mode.update({m: [a["std"] for a in alt] for m, alt in t3.alternatives.items()})
    for mode in HEADING_MODES:
        stds = np.asarray(by_mode[mode])
        met = _falls(stds[:, 0]) and _falls(stds[:, 1])
        detail = "; ".join(f"{q} " + ", ".join(f"{v:.3f}" for v in stds[:, i])
                           for i, q in enumerate(("std_xc", "std_yc")))
        if not met:
            rises = [f"{q} t{k + 1} -> t{k + 2} ({stds[k, i]:.3f} -> {stds[k + 1, i]:.3f})"
                     for i, q in enumerate(("std_xc", "std_yc"))
                     for k in range(len(stds) - 1) if stds[k + 1, i] >= stds[k, i]]
            detail += "; rises: " + ", ".join(rises)
        label = mode + (" (used)" if mode == t3.heading_mode else "")
        claims.append((text, label, bool(met), detail))
    # Table 1 text: "low input standard deviations (0.02 rad) show a better match for
    # Gaussian membership functions, and higher input standard deviations (0.05 rad)
    # require Gaussian bell-shaped membership functions" (columns 4 and 5)
    fine = {(c.input_std, c.membership): c for c in t1 if c.sector_deg == 7.5}

    def mismatch(c: Table1Column) -> float:
        return float(np.max(np.abs(c.fuzzy_measured.std / c.fuzzy_computed.std - 1.0)))

    for std, better, worse in ((0.02, "gaussian", "bell"), (0.05, "bell", "gaussian")):
        if (std, better) not in fine or (std, worse) not in fine:
            continue
        a, b = mismatch(fine[(std, better)]), mismatch(fine[(std, worse)])
        claims.append((f"Table 1: at {std:g} rad and 7.5 deg, {better} sets match better "
                       f"than {worse} sets (fuzzy measured vs computed std)", "–", bool(a < b),
                       f"largest |measured / computed - 1|: {better} {a:.1%}, {worse} {b:.1%}"))
    return claims


# ----------------------------------------------------------------------------- build


def build_report(config: ReproductionConfig | None = None, out_dir=None, *,
                 figures: bool = True) -> Report:
    """Compute Tables 1-3 (and, with ``figures``, draw Figures 8-14 into ``out_dir``)."""
    config = ReproductionConfig() if config is None else config
    t0 = time.perf_counter()
    fits: dict[str, dict[str, WidthFit]] = {}
    if config.width_fraction is None:
        cache: dict = {}
        fits["used"] = fit_widths(config, ref.TABLE1_COLUMNS, cache)
        fits["gaussian_first"] = fit_widths(config, ref.TABLE1_COLUMNS_GAUSSIAN_FIRST, cache)
    widths = table1_widths(config, fits.get("used"))
    t1 = table1(config, widths)
    t2 = table2(config)
    t3 = table3(config)
    figs = []
    if figures:
        if out_dir is None:
            raise ValueError("out_dir is required when figures=True")
        from .figures import FUZZY_MEMBERSHIP, make_figures

        figs = make_figures(out_dir, seed=config.seed,
                            samples=min(config.samples, 2000),
                            heading_std=config.heading_std,
                            moving=MovingScenario(heading_mode=config.heading_mode),
                            width_fraction=widths.get(FUZZY_MEMBERSHIP))
    comparisons = _compare_table1(t1) + _compare_table2(t2) + _compare_table3(t3)
    conv = convergence_study(config)
    return Report(config, t1, t2, t3, figs, comparisons, _checks(t1, t2, t3),
                  time.perf_counter() - t0, conv, fits, widths, _claims(t1, t3))


# ----------------------------------------------------------------------------- markdown


def _f(v, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return f"{v:.{digits}f}"


def _pct(c: Comparison) -> str:
    r = c.rel
    if not math.isfinite(r):
        return "–"
    s = f"{r:+.1%}"
    return f"**{s}**" if c.flagged else s


def _pm(v: float, se, digits: int = 4) -> str:
    return f"{v:.{digits}f} ± {se:.{digits}f}" if se is not None else f"{v:.{digits}f}"


def _mat(m, scale: float = 1.0) -> str:
    a = np.asarray(m) / scale
    return f"[{a[0][0]:.4f}, {a[0][1]:.4f}; {a[1][1]:.4f}]"


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _md_table1(rep: Report) -> str:
    comp = {(c.row, c.column, c.quantity): c for c in rep.comparisons if c.table == "Table 1"}
    cols = sorted((c for c in rep.t1 if c.paper_index is not None), key=lambda c: c.paper_index)
    names = [f"{c.membership} {c.sector_deg:g}°, {c.input_std:g}" for c in cols]
    rows = []
    for q, label in (("std_xc", "σ_xc"), ("std_yc", "σ_yc"), ("rho", "ρ")):
        for kind in ("non-fuzzy", "fuzzy"):
            for what in ("computed", "measured"):
                cells = []
                for c in cols:
                    cm = comp[(f"{kind} {what}", f"{c.membership} {c.sector_deg:g} deg, "
                               f"{c.input_std:g} rad", q)]
                    cells.append(f"{cm.paper:.3f} / {cm.ours:.3f} ({_pct(cm)})")
                rows.append([f"{kind} {label} {what}", *cells])
    main = _table(["paper / ours (Δ)", *names], rows)

    full_rows = []
    for c in rep.t1:
        fm = c.fuzzy_measured
        full_rows.append([
            f"{c.input_std:g}", c.membership, f"{c.sector_deg:g}", str(c.active_rules),
            f"{c.fuzzy_computed.std[0]:.4f} / {c.fuzzy_computed.std[1]:.4f} / "
            f"{c.fuzzy_computed.rho:.3f}",
            f"{_pm(fm.std[0], fm.std_se[0])} / {_pm(fm.std[1], fm.std_se[1])} / {fm.rho:.3f}",
            f"{c.crossing_error:.4f}", f"{c.surface_rms:.4f}", f"{c.cov_error:.1%}",
        ])
    nf = {}
    for c in rep.t1:
        nf[c.input_std] = (c.nonfuzzy_computed, c.nonfuzzy_measured)
    nf_rows = [[f"{s:g}", f"{a.std[0]:.4f} / {a.std[1]:.4f} / {a.rho:.3f}",
                f"{_pm(b.std[0], b.std_se[0])} / {_pm(b.std[1], b.std_se[1])} / "
                f"{b.rho:.3f} ± {b.rho_se:.3f} ({b.estimator})"]
               for s, (a, b) in sorted(nf.items())]
    full = _table(["input std (rad)", "membership", "sector (°)", "active rules",
                   "fuzzy computed σ_xc / σ_yc / ρ", "fuzzy measured σ_xc / σ_yc / ρ",
                   "crossing error (m)", "surface RMS error (m)", "cov. error"], full_rows)
    nfull = _table(["input std (rad)", "non-fuzzy computed σ_xc / σ_yc / ρ",
                    "non-fuzzy measured (± SE)"], nf_rows)
    return (
        "Column reading: " + _reading_text(ref.TABLE1_COLUMNS) + " (see the deviations; the "
        "other reading, columns 1-4 Gaussian and column 5 bell, is contradicted by the "
        "text). Membership widths: " + _widths_text(rep) + ".\n\n"
        "Paper's six columns (cells: paper / ours, relative difference; bold above 10 %):\n\n"
        + main + "\n\n" + _md_reading_evidence(rep) + "\n\n" + _md_width_fit(rep)
        + "\n\nOur full grid. *Crossing error*: distance of the fuzzy crossing (eq 7) "
        "from the exact one at the scenario; *surface RMS error*: the same distance, RMS "
        "over a ±3σ heading grid (where the draws fall); *cov. error*: relative Frobenius "
        "error of the fuzzy computed covariance (eq 26) against the exact linearization. "
        "Measured values ± one standard error.\n\n" + full + "\n\nNon-fuzzy reference "
        "(the same for every sector):\n\n" + nfull
    )


def _reading_text(columns) -> str:
    return ", ".join(f"column {i + 1} = {m} {sec:g}° at {std:g} rad"
                     for i, (std, m, sec) in enumerate(columns))


def _widths_text(rep: Report) -> str:
    parts = []
    for m, f in rep.widths.items():
        what = "sigma" if m == "gaussian" else "a" if m == "bell" else "width"
        if f is None:
            parts.append(f"{m}: the fuzzy model's default")
        else:
            how = "fitted" if rep.width_fits else "set by --width-fraction"
            parts.append(f"{m} {what} = {f:g} × sector ({how})")
    return "; ".join(parts)


def _fuzzy_values(c: Table1Column) -> list[float]:
    return [*c.fuzzy_computed.std, c.fuzzy_computed.rho, *c.fuzzy_measured.std,
            c.fuzzy_measured.rho]


def _md_reading_evidence(rep: Report) -> str:
    """Columns 4 and 5 under both readings: the paper's own ratio and our agreement."""
    grid = {(c.input_std, c.membership, c.sector_deg): c for c in rep.t1}
    keys = [("fuzzy", w, q) for w in ("computed", "measured") for q in ("std_xc", "std_yc",
                                                                         "rho")]
    rows = []
    for name, cols in (("used", ref.TABLE1_COLUMNS),
                       ("other (columns 1-4 Gaussian)", ref.TABLE1_COLUMNS_GAUSSIAN_FIRST)):
        cells = [name]
        for i in (3, 4):
            c = grid.get(cols[i])
            if c is None:
                cells.append("–")
                continue
            paper = [ref.TABLE1[k][i] for k in keys]
            rel = [abs(relative_error(o, p)) for o, p in zip(_fuzzy_values(c), paper,
                                                             strict=True)]
            cells.append(f"{cols[i][1]}: largest {max(rel):.1%}, RMS "
                         f"{math.sqrt(np.mean(np.square(rel))):.1%}")
        rows.append(cells)
    p_ratio = [ref.TABLE1[("fuzzy", "measured", "std_xc")][i]
               / ref.TABLE1[("fuzzy", "computed", "std_xc")][i] for i in (3, 4)]
    return (
        "Which column is which (the text: at 0.02 rad Gaussian sets match better, 'see "
        "columns 4 and 5'). The paper's own fuzzy measured / computed σ_xc is "
        f"{p_ratio[0]:.2f} in column 4 and {p_ratio[1]:.2f} in column 5, so column 5 is the "
        "better-matching, Gaussian one. Our six fuzzy numbers (σ_xc, σ_yc, ρ computed and "
        "measured) against the paper's, at the widths used, under each reading:\n\n"
        + _table(["reading", "column 4 (7.5°, 0.02 rad)", "column 5 (7.5°, 0.02 rad)"], rows))


def _md_width_fit(rep: Report) -> str:
    if not rep.width_fits:
        return ("Membership widths fixed by the configuration (width_fraction = "
                f"{rep.config.width_fraction:g}); no fit.")
    rows = []
    for name, fits in (("used", rep.width_fits["used"]),
                       ("other (columns 1-4 Gaussian)", rep.width_fits["gaussian_first"])):
        for m, f in fits.items():
            at_half = dict(f.curve).get(0.5)
            rows.append([name, m, ", ".join(str(i + 1) for i in f.columns), str(f.n_values),
                         f"{f.fraction:g}", f"{f.residual:.1%}",
                         f"{at_half:.1%}" if at_half is not None else "–"])
    fr = [c[0] for c in next(iter(rep.width_fits["used"].values())).curve]
    return (
        "Membership width fit: for each shape, the width (Gaussian σ, bell a) as a fraction "
        f"of the sector, on a grid {fr[0]:g} .. {fr[-1]:g} (step {fr[1] - fr[0]:g}), that "
        "minimises the RMS relative difference between our fuzzy measured σ_xc, σ_yc and "
        "the paper's at its 15° and 7.5° columns of that shape (Monte Carlo with "
        f"{min(rep.config.samples, FIT_SAMPLES):,} draws of the same seed). The fitted "
        "width of the reading used applies to every sector of Table 1 and to Figures 9-10:\n\n"
        + _table(["reading", "membership", "paper columns", "numbers fitted",
                  "fitted width / sector", "residual (RMS)", "residual at width = sector / 2"],
                 rows))


def _md_table2(rep: Report) -> str:
    rows = []
    for r in rep.t2.rows:
        p = ref.TABLE2.get(r.paper_key) if r.paper_key else None
        scale = 1e-3 if r.key.startswith("inverse") else 1.0
        dg = 5 if r.key.startswith("inverse") else 4
        unit = " ×1e-3" if scale != 1.0 else ""
        m = r.measured
        rows.append([
            r.label,
            _mat(r.computed.cov, scale) + unit,
            (_mat(p["P"], scale) + unit) if p and p["P"] else "–",
            (_mat(m.cov, scale) + unit) if m is not None else "–",
            (_mat(p["covar"], scale) + unit) if p and p["covar"] else "–",
            f"{r.computed.std[0]:.{dg}f} / "
            + (_pm(m.std[0], m.std_se[0], dg) if m is not None else "–"),
            f"{p['std_xc'][0]} / {p['std_xc'][1]}" if p else "–",
            f"{r.computed.std[1]:.{dg}f} / "
            + (_pm(m.std[1], m.std_se[1], dg) if m is not None else "–"),
            f"{p['std_yc'][0]} / {p['std_yc'][1]}" if p else "–",
        ])
    main = _table(["row", "P computed (ours)", "P (paper)", "measured (ours)",
                   "measured (paper)", "σ_xc comp / meas (ours)", "σ_xc (paper)",
                   "σ_yc comp / meas (ours)", "σ_yc (paper)"], rows)
    inv = rep.t2.row("inverse").detail
    pr = rep.t2.row("inverse_of_printed").detail
    inverse = (
        f"Inverse (eq 27-28): the wanted output stds {inv['target_output_std'][0]:.4f} / "
        f"{inv['target_output_std'][1]:.4f} m give heading stds "
        f"{inv['linearization_input_std'][0]:.5f} / {inv['linearization_input_std'][1]:.5f} "
        "rad by the linearization inverse and "
        f"{inv['sigma_point_input_std'][0]:.5f} / {inv['sigma_point_input_std'][1]:.5f} rad "
        "by the sigma-point inverse (eq 59, solved for the forward transformation); "
        "headings drawn with them give Monte-Carlo output stds "
        f"{_pm(inv['closed_loop_output_std'][0], inv['closed_loop_output_std_se'][0])} / "
        f"{_pm(inv['closed_loop_output_std'][1], inv['closed_loop_output_std_se'][1])} m "
        "(closed loop). The paper's printed direct P, inverted, gives "
        f"{pr['std_inverse_input_std'][0]:.4f} / {pr['std_inverse_input_std'][1]:.4f} rad "
        "(from its two stds) and "
        f"{pr['cov_fit_input_std'][0]:.4f} / {pr['cov_fit_input_std'][1]:.4f} rad (least "
        f"squares on all of P, relative residual {pr['cov_fit_relative_residual']:.1%}); the "
        "paper prints 0.0215 / 0.0217."
    )
    sens_rows = [[s["kind"], _f(s["alpha"], 3) if s["alpha"] is not None else "–",
                  f"{s['w0_eq38']:.4g}" if s["w0_eq38"] is not None else "–",
                  f"{s['std'][0]:.5f}", f"{s['std'][1]:.5f}", f"{s['rho']:.4f}"]
                 for s in rep.t2.sigma_sensitivity]
    sens = _table(["sigma-point set", "α", "W0 of eq 38", "σ_xc", "σ_yc", "ρ"], sens_rows)
    return (main + "\n\n" + inverse + "\n\nSigma-point parameters (2 inputs; β = 2, κ = 0; "
            "Julier: κ = 3 - n):\n\n" + sens)


def _md_table3(rep: Report) -> str:
    rows = []
    for k, (r, p) in enumerate(zip(rep.t3.rows, ref.TABLE3, strict=True)):
        m = r.measured
        rows.append([
            f"t{k + 1} = {r.time:.2f}",
            f"({r.inputs[0]:.3f}, {r.inputs[1]:.3f})",
            f"({r.inputs[2]:.2f}, {r.inputs[3]:.2f}), ({r.inputs[4]:.2f}, {r.inputs[5]:.2f})",
            _mat(r.sigma_point.cov), _mat(p["P"]), _mat(m.cov), _mat(p["covar"]),
            f"{r.sigma_point.std[0]:.4f} / {_pm(m.std[0], m.std_se[0])}",
            f"{p['std_xc'][0]} / {p['std_xc'][1]}",
            f"{r.sigma_point.std[1]:.4f} / {_pm(m.std[1], m.std_se[1])}",
            f"{p['std_yc'][0]} / {p['std_yc'][1]}",
            f"{r.linearization.std[0]:.4f} / {r.linearization.std[1]:.4f}",
        ])
    main = _table(["instant (s)", "φ_R, φ_H (rad)", "x_R, x_H (m)", "P computed (ours)",
                   "P (paper)", "measured (ours)", "measured (paper)",
                   "σ_xc comp / meas (ours)", "σ_xc (paper)", "σ_yc comp / meas (ours)",
                   "σ_yc (paper)", "stat. lin. σ_xc / σ_yc"], rows)
    alt_rows = [[f"{r.time:.2f}", f"{r.sigma_point.std[0]:.4f} / {r.sigma_point.std[1]:.4f}",
                 *[f"{a[k]['std'][0]:.4f} / {a[k]['std'][1]:.4f}"
                   for a in rep.t3.alternatives.values()],
                 f"{ref.TABLE3[k]['std_xc'][0]} / {ref.TABLE3[k]['std_yc'][0]}"]
                for k, r in enumerate(rep.t3.rows)]
    alt = _table(["t (s)", f"'{rep.t3.heading_mode}' (used)",
                  *[f"'{mode}'" for mode in rep.t3.alternatives], "paper"], alt_rows)
    tr = rep.t3.tracker
    tr_rows = [[f"{r.time:.2f}", f"{r.computed_std[0]:.4f} / {r.computed_std[1]:.4f}",
                f"{_pm(r.measured.std[0], r.measured.std_se[0])} / "
                f"{_pm(r.measured.std[1], r.measured.std_se[1])}",
                f"{r.bias[0]:+.4f} / {r.bias[1]:+.4f}",
                f"{r.heading_std_filter:.4f} / {r.heading_std_actual:.4f}"]
               for r in rep.t3.tracked]
    tracked = _table(["t (s)", "computed σ_xc / σ_yc (median)", "measured σ_xc / σ_yc",
                      "bias x_c / y_c (m)", "robot heading std: filter / actual (rad)"],
                     tr_rows)
    hs = rep.t3.heading_search
    hs_rows = [[f"{h['time']:.2f}", f"({h['used_headings'][0]:.3f}, {h['used_headings'][1]:.3f})",
                f"{h['used_residual']:.1%}",
                f"({h['best_headings'][0]:.3f}, {h['best_headings'][1]:.3f})",
                _mat(h["best_cov"]), _mat(ref.TABLE3[k]["P"]), f"{h['best_residual']:.1%}"]
               for k, h in enumerate(hs)]
    best = min(h["best_residual"] for h in hs) if hs else math.nan
    search = (
        "Is there a heading pair that reproduces the paper's P? At each instant, at the "
        f"stated positions and {rep.config.heading_std:g} rad heading noise, every pair "
        f"within ±{HEADING_SEARCH_WINDOW:g} rad of the reading's headings (grid step 0.005 "
        "rad, then 0.0005 rad around the best; linearization) against the printed P, as "
        "the relative Frobenius residual |P - P_paper| / |P_paper|. The smallest residual "
        f"over all instants is {best:.1%}: **no heading pair reproduces the paper's P** at "
        "the stated positions with this noise.\n\n"
        + _table(["t (s)", f"'{rep.t3.heading_mode}' headings (rad)", "residual there",
                  "best headings (rad)", "P at the best", "P (paper)", "best residual"],
                 hs_rows))
    return (main + "\n\nComputed σ_xc / σ_yc under the three readings of the headings "
            "(see the deviations):\n\n" + alt + "\n\n" + search
            + "\n\n**With the Kalman filter.** The same "
            "motion, but the headings and positions are not known: each agent is measured "
            f"every {tr['dt']:g} s (noise {tr['heading_std_meas']:g} rad, "
            f"{tr['position_std_meas']:g} m per coordinate) and tracked by an unscented "
            "Kalman filter (`AgentTracker`: state heading, position, speed; random walks "
            f"{tr['heading_walk_std']:g} rad/√s, {tr['speed_walk_std']:g} m/s/√s, "
            f"{tr['position_walk_std']:g} m/√s), {tr['runs']} independent runs. The crossing "
            "is estimated from both posteriors by sigma points over all six inputs. "
            "*Computed* is the median over the runs of that estimate's std, *measured* the "
            "spread over the runs of the crossing at the posterior means:\n\n" + tracked)


def _md_convergence(rep: Report) -> str:
    sizes = rep.convergence[0]["sizes"]
    rows = [[f"{r['heading_std']:g}", f"{r['parallel_margin']:.1f}",
             f"{r['linearization_std_xc']:.3f}",
             *[f"{a:.3f} / {b:.3f}" for a, b in zip(r["sample_std_xc"], r["robust_std_xc"],
                                                    strict=True)],
             r["estimator"]] for r in rep.convergence]
    return (
        "The crossing is a ratio with sin(φ_H − φ_R) in the denominator, so with Gaussian "
        "headings its variance does not exist in theory; in practice the sample std "
        "converges only while near-parallel draws are practically impossible, i.e. while "
        "the *parallel margin* (distance of the mean heading difference from parallel, in "
        "its standard deviations) is large. σ_xc (m) of the first n draws, plain sample std "
        "/ robust 1.4826·MAD, and the estimator the tables use:\n\n"
        + _table(["heading std (rad)", "parallel margin", "stat. lin. σ_xc",
                  *[f"n = {n:,}" for n in sizes], "tables use"], rows)
        + "\n\nAt the paper's 0.02 and 0.05 rad both estimates agree and settle; at 0.3 rad "
        "the sample std keeps growing with n while the robust one settles, so below a "
        "margin of 5 the tables report the robust estimates and say so.")


def to_markdown(rep: Report, *, figures: bool = True) -> str:
    cfg = rep.config
    env = _environment()
    checks = "\n".join(f"- {'PASS' if ok else 'FAIL'}: {name} — {detail}"
                       for name, ok, detail in rep.checks)
    claims = "\n".join(f"- {'MET' if met else 'NOT MET'}: {claim}"
                       + (f", reading '{reading}'" if reading != "–" else "") + f" — {detail}"
                       for claim, reading, met, detail in rep.claims)
    flagged = [c for c in rep.comparisons if c.flagged]
    n_all = len(rep.comparisons)
    flag_rows = [[c.table, c.row, c.column, c.quantity, f"{c.paper:.4g}", f"{c.ours:.4g}",
                  _pct(c), c.reason or "–"] for c in flagged]
    parts = [
        "# Reproducing Palm & Lilienthal (2024), Section 6",
        "",
        "Palm, R.; Lilienthal, A.J. *Crossing-Point Estimation in Human–Robot Navigation — "
        "Statistical Linearization versus Sigma-Point Transformation.* Sensors 2024, 24, 3303 "
        "(CC BY 4.0). Every number below is recomputed by `hrnav_env` and set beside the "
        "paper's printed value.",
        "",
        f"Generated by `python -m hrnav_env.paper --samples {cfg.samples} --seed {cfg.seed}"
        + ("" if cfg.heading_mode == DEFAULT_HEADING_MODE
           else f" --heading-mode {cfg.heading_mode}")
        + ("" if cfg.width_fraction is None else f" --width-fraction {cfg.width_fraction:g}")
        + "` "
        f"(hrnav {env['hrnav']}, Python {env['python']}, numpy {env['numpy']}) in "
        f"{rep.runtime_s:.1f} s. Scenario (Section 6): x_R = (2, 0) m, x_H = (4, 10) m, "
        f"φ_R = 1.78 rad, φ_H = 3.69 rad, heading noise {cfg.heading_std:g} rad, position "
        f"noise (6 inputs) {cfg.position_std:g} m per coordinate. Measured values are Monte "
        f"Carlo with {cfg.samples:,} draws (seed {cfg.seed}) and are given ± one standard "
        "error.",
        "",
        "## Checks",
        "",
        "Regression checks of the reproduction: the command exits 1 if one fails.",
        "",
        checks,
        "",
        "## The paper's claims",
        "",
        "The paper's qualitative statements, tested on our numbers (per reading where the "
        "reading matters). Informational: a claim not met is a finding about the paper or a "
        "reading, not a failure of the reproduction, and does not set the exit code.",
        "",
        claims,
        "",
        "## Table 1 — fuzzy vs non-fuzzy statistical linearization",
        "",
        _md_table1(rep),
        "",
        "## Table 2 — sigma points and linearization, 2 and 6 inputs, direct and inverse",
        "",
        "Covariances as [P11, P12; P22] (m²).",
        "",
        _md_table2(rep),
        "",
        "## Table 3 — robot and human in motion (Section 6.2)",
        "",
        f"Headings: '{rep.t3.heading_mode}' reading; velocities updated once per second; "
        f"2 inputs (heading noise {cfg.heading_std:g} rad). Computed = sigma points, "
        "covariances as [P11, P12; P22] (m²).",
        "",
        _md_table3(rep),
        "",
        "## Monte-Carlo convergence and heavy tails",
        "",
        _md_convergence(rep),
    ]
    if figures and rep.figures:
        parts += ["", "## Figures 8–14", ""]
        for f in rep.figures:
            parts += [f"### Figure {f.number}: `{f.path.name}`", "",
                      f"![Figure {f.number}]({f.path.name})", "", f.caption, ""]
    parts += ["", "## Deviations and interpretations", ""]
    parts += [f"{i}. **{t}.** {x}" for i, (t, x) in enumerate(DEVIATIONS, 1)]
    parts += ["", "## Differences above 10 %", "",
              f"{len(flagged)} of the {n_all} compared numbers differ from the paper's by more "
              "than 10 % (relative to the paper's value; for an off-diagonal covariance P12 "
              "relative to sqrt(P11 P22) of the paper's matrix, i.e. as a difference of "
              "correlation):", "",
              _table(["table", "row", "column", "quantity", "paper", "ours", "Δ", "why"],
                     flag_rows) if flag_rows else "(none)", ""]
    return "\n".join(parts)


def tables_text(rep: Report) -> str:
    """The three tables as Markdown (what the command prints)."""
    return "\n\n".join((
        "Table 1\n\n" + _md_table1(rep), "Table 2\n\n" + _md_table2(rep),
        "Table 3\n\n" + _md_table3(rep),
        "Checks\n\n" + "\n".join(f"{'PASS' if ok else 'FAIL'}: {n} — {d}"
                                 for n, ok, d in rep.checks),
        "The paper's claims\n\n" + "\n".join(f"{'MET' if m else 'NOT MET'}: {c} [{r}] — {d}"
                                               for c, r, m, d in rep.claims)))


# ----------------------------------------------------------------------------- command line


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="hrnav-paper",
        description="Regenerate the tables and figures of Palm & Lilienthal (2024), Section 6, "
                    "and write a report comparing them with the paper's.")
    parser.add_argument("--out", type=Path, default=Path("runs/paper"),
                        help="output directory for report.md, report.json and the PNGs "
                             "(default: runs/paper)")
    parser.add_argument("--seed", type=int_at_least(0), default=0,
                        help="Monte-Carlo seed (default 0)")
    parser.add_argument("--samples", type=int_at_least(100), default=100_000,
                        help="Monte-Carlo draws per measured value (default 100000)")
    parser.add_argument("--json", action="store_true",
                        help="also write report.json and print it instead of the tables")
    parser.add_argument("--no-figures", action="store_true", help="skip Figures 8-14")
    parser.add_argument("--heading-mode", default=DEFAULT_HEADING_MODE, choices=HEADING_MODES,
                        help="reading of the moving scenario's headings (default "
                             f"{DEFAULT_HEADING_MODE}, the text read literally)")
    parser.add_argument("--width-fraction", type=float, default=None,
                        help="Gaussian sigma / bell a of Table 1 and Figures 9-10 as a "
                             "fraction of the sector size (default: fitted to the paper; "
                             "0.5 is the fuzzy model's default)")
    args = parser.parse_args(argv)
    try:
        config = ReproductionConfig(seed=args.seed, samples=args.samples,
                                    heading_mode=args.heading_mode,
                                    width_fraction=args.width_fraction)
        check_output_dir(args.out, "--out")
        args.out.mkdir(parents=True, exist_ok=True)
        rep = build_report(config, args.out, figures=not args.no_figures)
    except (ValueError, ImportError) as exc:
        print(f"hrnav-paper: error: {exc}", file=sys.stderr)
        return 2
    (args.out / "report.md").write_text(to_markdown(rep), encoding="utf-8")
    if args.json:
        text = json.dumps(rep.to_dict(), indent=1)
        (args.out / "report.json").write_text(text, encoding="utf-8")
        print(text)
    else:
        print(tables_text(rep))
        print(f"\nwrote {args.out / 'report.md'} and {len(rep.figures)} figures "
              f"in {rep.runtime_s:.1f} s")
    return 0 if all(ok for _, ok, _ in rep.checks) else 1

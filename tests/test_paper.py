"""The paper reproduction (``python -m hrnav_env.paper``): its numbers against the paper's
tables, Monte Carlo and independent re-implementations."""

import itertools
import json
import math
import os

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

from hrnav_env.core import estimate_crossing
from hrnav_env.core.fuzzy import TSCrossingModel
from hrnav_env.core.geometry import crossing_point
from hrnav_env.paper import reference as ref
from hrnav_env.paper import report as report_module
from hrnav_env.paper.report import FLAG_THRESHOLD, build_report, main, to_markdown
from hrnav_env.paper.scenario import PAPER_INPUT, MovingScenario, input_cov
from hrnav_env.paper.tables import (
    ReproductionConfig,
    convergence_study,
    cov_residual,
    draw_inputs,
    fit_widths,
    fuzzy_points,
    heading_search,
    literal_eq42,
    measure,
    measure_exact,
)

SMALL = dict(samples=3000, filter_runs=200)


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    rc = main(["--out", str(out), "--samples", "3000", "--seed", "0", "--json"])
    return rc, out, json.loads((out / "report.json").read_text())


@pytest.fixture(scope="module")
def report():
    return build_report(ReproductionConfig(**SMALL), figures=False)


# ----------------------------------------------------------------------------- the command


def test_command_writes_every_table_and_figure(cli_run):
    rc, out, data = cli_run
    assert rc == 0, [c for c in data["checks"] if not c["passed"]]
    md = (out / "report.md").read_text()
    for heading in ("## Table 1", "## Table 2", "## Table 3", "## Figures 8–14",
                    "## Deviations and interpretations", "## Differences above 10 %"):
        assert heading in md
    numbers = sorted(int(f["number"]) for f in data["figures"])
    assert numbers == list(range(8, 15))
    for f in data["figures"]:
        png = out / f["file"]
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (f["width_px"], f["height_px"]) == (800, 600)
        assert f"]({f['file']})" in md  # embedded in the report
    assert len(data["table1"]) == 16 and len(data["table3"]["rows"]) == 5
    assert data["config"]["samples"] == 3000
    # the literal heading reading is the default, for the tables and Figure 13 alike
    assert data["config"]["heading_mode"] == "motion"
    assert data["table3"]["heading_mode"] == "motion"
    assert "'motion'" in next(f for f in data["figures"] if f["number"] == "13")["caption"]
    # the report names the reading of Table 1 and the widths it fitted
    assert "column 5 = gaussian 7.5° at 0.02 rad" in md
    assert "Membership width fit" in md and data["width_fits"]["used"]


def test_claims_are_reported_but_do_not_set_the_exit_code(cli_run, monkeypatch, tmp_path):
    rc, out, data = cli_run
    claims = {c["reading"]: c for c in data["claims"] if c["claim"].startswith("Table 3")}
    # the paper's 'stds fall at every instant' holds for the velocity and fixed readings,
    # not for the literal one (std_yc rises t1 -> t2 when the headings jump at 1 s) ...
    assert claims["velocity"]["met"] and claims["fixed"]["met"]
    assert not claims["motion (used)"]["met"] and "t1 -> t2" in claims["motion (used)"]["detail"]
    # ... which is reported, while the command still exits 0
    assert rc == 0 and "NOT MET" in (out / "report.md").read_text()
    # a failing regression check does set it
    monkeypatch.setattr(report_module, "_checks",
                        lambda *a: [("forced failure", False, "test")])
    assert main(["--out", str(tmp_path), "--samples", "300", "--no-figures",
                 "--width-fraction", "0.5"]) == 1


def test_two_input_computed_matches_paper_table2(cli_run):
    _, _, data = cli_run
    rows = {r["key"]: r for r in data["table2"]["rows"]}
    for key in ("2in_sigma", "2in_lin"):
        sx, sy = rows[key]["computed"]["std"]
        assert 0.144 * 0.97 <= sx <= 0.145 * 1.03
        assert 0.124 * 0.97 <= sy <= 0.126 * 1.03
        assert abs(sx - 0.145) / 0.145 < 0.03 and abs(sy - 0.126) / 0.126 < 0.03


def test_bad_arguments_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--out", str(tmp_path), "--samples", "5"])
    assert exc.value.code == 2
    assert "--samples" in capsys.readouterr().err


@pytest.mark.parametrize("kwargs, name", [
    (dict(samples=10), "samples"), (dict(seed=-1), "seed"), (dict(heading_std=0.0),
                                                              "heading_std"),
    (dict(sectors=(7.0,)), "sectors"), (dict(memberships=("square",)), "memberships"),
    (dict(heading_mode="sideways"), "heading_mode"), (dict(filter_runs=2), "filter_runs"),
    (dict(width_fraction=0.0), "width_fraction"), (dict(width_fraction=5.0), "width_fraction"),
    (dict(width_fraction="0.3"), "width_fraction"), (dict(width_fraction=math.nan),
                                                     "width_fraction"),
])
def test_config_validation_names_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        ReproductionConfig(**kwargs)


def test_same_seed_same_numbers_other_seed_other_draws():
    small = dict(samples=500, filter_runs=20)
    a = build_report(ReproductionConfig(**small, seed=3), figures=False)
    b = build_report(ReproductionConfig(**small, seed=3), figures=False)
    c = build_report(ReproductionConfig(**small, seed=4, width_fraction=0.5), figures=False)
    da, db, dc = (r.to_dict() for r in (a, b, c))
    for d in (da, db, dc):
        d.pop("runtime_s")
    assert da == db
    assert da["table2"]["rows"][0]["measured"] != dc["table2"]["rows"][0]["measured"]
    assert da["table2"]["rows"][0]["computed"] == dc["table2"]["rows"][0]["computed"]


# ----------------------------------------------------------------------------- Table 1


def test_table1_reading_follows_the_text():
    # the text: at 0.02 rad Gaussian sets match better, "see columns 4 and 5". In the
    # paper's own numbers the better match (fuzzy measured vs computed) is column 5's, so
    # the reading must put the Gaussian sets there and the bell sets in column 4
    def mismatch(i):
        return abs(ref.TABLE1[("fuzzy", "measured", "std_xc")][i]
                   / ref.TABLE1[("fuzzy", "computed", "std_xc")][i] - 1.0)

    cols = ref.TABLE1_COLUMNS
    gauss = [i for i, c in enumerate(cols) if c[:2] == (0.02, "gaussian") and c[2] == 7.5]
    bell = [i for i, c in enumerate(cols) if c[:2] == (0.02, "bell") and c[2] == 7.5]
    assert len(gauss) == len(bell) == 1
    assert mismatch(gauss[0]) < mismatch(bell[0])
    # the two readings differ only in the shapes, and the other one is kept for evidence
    other = ref.TABLE1_COLUMNS_GAUSSIAN_FIRST
    assert [(s, sec) for s, _, sec in cols] == [(s, sec) for s, _, sec in other]
    assert cols != other


def test_width_fit_beats_the_default_width_and_is_reproducible():
    cfg = ReproductionConfig(samples=1000)
    fits = fit_widths(cfg)
    assert set(fits) == {"gaussian", "bell"}
    for m, fit in fits.items():
        curve = dict(fit.curve)
        assert fit.residual == min(curve.values()) and curve[fit.fraction] == fit.residual
        assert fit.residual < curve[0.5], m  # sector / 2 is not the best width
        assert all(ref.TABLE1_COLUMNS[i][1] == m and ref.TABLE1_COLUMNS[i][2] in (15.0, 7.5)
                   for i in fit.columns)
        # recompute the residual at the fitted width independently
        rel = []
        for i in fit.columns:
            std, _, sector = ref.TABLE1_COLUMNS[i]
            model = TSCrossingModel(sector, m, fit.fraction * sector)
            pts = fuzzy_points(model, draw_inputs(PAPER_INPUT, input_cov(std), 1000, 0))
            s = np.std(pts, axis=0, ddof=1)
            for q, name in enumerate(("std_xc", "std_yc")):
                paper = ref.TABLE1[("fuzzy", "measured", name)][i]
                rel.append((s[q] - paper) / paper)
        assert fit.residual == pytest.approx(math.sqrt(np.mean(np.square(rel))), rel=1e-9)
    # the paper's 15 deg bell values (0.061 / 0.034 against an exact 0.138) need sets
    # narrower than sector / 2
    assert fits["bell"].fraction < 0.5


def test_table1_uses_the_fitted_widths(report):
    assert report.width_fits and report.widths["bell"] == report.width_fits["used"][
        "bell"].fraction
    for c in report.t1:
        frac = report.widths[c.membership]
        assert c.width_deg == pytest.approx(frac * c.sector_deg)


def test_fuzzy_errors_shrink_with_sector_size(report):
    for membership in ("gaussian", "bell"):
        for std in (0.02, 0.05):
            cols = sorted((c for c in report.t1 if c.membership == membership
                           and c.input_std == std), key=lambda c: -c.sector_deg)
            assert [c.sector_deg for c in cols] == [60.0, 30.0, 15.0, 7.5]
            for attr in ("crossing_error", "surface_rms", "cov_error"):
                errs = [getattr(c, attr) for c in cols]
                assert all(a > b for a, b in itertools.pairwise(errs)), (attr, errs)
    fine = next(c for c in report.t1 if c.membership == "gaussian" and c.sector_deg == 7.5
                and c.input_std == 0.02)
    # fine Gaussian sets: the fuzzy linearization (eq 26) is within 2 % of the exact one
    assert fine.cov_error < 0.02
    assert np.allclose(fine.fuzzy_computed.std, fine.nonfuzzy_computed.std, rtol=0.02)


def test_table1_paper_columns_mapped(report):
    mapped = {c.paper_index: c for c in report.t1 if c.paper_index is not None}
    assert sorted(mapped) == list(range(len(ref.TABLE1_COLUMNS)))
    for i, (std, membership, sector) in enumerate(ref.TABLE1_COLUMNS):
        c = mapped[i]
        assert (c.input_std, c.membership, c.sector_deg) == (std, membership, sector)
    # the paper's non-fuzzy std at 0.05 rad (0.366) and at 0.02 rad, column 1 (0.143)
    assert mapped[5].nonfuzzy_computed.std[0] == pytest.approx(0.366, rel=0.02)
    assert mapped[0].nonfuzzy_computed.std[0] == pytest.approx(0.143, rel=0.02)


def test_nonfuzzy_measured_agrees_with_computed(report):
    for c in report.t1:
        m, comp = c.nonfuzzy_measured, c.nonfuzzy_computed
        z = np.abs(m.std - comp.std) / np.asarray(m.std_se)
        assert np.all(z < 4.0), (c.input_std, z)


# ----------------------------------------------------------------------------- Table 2


def test_table2_rows_against_monte_carlo_and_inverse(report):
    t2 = report.t2
    for key in ("2in_sigma", "2in_lin", "6in_sigma", "6in_lin"):
        r = t2.row(key)
        z = np.abs(r.measured.std - r.computed.std) / np.asarray(r.measured.std_se)
        assert np.all(z < 4.0), (key, z)
    # 6 inputs add position noise: strictly larger than 2 inputs
    assert np.all(t2.row("6in_sigma").computed.std > t2.row("2in_sigma").computed.std)
    inv = t2.row("inverse").detail
    assert np.allclose(inv["linearization_input_std"], 0.02, rtol=1e-9)
    assert np.allclose(inv["sigma_point_input_std"], 0.02, rtol=1e-6)
    target = np.array(inv["target_output_std"])
    z = np.abs(np.array(inv["closed_loop_output_std"]) - target) / np.array(
        inv["closed_loop_output_std_se"])
    assert np.all(z < 4.0)
    printed = t2.row("inverse_of_printed").detail
    assert np.allclose(printed["std_inverse_input_std"], (0.0211, 0.0181), atol=1e-4)


def test_literal_eq42_agrees_with_scaled_transform():
    x = np.array([1.78, 3.69, 2.0, 0.0, 4.0, 10.0])
    est = estimate_crossing(x, input_cov(0.02), "sigma_point", alpha=1e-2)
    for alpha in (1e-2, 0.5, 1.0):
        mean, cov = literal_eq42(x, 0.02, alpha)
        # the paper's own weights violate its bound -1 < W0 < 1 for alpha < 1/sqrt(2)
        assert np.allclose(mean, est.mean, atol=1e-4)
        assert np.allclose(np.sqrt(np.diag(cov)), est.std, rtol=1e-3)
    lam = 1e-4 * 2 - 2
    assert lam / (2 + lam) < -1


def test_sigma_sensitivity_is_tiny(report):
    stds = np.array([s["std"] for s in report.t2.sigma_sensitivity])
    assert np.ptp(stds, axis=0).max() / stds.mean() < 1e-3


# ----------------------------------------------------------------------------- Table 3


def test_moving_scenario_kinematics():
    m = MovingScenario()
    # one second of the start velocity, then 0.5 s of the updated one (ydot scaled once)
    x = m.inputs_at(1.5)
    assert np.allclose(x[2:4], [2 - 0.21 * 1.5, 0.24 + 0.5 * 0.24 * 1.2])
    assert np.allclose(x[4:6], [4 - 0.26 * 1.5, 10 - 0.24 - 0.5 * 0.24 * 0.9])
    # positions are continuous across an update; headings are the direction of motion
    before, after = m.inputs_at(2.0 - 1e-7), m.inputs_at(2.0 + 1e-7)
    assert np.allclose(before[2:], after[2:], atol=1e-6)
    d = m.inputs_at(2.5)[2:4] - m.inputs_at(2.4)[2:4]
    assert m.inputs_at(2.45)[0] == pytest.approx(math.atan2(d[1], d[0]) % (2 * math.pi))
    # the literal reading keeps the printed start headings for the first second
    lit = MovingScenario(heading_mode="motion")
    assert np.allclose(lit.inputs_at(0.58)[:2], (1.78, 3.69))
    assert not np.allclose(lit.inputs_at(1.58)[:2], (1.78, 3.69))
    assert np.allclose(MovingScenario(heading_mode="fixed").inputs_at(4.58)[:2], (1.78, 3.69))


def test_moving_std_falls_and_matches_monte_carlo(report):
    rows = report.t3.rows
    assert report.t3.heading_mode == "motion"
    assert [r.time for r in rows] == [0.58, 1.58, 2.58, 3.58, 4.58]
    assert len(rows) == len(ref.TABLE3)
    velocity = np.array([a["std"] for a in report.t3.alternatives["velocity"]])
    for i in (0, 1):
        s = [r.sigma_point.std[i] for r in rows]
        # literal reading: falls from the first heading update on, and overall
        assert all(a > b for a, b in itertools.pairwise(s[1:])) and s[-1] < s[0], s
        # as the direction of motion throughout, the std falls at every instant, by more
        # than 15 % (the paper's Table 3: 24 % in x, 39 % in y)
        v = velocity[:, i]
        assert all(a > b for a, b in itertools.pairwise(v)) and v[-1] / v[0] < 0.85, v
    # the literal reading's jump: the headings turn to the direction of motion at 1 s
    assert rows[1].sigma_point.std[1] > rows[0].sigma_point.std[1]
    for r in rows:
        assert r.valid
        z = np.abs(r.measured.std - r.sigma_point.std) / np.asarray(r.measured.std_se)
        assert np.all(z < 4.0), (r.time, z)


def test_no_heading_pair_reproduces_the_paper_table3_cov():
    res = heading_search(MovingScenario(), 0.02)
    assert len(res) == len(ref.TABLE3)
    cov = input_cov(0.02)
    rng = np.random.default_rng(0)
    for r, p in zip(res, ref.TABLE3, strict=True):
        x = MovingScenario().inputs_at(r["time"])
        best = x.copy()
        best[:2] = r["best_headings"]
        # the reported residual is that of the reported pair, and no better than the
        # reading's own headings' ...
        own = cov_residual(estimate_crossing(best, cov, "linearization").cov, p["P"])
        assert float(own) == pytest.approx(r["best_residual"], rel=1e-9)
        assert r["best_residual"] <= r["used_residual"]
        # ... a local minimum: nearby random pairs do not beat it
        near = np.broadcast_to(best, (200, 6)).copy()
        near[:, :2] += rng.normal(0.0, 0.01, (200, 2))
        others = cov_residual(estimate_crossing(near, cov, "linearization").cov, p["P"])
        assert np.all(others >= r["best_residual"] - 1e-9)
        # and still several per cent off: no pair reproduces the printed P
        assert r["best_residual"] > 0.05


def test_table2_copied_covariance_is_reported_as_the_papers():
    two, direct = ref.TABLE2["2 inputs, sigma points"], ref.TABLE2["direct solution"]
    # the 2-input row's measured covariance is the direct row's, digit for digit, and its
    # P11 belongs to the direct row's measured std, not to the 2-input row's own
    assert two["covar"] == direct["covar"]
    assert math.sqrt(two["covar"][0][0]) == pytest.approx(direct["std_xc"][1], abs=5e-4)
    assert abs(math.sqrt(two["covar"][0][0]) - two["std_xc"][1]) > 0.01


def test_table2_copied_cell_reason(report):
    for c in report.comparisons:
        if c.table == "Table 2" and c.row == "2 inputs, sigma points" and \
                c.column == "measured" and c.quantity.startswith("P"):
            assert "copied" in c.reason and "sample size" not in c.reason, c


def test_tracked_filter_is_not_overconfident(report):
    for r in report.t3.tracked:
        meas, se = r.measured.std, np.asarray(r.measured.std_se)
        # the filter's covariance covers the actual spread of its estimates ...
        assert np.all(r.computed_std >= meas - 3 * se), (r.time, r.computed_std, meas)
        # ... without being uselessly wide, and the estimates are unbiased
        assert np.all(r.computed_std <= 1.6 * meas)
        # unbiased once the headings are the direction of motion (the trackers' model);
        # before the first update the literal reading's agents move off their headings
        if r.time > MovingScenario().update_period:
            assert np.all(np.abs(r.bias) < 4 * meas / math.sqrt(r.measured.n))
        # filtering 25 Hz measurements beats one measurement's 0.02 rad
        assert r.heading_std_actual < 0.02


# ----------------------------------------------------------------------------- estimators


def test_measure_switches_to_robust_for_heavy_tails():
    x = np.array([1.78, 3.69, 2.0, 0.0, 4.0, 10.0])
    cov = input_cov(0.02)
    assert measure_exact(x, cov, 2000, 0).estimator == "sample"
    # a heading difference 2 std from parallel: Cauchy-like tails, robust estimates
    x_near = x.copy()
    x_near[1] = x[0] + math.pi + 2 * 0.3 * math.sqrt(2)
    cov_wide = input_cov(0.3)
    res = [measure_exact(x_near, cov_wide, 20000, s) for s in (0, 1)]
    assert all(r.estimator == "robust" and "does not converge" in r.note for r in res)
    # robust scales are stable across seeds where the sample std is not
    a, b = res
    assert np.allclose(a.std, b.std, rtol=0.1)
    pts = [crossing_point(draw_inputs(x_near, cov_wide, 20000, s)).point for s in (0, 1)]
    plain = [measure(p).std for p in pts]
    assert max(plain[0].max(), plain[1].max()) > 10 * a.std.max()


def test_flagged_differences_have_reasons(report):
    assert report.comparisons
    for c in report.comparisons:
        assert c.flagged == (abs(c.rel) > FLAG_THRESHOLD)
        if c.flagged:
            assert c.reason, c
    md = to_markdown(report, figures=False)
    n_flag = sum(c.flagged for c in report.comparisons)
    assert f"{n_flag} of the {len(report.comparisons)} compared numbers" in md


def test_convergence_study_separates_light_and_heavy_tails():
    rows = {r["heading_std"]: r for r in convergence_study(ReproductionConfig(samples=20000))}
    for std in (0.02, 0.05):
        r = rows[std]
        assert r["parallel_margin"] > 10 and r["estimator"] == "sample"
        # light tails: plain and robust agree and match the linearization at the largest n
        assert r["sample_std_xc"][-1] == pytest.approx(r["robust_std_xc"][-1], rel=0.03)
        assert r["sample_std_xc"][-1] == pytest.approx(r["linearization_std_xc"], rel=0.03)
    heavy = rows[0.3]
    assert heavy["parallel_margin"] < 5 and heavy["estimator"] == "robust"
    # heavy tails: the sample std is dominated by near-parallel draws, the robust one is not
    assert heavy["sample_std_xc"][-1] > 2 * heavy["robust_std_xc"][-1]
    assert heavy["robust_std_xc"][-1] == pytest.approx(heavy["linearization_std_xc"], rel=0.15)

"""The estimator registry (hrnav_env.core.registry) and crossing_estimator.

* every method has one record, and its kernels agree with the checked entry point
  :func:`estimate_crossing` (the reference) on the environments' block covariance, on
  the fallbacks (pivots not clearly positive, known inputs, covariances without the block
  structure) and in batches;
* parameters are checked once, when the estimator is built, by the core's rules;
* the environments and the calibration study reach the core through public names only
  (issue 10: "so the env stops reaching into private helpers").

Tolerances: the kernels re-associate floating-point sums and factor the block covariance
their own way, and the default sigma points (alpha = 1e-3) cancel large weights, so
1e-9 relative and 1e-9 m (m^2) absolute, the bound of tests/test_speed_paths.py. The
methods without kernels run :func:`estimate_crossing` itself and must agree exactly.
"""

from __future__ import annotations

import ast
import pickle
from pathlib import Path

import numpy as np
import pytest

import hrnav_env
from hrnav_env.core import METHODS, crossing_estimator, estimate_crossing
from hrnav_env.core.fastpath import block_cov
from hrnav_env.core.registry import METHOD_PARAMS, REGISTRY, check_method_params, method_spec

KERNEL_METHODS = ("linearization", "sigma_point")
FIELDS = ("x_c", "y_c", "P_xx", "P_xy", "P_yy", "s_R", "s_H", "sin_angle", "valid")
# small enough that fuzzy and Monte Carlo stay quick, with each method's own parameters
PARAMS = {
    "linearization": [{}, {"parallel_tol": 1e-3}],
    "sigma_point": [{}, {"kind": "julier"}, {"alpha": 0.5, "beta": 1.0, "kappa": 1.0}],
    "fuzzy_linearization": [{}, {"sector_deg": 15.0, "membership": "bell"}],
    "fuzzy_sigma_point": [{}, {"kind": "julier"}],
    "monte_carlo": [{"n_samples": 500, "seed": 3}],
}
CASES = [(m, p) for m in METHODS for p in PARAMS[m]]


def _reference(m, hv, pv, ph, method, params):
    est = estimate_crossing(np.array(m), np.array(block_cov(hv, pv, ph)), method, **params)
    return (float(est.mean[0]), float(est.mean[1]), float(est.cov[0, 0]),
            float(est.cov[0, 1]), float(est.cov[1, 1]), float(est.s_robot),
            float(est.s_human), float(est.sin_angle), bool(est.valid))


def _problem(rng):
    """Means whose paths cross ahead of both agents, and a random block covariance."""
    phr, phh = rng.uniform(-np.pi, np.pi), 0.0
    while abs(np.sin(phh - phr)) < 0.3:
        phh = rng.uniform(-np.pi, np.pi)
    xc = rng.uniform(-5, 5, 2)
    s_r, s_h = rng.uniform(2.0, 9.0, 2)
    pr = xc - s_r * np.array([np.cos(phr), np.sin(phr)])
    p_h = xc - s_h * np.array([np.cos(phh), np.sin(phh)])
    m = [float(phr), float(phh), *map(float, pr), *map(float, p_h)]
    # heading stds up to ~0.15 rad and positions ~0.2 m, as the env's tracker reports
    a = rng.normal(size=(3, 3)) * np.array([0.05, 0.1, 0.1])
    ph = (a @ a.T + np.diag([1e-4, 1e-3, 1e-3])).tolist()
    hv, pv = (float(v) for v in rng.uniform(1e-5, 1e-2, 2))
    return m, hv, pv, ph


def _assert_close(got, want, exact: bool):
    assert len(got) == len(want) == len(FIELDS)
    for name, g, w in zip(FIELDS, got, want, strict=True):
        if name == "valid":
            assert bool(g) == bool(w), name
        elif exact:
            assert g == w, name
        else:
            np.testing.assert_allclose(g, w, rtol=1e-9, atol=1e-9, err_msg=name)


# -- the records ----------------------------------------------------------------------
def test_every_method_has_one_record_with_its_parameters_and_equations():
    assert tuple(REGISTRY) == METHODS
    for name in METHODS:
        spec = method_spec(name)
        assert spec.name == name
        assert set(spec.params) == METHOD_PARAMS[name]
        assert "parallel_tol" in spec.params
        assert "eq" in spec.equations or "Section" in spec.equations
        kernels = (spec.scalar, spec.scalar_blocks, spec.batch)
        # linearization and sigma points have all three kernels; the others none
        assert all(k is not None for k in kernels) == (name in KERNEL_METHODS)
        assert all(k is None for k in kernels) == (name not in KERNEL_METHODS)
        assert spec.sigma == ("kind" in spec.params)


# -- scalar ---------------------------------------------------------------------------
@pytest.mark.parametrize(("method", "params"), CASES)
def test_scalar_equals_the_checked_entry_point(method, params):
    rng = np.random.default_rng(1)
    est = crossing_estimator(method, **params)
    for _ in range(3 if method == "monte_carlo" else 20):
        m, hv, pv, ph = _problem(rng)
        want = _reference(m, hv, pv, ph, method, params)
        _assert_close(est.scalar(m, hv, pv, ph), want, exact=method not in KERNEL_METHODS)
        # the caller's heading cosines and sines give the same numbers
        trig = (np.cos(m[0]), np.sin(m[0]), np.cos(m[1]), np.sin(m[1]))
        _assert_close(est.scalar(m, hv, pv, ph, tuple(map(float, trig))), want,
                      exact=method not in KERNEL_METHODS)


@pytest.mark.parametrize("params", PARAMS["sigma_point"])
def test_sigma_point_fallbacks_equal_the_checked_entry_point(params):
    """The block factor needs every pivot clearly positive; otherwise the semi-definite
    factor over the inputs that carry variance, or none at all."""
    est = crossing_estimator("sigma_point", **params)
    rng = np.random.default_rng(2)
    m, hv, pv, ph = _problem(rng)
    u = np.array([0.1, 0.3, -0.2])
    rank_one = (np.outer(u, u)).tolist()  # pivots 2 and 3 of the block are zero
    for case in ((hv, 0.0, ph), (0.0, pv, ph), (hv, pv, rank_one), (0.0, 0.0, [[0.0] * 3] * 3)):
        want = _reference(m, *case, "sigma_point", params)
        _assert_close(est.scalar(m, *case), want, exact=False)
    zero = est.scalar(m, 0.0, 0.0, [[0.0] * 3] * 3)
    assert zero[2:5] == (0.0, 0.0, 0.0)


def test_block_kernels_equal_the_general_scalar_kernels():
    """``scalar_blocks`` on (hv, pv, ph) and ``scalar`` on the validated 6x6 matrix."""
    from hrnav_env.core import fastpath
    from hrnav_env.core.registry import SigmaWeights, sigma_point_params

    rng = np.random.default_rng(3)
    weights = SigmaWeights(sigma_point_params({}))
    for name in KERNEL_METHODS:
        spec = method_spec(name)
        for _ in range(20):
            m, hv, pv, ph = _problem(rng)
            C, L, active = fastpath.check_cov_scalar(block_cov(hv, pv, ph))
            _assert_close(spec.scalar_blocks(m, hv, pv, ph, 1e-6, weights),
                          spec.scalar(m, C, L, active, 1e-6, weights), exact=False)


# -- batch ----------------------------------------------------------------------------
@pytest.mark.parametrize(("method", "params"), CASES)
def test_batch_equals_one_call_per_problem(method, params):
    rng = np.random.default_rng(4)
    problems = [_problem(rng) for _ in range(3 if method == "monte_carlo" else 12)]
    mean = np.array([p[0] for p in problems])
    cov = np.array([block_cov(*p[1:]) for p in problems])
    got = crossing_estimator(method, **params).batch(mean, cov)
    assert all(np.shape(a) == (len(problems),) for a in got)
    assert got[-1].dtype == np.bool_
    for j, p in enumerate(problems):
        want = _reference(*p, method, params)
        _assert_close([a[j] for a in got], want, exact=method not in KERNEL_METHODS)


@pytest.mark.parametrize("method", KERNEL_METHODS)
def test_batch_without_the_block_structure_takes_the_general_path(method):
    """A correlation of the robot's heading and x position breaks the block structure
    (the robot's block is diagonal there): the general batched estimate, still equal to
    one checked call per problem."""
    rng = np.random.default_rng(5)
    problems = [_problem(rng) for _ in range(6)]
    mean = np.array([p[0] for p in problems])
    cov = np.array([block_cov(*p[1:]) for p in problems])
    cov[:, 0, 2] = cov[:, 2, 0] = 0.3 * np.sqrt(cov[:, 0, 0] * cov[:, 2, 2])
    got = crossing_estimator(method).batch(mean, cov)
    for j in range(len(problems)):
        est = estimate_crossing(mean[j], cov[j], method)
        want = (*est.mean, est.cov[0, 0], est.cov[0, 1], est.cov[1, 1], est.s_robot,
                est.s_human, est.sin_angle, est.valid)
        _assert_close([a[j] for a in got], want, exact=False)


# -- parameters -----------------------------------------------------------------------
@pytest.mark.parametrize(("method", "params", "names"), [
    ("bogus", {}, ("method", "linearization")),
    (["sigma_point"], {}, ("method",)),
    ("linearization", {"alpha": 0.5}, ("alpha", "parallel_tol")),
    ("linearization", {"parallel_tol": 2.0}, ("parallel_tol",)),
    ("linearization", {"parallel_tol": float("nan")}, ("parallel_tol",)),
    ("sigma_point", {"kind": "bogus"}, ("kind",)),
    ("sigma_point", {"alpha": -1.0}, ("alpha",)),
    ("sigma_point", {"sector_deg": 15.0}, ("sector_deg",)),
    ("fuzzy_linearization", {"sector_deg": -3.0}, ("sector",)),
    ("fuzzy_linearization", {"membership": "round"}, ("membership",)),
    ("fuzzy_sigma_point", {"kappa": [1]}, ("kappa",)),
    ("monte_carlo", {"n_samples": 1}, ("n_samples",)),
    ("monte_carlo", {"robust": "yes"}, ("robust",)),
    ("monte_carlo", {"seed": -1}, ("seed",)),
    ("monte_carlo", {"seed": True}, ("seed",)),
])
def test_bad_parameters_are_refused_when_the_estimator_is_built(method, params, names):
    with pytest.raises(ValueError) as exc:
        crossing_estimator(method, **params)
    for name in names:
        assert name in str(exc.value)


def test_check_method_params_returns_the_tolerance_and_refuses_a_non_dict():
    assert check_method_params("linearization", {"parallel_tol": 1e-3}) == 1e-3
    with pytest.raises(ValueError, match="params must be a dict"):
        check_method_params("linearization", [("parallel_tol", 1e-3)])


@pytest.mark.parametrize(("method", "params"), [c for c in CASES if c[0] != "monte_carlo"])
def test_estimator_pickles_and_repeats(method, params):
    est = crossing_estimator(method, **params)
    clone = pickle.loads(pickle.dumps(est))
    assert (clone.method, clone.params) == (method, params)
    m, hv, pv, ph = _problem(np.random.default_rng(6))
    assert clone.scalar(m, hv, pv, ph) == est.scalar(m, hv, pv, ph)


# -- no private core names outside the core -----------------------------------------
def _core_module(node: ast.ImportFrom, package: str) -> str | None:
    """The absolute module of a ``from ... import`` inside ``package``, if in the core."""
    if node.level:
        base = package.split(".")
        base = base[: len(base) - node.level + 1]
        module = ".".join(base + ([node.module] if node.module else []))
    else:
        module = node.module or ""
    return module if module.startswith("hrnav_env.core") else None


def private_core_uses(source: str, package: str) -> list[str]:
    """``from <core...> import _x``, ``import <core>._x`` names and ``alias._x``
    attribute reads of a core module bound by an import, in ``source``."""
    tree = ast.parse(source)
    bad, core_aliases = [], set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            module = _core_module(node, package)
            if module is None:
                continue
            for alias in node.names:
                if alias.name.startswith("_"):
                    bad.append(f"from {module} import {alias.name}")
                core_aliases.add(alias.asname or alias.name)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("hrnav_env.core"):
                    if alias.name.split(".")[-1].startswith("_"):
                        bad.append(f"import {alias.name}")
                    core_aliases.add(alias.asname or alias.name.split(".")[0])
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                and not node.attr.startswith("__")):
            root = node.value
            while isinstance(root, ast.Attribute):
                root = root.value
            if isinstance(root, ast.Name) and root.id in core_aliases:
                bad.append(f"{ast.unparse(node)}")
    return bad


def test_the_private_use_check_finds_what_it_looks_for():
    src = ("from ..core import fastpath\n"
           "from ..core.estimate import _sigma_params, estimate_crossing\n"
           "from hrnav_env.core.fastpath import _crossing as cross\n"
           "import hrnav_env.core.fastpath\n"
           "L = fastpath._cholesky_active(C, a, s)\n"
           "x = hrnav_env.core.fastpath._jacobian\n"
           "ok = fastpath.heading_trig(m)\n")
    found = private_core_uses(src, "hrnav_env.envs")
    assert sorted(found) == ["fastpath._cholesky_active",
                             "from hrnav_env.core.estimate import _sigma_params",
                             "from hrnav_env.core.fastpath import _crossing",
                             "hrnav_env.core.fastpath._jacobian"]
    # the same names from outside the core are not the core's
    assert private_core_uses("from ..world import _x\nfrom .x import _y\n",
                             "hrnav_env.envs") == []


@pytest.mark.parametrize("package", ["envs", "calibration"])
def test_envs_and_calibration_use_no_private_core_names(package):
    root = Path(hrnav_env.__file__).parent / package
    files = sorted(root.glob("*.py"))
    assert files
    bad = {f.name: private_core_uses(f.read_text(), f"hrnav_env.{package}")
           for f in files}
    assert {k: v for k, v in bad.items() if v} == {}

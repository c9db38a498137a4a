"""The registry of crossing-point estimators: one record per method name (issue 10).

Every caller that picks a method by name -- :func:`hrnav_env.core.estimate_crossing`, the
single environment's per-step estimate and the vector environment's batched one -- looks
the method up here instead of writing its own dispatch. A :class:`MethodSpec` holds

* ``params``: the method's parameter names, and :func:`check_method_params` their values
  (by the core's own rules: :func:`~hrnav_env.core.sigma_points.point_weights`,
  :func:`~hrnav_env.core.fuzzy.get_model`, ...);
* ``scalar``: the pure-Python kernel of one problem with a general, validated 6x6 input
  covariance (:mod:`hrnav_env.core.fastpath`);
* ``scalar_blocks``: the same for the environments' block-structured covariance
  (:func:`~hrnav_env.core.fastpath.block_cov`), skipping the general validation;
* ``batch``: the structure-of-arrays kernel for many problems
  (:mod:`hrnav_env.core.batched`).

A kernel is None where the method has none: the fuzzy methods and Monte Carlo go through
:func:`~hrnav_env.core.estimate_crossing` whole. Every kernel returns the 9-tuple
``(x_c, y_c, P_xx, P_xy, P_yy, s_R, s_H, sin_angle, valid)`` (floats, or arrays for
``batch``). The entry point for users is :func:`hrnav_env.core.crossing_estimator`.

Kernel signatures (``tol`` the parallel tolerance, ``weights`` a :class:`SigmaWeights`,
``trig`` the mean headings' cosines and sines or None):

* ``scalar(m, C, L, active, tol, weights, trig)`` -- ``C, L, active`` as from
  :func:`~hrnav_env.core.fastpath.check_cov_scalar`;
* ``scalar_blocks(m, hv, pv, ph, tol, weights, trig)`` -- robot heading and position
  variances ``hv``, ``pv`` and the pedestrian's 3x3 ``(phi_H, x_H, y_H)`` block ``ph``;
* ``batch(m, s, L, active, tol, weights)`` -- entry arrays as from
  :func:`~hrnav_env.core.batched.validate` and :func:`~hrnav_env.core.batched.cholesky`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from . import batched, fastpath
from ._checks import check_bool, check_choice, check_int
from .geometry import _check_tol
from .sigma_points import DEFAULT_ALPHA, DEFAULT_BETA, DEFAULT_KAPPA, point_weights

#: The method names, in the order the documentation lists them.
METHODS = (
    "linearization",
    "sigma_point",
    "fuzzy_linearization",
    "fuzzy_sigma_point",
    "monte_carlo",
)

_SIGMA = frozenset({"kind", "alpha", "beta", "kappa"})
_FUZZY = frozenset({"sector_deg", "membership"})
_TOL = frozenset({"parallel_tol"})

#: All six inputs, in the paper's order (phi_R, phi_H, x_R, y_R, x_H, y_H).
ALL_INPUTS = (0, 1, 2, 3, 4, 5)


class SigmaWeights(dict):
    """``n -> (c, w, wc_sum)`` of :func:`~hrnav_env.core.sigma_points.point_weights` for
    one parameter set (eq 38-40), computed on first use of each ``n``.

    A dict, so that a kernel's ``weights[n]`` is a plain lookup once the entry exists.
    """

    __slots__ = ("params",)

    def __init__(self, params: dict):
        super().__init__()
        self.params = params

    def __missing__(self, n: int):
        value = self[n] = point_weights(n, **self.params)
        return value


def sigma_point_params(params: dict) -> dict:
    """The sigma-point parameters ``kind, alpha, beta, kappa`` of ``params``, with the
    defaults of :mod:`hrnav_env.core.sigma_points` for those not given."""
    return {
        "kind": params.get("kind", "merwe"),
        "alpha": params.get("alpha", DEFAULT_ALPHA),
        "beta": params.get("beta", DEFAULT_BETA),
        "kappa": params.get("kappa", DEFAULT_KAPPA),
    }


# -- kernels ----------------------------------------------------------------------------
def _linearization_scalar(m, C, L, active, tol, weights, trig=None):
    """``P = J C J^T`` of one problem (eq 13-24, 29-33)."""
    return fastpath.linearize_scalar(m, C, active, tol, trig)


def _linearization_blocks(m, hv, pv, ph, tol, weights, trig=None):
    """``P = J C J^T`` (eq 13-24, 29-33) summed over the two independent blocks."""
    return fastpath.linearize_blocks(m, hv, pv, ph, tol, trig)


def _linearization_batch(m, s, L, active, tol, weights):
    """``P = J C J^T`` (eq 13-24, 29-33) of a batch."""
    return batched.linearize(m, s, active, tol)


def _sigma_point_scalar(m, C, L, active, tol, weights, trig=None):
    """The ``2k + 1`` sigma points along the Cholesky columns of the ``k`` uncertain
    inputs (eq 37-40), through the crossing, their weighted moments (eq 41-42)."""
    c, w, wc_sum = weights[len(active)]
    return fastpath.sigma_point_scalar(m, L, active, c, wc_sum, w, tol, trig)


def _sigma_point_blocks(m, hv, pv, ph, tol, weights, trig=None):
    """:func:`_sigma_point_scalar` of the block-structured covariance: its Cholesky factor
    written out (:func:`~hrnav_env.core.fastpath.block_cholesky`), or, when a pivot is not
    clearly positive, the semi-definite factor over the inputs that carry variance."""
    L = fastpath.block_cholesky(hv, pv, ph)
    if L is not None:
        c, w, wc_sum = weights[6]
        return fastpath.sigma_point_scalar(m, L, ALL_INPUTS, c, wc_sum, w, tol, trig)
    C = fastpath.block_cov(hv, pv, ph)
    active = [i for i in range(6) if C[i][i] > 0.0]
    if not active:  # every input known exactly: the mean crossing, zero covariance
        return fastpath.linearize_scalar(m, C, active, tol, trig)
    L = fastpath.cholesky_active(C, active, max(C[i][i] for i in active))
    c, w, wc_sum = weights[len(active)]
    return fastpath.sigma_point_scalar(m, L, active, c, wc_sum, w, tol, trig)


def _sigma_point_batch(m, s, L, active, tol, weights):
    """Sigma points (eq 37-42) of a batch sharing one set of uncertain inputs."""
    c, w, wc_sum = weights[len(active)]
    return batched.sigma_point(m, L, active, c, wc_sum, w, tol)


# -- parameter checks -------------------------------------------------------------------
def _check_sigma(params: dict) -> None:
    sp = {k: params[k] for k in _SIGMA if k in params}
    for n in range(7):  # a problem has 0 to 6 uncertain inputs
        point_weights(n, **sp)


def _check_fuzzy(params: dict) -> None:
    from .fuzzy import get_model

    get_model(**{k: params[k] for k in _FUZZY if k in params})


def _check_monte_carlo(params: dict) -> None:
    from .monte_carlo import MAX_SAMPLES, _make_rng

    if "n_samples" in params:
        check_int(params["n_samples"], "n_samples", 2, MAX_SAMPLES)
    if "robust" in params:
        check_bool(params["robust"], "robust")
    if "seed" in params:
        _make_rng(params["seed"])  # refuses what monte_carlo_crossing would refuse


@dataclass(frozen=True)
class MethodSpec:
    """One estimator: its name, parameters, kernels and the paper's equations.

    ``scalar``, ``scalar_blocks`` and ``batch`` follow the signatures of the module
    docstring, or are None when the method has no such kernel. ``sigma`` says whether the
    kernels read sigma-point weights.
    """

    name: str
    params: frozenset
    equations: str
    scalar: Callable | None = None
    scalar_blocks: Callable | None = None
    batch: Callable | None = None
    sigma: bool = False
    check: Callable[[dict], None] | None = None


REGISTRY: dict[str, MethodSpec] = {
    spec.name: spec
    for spec in (
        MethodSpec("linearization", _TOL, "Section 4, eq 13-24 and 29-33",
                   _linearization_scalar, _linearization_blocks, _linearization_batch),
        MethodSpec("sigma_point", _TOL | _SIGMA, "Section 5, eq 37-42",
                   _sigma_point_scalar, _sigma_point_blocks, _sigma_point_batch,
                   sigma=True, check=_check_sigma),
        MethodSpec("fuzzy_linearization", _TOL | _FUZZY, "eq 25-26 (Section 4.3.2)",
                   check=_check_fuzzy),
        MethodSpec("fuzzy_sigma_point", _TOL | _FUZZY | _SIGMA, "eq 54-57",
                   sigma=True, check=lambda p: (_check_sigma(p), _check_fuzzy(p))),
        MethodSpec("monte_carlo", _TOL | {"n_samples", "seed", "robust"},
                   "Section 6 (the 'measured' reference)", check=_check_monte_carlo),
    )
}
assert tuple(REGISTRY) == METHODS

#: The parameter names each method accepts.
METHOD_PARAMS = {name: set(spec.params) for name, spec in REGISTRY.items()}


def method_spec(method) -> MethodSpec:
    """The :class:`MethodSpec` of ``method``; ``ValueError`` naming the allowed methods."""
    # a str test first: a list would make the dict lookup raise "unhashable"
    if not isinstance(method, str) or method not in REGISTRY:
        check_choice(method, "method", METHODS)
    return REGISTRY[method]


def check_param_names(method: str, params: dict) -> None:
    """``ValueError`` for a parameter name ``method`` does not accept."""
    unknown = set(params) - REGISTRY[method].params
    if unknown:
        raise ValueError(
            f"unknown parameter(s) {sorted(unknown, key=repr)} for method {method!r}; "
            f"allowed: {sorted(REGISTRY[method].params)}"
        )


def check_method_params(method, params) -> float:
    """Check ``params`` for ``method`` -- names and values -- and return ``parallel_tol``.

    Raises ``ValueError`` naming the method or the offending parameter and what it allows.
    """
    spec = method_spec(method)
    if not isinstance(params, dict):
        raise ValueError(f"params must be a dict of parameter values for method {method!r}; "
                         f"got {type(params).__name__}")
    check_param_names(method, params)
    tol = _check_tol(params.get("parallel_tol", fastpath.PARALLEL_TOL))
    if spec.check is not None:
        spec.check(params)
    return tol

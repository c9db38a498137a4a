"""One entry point for the crossing-point estimate: :func:`estimate_crossing`.

Everything else in the project (environment, risk, agents) asks this function for the
mean and covariance of the crossing point, choosing the method by name:

==========================  ===========================================================
``"linearization"``         statistical linearization, ``P = J S J^T`` (Section 4,
                            eq 13-24 and 29-33)
``"sigma_point"``           sigma-point (unscented) transformation (Section 5, eq 37-42)
``"fuzzy_linearization"``   Takagi-Sugeno blend of the linearization parameters (eq 25-26)
``"fuzzy_sigma_point"``     sigma points through the TS crossing model (eq 54-57)
``"monte_carlo"``           sampled reference, the paper's "measured" values (Section 6)
==========================  ===========================================================

A single problem (``mean`` of shape (6,)) with the linearization or sigma-point method
takes a pure-Python fast path (:mod:`hrnav_env.core.fastpath`); batches are vectorised.
Which kernel serves which method is recorded once, in :mod:`hrnav_env.core.registry`.

The environments estimate one crossing per pedestrian and step from their own tracker
and odometry; they ask :func:`crossing_estimator` once for a :class:`CrossingEstimator`,
whose ``scalar`` and ``batch`` take the environments' block-structured input covariance
and skip the general validation (the parameters are checked when it is built).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import batched, fastpath
from ._checks import (
    MAX_POSITION,
    as_covariance,
    as_vector,
    check_crossing_limits,
    check_crossing_scale,
)
from .geometry import PARALLEL_TOL, _check_tol, _crossing_unchecked
from .linearization import std_and_rho
from .registry import (
    ALL_INPUTS,
    METHOD_PARAMS,
    METHODS,
    MethodSpec,
    SigmaWeights,
    check_method_params,
    check_param_names,
    method_spec,
    sigma_point_params,
)
from .sigma_points import unscented_transform

__all__ = [
    "METHODS",
    "METHOD_PARAMS",
    "CrossingEstimate",
    "CrossingEstimator",
    "crossing_estimator",
    "estimate_blocks_batch",
    "estimate_crossing",
    "result_from_scalar",
]


@dataclass(slots=True)
class CrossingEstimate:
    """Mean and covariance of the crossing point, with where it lies on both paths.

    Attributes
    ----------
    mean : ndarray (..., 2)
        Crossing point estimate ``(x_c, y_c)``.
    cov : ndarray (..., 2, 2)
        Its covariance (symmetric PSD).
    std : ndarray (..., 2)
        ``(sigma_xc, sigma_yc)``.
    rho : ndarray (...)
        Correlation coefficient of ``x_c`` and ``y_c`` (0 where a std is 0).
    valid : ndarray of bool (...)
        The mean paths cross ahead of both agents (not parallel, not behind).
    s_robot, s_human : ndarray (...)
        Signed distances (m) from each agent to the crossing of the mean paths; divide by
        the agent's speed for the time to the crossing.
    sin_angle : ndarray (...)
        ``sin(phi_H - phi_R)`` of the mean headings.
    method : str
        The method that produced the estimate.
    """

    mean: np.ndarray
    cov: np.ndarray
    std: np.ndarray
    rho: np.ndarray
    valid: np.ndarray
    s_robot: np.ndarray
    s_human: np.ndarray
    sin_angle: np.ndarray
    method: str

    def times(self, v_robot, v_human):
        """Times (s) for each agent to reach the crossing at the given speeds (m/s)."""
        return self.s_robot / np.asarray(v_robot), self.s_human / np.asarray(v_human)


def estimate_crossing(mean, cov, method: str = "sigma_point", **params) -> CrossingEstimate:
    """Mean and covariance of the crossing point for noisy headings and positions.

    Parameters
    ----------
    mean : array_like (..., 6)
        Input means in the paper's order ``(phi_R, phi_H, x_R, y_R, x_H, y_H)``
        (rad, rad, m, m, m, m); leading axes are a batch.
    cov : array_like (..., 6, 6)
        Input covariance, symmetric PSD. Zero rows mean "known exactly": the paper's
        2-input case is ``diag(s_R^2, s_H^2, 0, 0, 0, 0)``.
    method : str
        One of :data:`METHODS`.
    **params
        Method parameters: ``parallel_tol`` (all); ``kind`` (``"merwe"``/``"julier"``),
        ``alpha`` (default 1e-3), ``beta`` (2), ``kappa`` (0) for the sigma-point methods;
        ``sector_deg`` (7.5) and ``membership`` (``"gaussian"``, ``"bell"``,
        ``"triangular"``) for the fuzzy methods; ``n_samples``, ``seed``, ``robust`` for
        Monte Carlo. Unknown names raise ``ValueError``.

    Returns
    -------
    CrossingEstimate
    """
    spec = method_spec(method)
    if params:
        check_param_names(method, params)
        tol = _check_tol(params.get("parallel_tol", PARALLEL_TOL))
    else:
        tol = PARALLEL_TOL
    if spec.batch is not None:  # the methods with kernels: linearization, sigma points
        m_arr = np.asarray(mean, dtype=np.float64)
        c_arr = np.asarray(cov, dtype=np.float64)
        weights = SigmaWeights(sigma_point_params(params)) if spec.sigma else None
        if m_arr.shape == (6,) and c_arr.shape == (6, 6):
            return _estimate_scalar(m_arr, c_arr, spec, weights, tol)
        return _estimate_batched(m_arr, c_arr, spec, weights, tol)
    mean = as_vector(mean, "mean", 6)
    cov, chol = as_covariance(cov, "cov", 6, mean.shape[:-1])
    check_crossing_scale(mean, cov)
    shape = np.broadcast_shapes(mean.shape[:-1], cov.shape[:-2])
    mean = np.broadcast_to(mean, (*shape, 6))
    cov = np.broadcast_to(cov, (*shape, 6, 6))
    crossing = _crossing_unchecked(mean, tol)

    if method in ("fuzzy_linearization", "fuzzy_sigma_point"):
        from .fuzzy import get_model

        # parallel_tol goes to the model only when given, so default calls share one cache key
        options = {"parallel_tol": tol} if "parallel_tol" in params else {}
        model = get_model(params.get("sector_deg", 7.5), params.get("membership", "gaussian"),
                          **options)
        if method == "fuzzy_linearization":
            out_mean, out_cov = model.linearize(mean, cov)
        else:
            out_mean, out_cov = unscented_transform(
                model._point, mean, cov,
                _validated=(mean, cov, np.broadcast_to(chol, cov.shape)),
                **sigma_point_params(params),
            )
    else:
        from .monte_carlo import monte_carlo_crossing

        robust = params.get("robust", True)
        mc = monte_carlo_crossing(
            mean, cov, n_samples=params.get("n_samples", 100_000), seed=params.get("seed", 0),
            robust=robust, parallel_tol=tol,
        )
        # robust: median and MAD-based covariance, stable under the heavy tails of a
        # crossing of noisy lines; plain: sample mean and covariance
        out_mean, out_cov = (mc.robust_location, mc.robust_cov) if robust else (mc.mean, mc.cov)
    std, rho = std_and_rho(out_cov)
    return CrossingEstimate(
        mean=out_mean, cov=out_cov, std=std, rho=rho, valid=crossing.valid,
        s_robot=crossing.s_robot, s_human=crossing.s_human, sin_angle=crossing.sin_angle,
        method=method,
    )


def _estimate_batched(mean, cov, spec: MethodSpec, weights, tol) -> CrossingEstimate:
    """Linearization or sigma points for a batch, structure of arrays (:mod:`.batched`)."""
    mean = np.asarray(mean, dtype=np.float64)
    cov = np.asarray(cov, dtype=np.float64)
    if mean.ndim < 1 or mean.shape[-1] != 6:
        raise ValueError(f"mean must have shape (..., 6); got shape {mean.shape}")
    if cov.ndim < 2 or cov.shape[-2:] != (6, 6):
        raise ValueError(f"cov must have shape (..., 6, 6); got shape {cov.shape}")
    try:
        shape = np.broadcast_shapes(mean.shape[:-1], cov.shape[:-2])
    except ValueError:
        raise ValueError(f"cov batch shape {cov.shape[:-2]} does not broadcast with the "
                         f"mean's batch shape {mean.shape[:-1]}") from None
    n = math.prod(shape)
    m2 = np.broadcast_to(mean, (*shape, 6)).reshape(n, 6)
    c2 = np.broadcast_to(cov, (*shape, 6, 6)).reshape(n, 6, 6)
    if n == 0:  # an empty batch has no problems to validate or group
        if weights is not None:
            weights[0]  # the parameters are still checked (as for n = 1)
        groups = ()
    else:
        m, s, mask, scale = batched.validate(m2, c2)
        groups = batched.group_by_known_inputs(mask)
    out = [np.empty(n) for _ in range(8)] + [np.empty(n, dtype=bool)]
    for active, index in groups:
        if index is None:
            mg, sg, scg = m, s, scale
        else:
            mg = [v[index] for v in m]
            sg = {key: v[index] for key, v in s.items()}
            scg = scale[index]
        chol = batched.cholesky(sg, active, scg)  # also the PSD check
        res = spec.batch(mg, sg, chol, active, tol, weights)
        for dst, src in zip(out, res, strict=True):
            if index is None:
                dst[...] = src
            else:
                dst[index] = src
    xc, yc, pxx, pxy, pyy, s_r, s_h, s_ang, valid = out
    out_mean = np.stack((xc, yc), axis=-1).reshape(*shape, 2)
    out_cov = np.stack((pxx, pxy, pxy, pyy), axis=-1).reshape(*shape, 2, 2)
    std, rho = std_and_rho(out_cov)
    return CrossingEstimate(
        mean=out_mean, cov=out_cov, std=std, rho=rho, valid=valid.reshape(shape),
        s_robot=s_r.reshape(shape), s_human=s_h.reshape(shape),
        sin_angle=s_ang.reshape(shape), method=spec.name,
    )


def estimate_blocks_batch(mean: np.ndarray, cov: np.ndarray, method: str,
                          params: dict) -> tuple | None:
    """The method's batch kernel (:mod:`hrnav_env.core.registry`: linearization or sigma
    points) for a batch whose covariance has the environments' block structure
    (:func:`hrnav_env.core.batched.block_entries`), or None when it does not or the
    method has no batch kernel (then call :func:`estimate_crossing`).

    ``mean (M, 6)`` and ``cov (M, 6, 6)`` come from the environment's own tracker and
    odometry (finite, within the crossing limits), so the general validation is skipped,
    as the single environment's scalar path does. ``params`` are the method's (checked by
    :class:`hrnav_env.envs.config.EstimatorConfig` or :func:`crossing_estimator`). Returns
    the fast path's 9-tuple of arrays ``(x_c, y_c, P_xx, P_xy, P_yy, s_R, s_H, sin_angle,
    valid)``, equal to :func:`estimate_crossing` on the same batch to rounding.
    """
    spec = method_spec(method)
    if spec.batch is None:
        return None
    weights = SigmaWeights(sigma_point_params(params)) if spec.sigma else None
    return _blocks_batch(spec, mean, cov, float(params.get("parallel_tol", PARALLEL_TOL)),
                         weights)


def _blocks_batch(spec: MethodSpec, mean, cov, tol: float, weights) -> tuple | None:
    blocks = batched.block_entries(cov)
    if blocks is None:
        return None
    s, L = blocks
    return spec.batch([mean[:, i] for i in range(6)], s, L, ALL_INPUTS, tol, weights)


class CrossingEstimator:
    """One method with checked parameters, for the environments' per-step estimates.

    Built by :func:`crossing_estimator`. Both calls return the 9-tuple
    ``(x_c, y_c, P_xx, P_xy, P_yy, s_R, s_H, sin_angle, valid)``:

    * ``scalar(m, hv, pv, ph, trig=None)`` -- one problem in plain floats: the six input
      means ``m`` (paper order), robot odometry variances ``hv`` (heading) and ``pv``
      (position, x and y alike) and the pedestrian's 3x3 ``(phi_H, x_H, y_H)`` covariance
      ``ph``, i.e. the input covariance :func:`~hrnav_env.core.fastpath.block_cov`;
      ``trig`` the mean headings' cosines and sines
      (:func:`~hrnav_env.core.fastpath.heading_trig`) when the caller has them. Floats.
    * ``batch(mean, cov)`` -- ``M`` problems, ``mean (M, 6)`` and ``cov (M, 6, 6)``.
      Arrays of shape (M,).
    * ``batch_blocks(m, hv, pv, ph)`` -- ``batch`` of the block covariance
      (:func:`~hrnav_env.core.batched.block_cov`) given by its blocks, as ``scalar`` takes
      it: ``m`` the six input arrays (M,), ``hv`` (M,), ``pv`` a float, ``ph (M, 3, 3)``.
      The same numbers as ``batch`` without building and re-reading the 6x6 matrices.

    Linearization (eq 13-24, 29-33) and sigma points (eq 37-42) use the registry's
    kernels (:mod:`hrnav_env.core.registry`); the fuzzy methods (eq 25-26, 54-57) and
    Monte Carlo have none and call :func:`estimate_crossing`, one problem at a time, so
    that a batch gives each problem's single-call numbers. The inputs come from the
    environment's own tracker and odometry (finite, within the crossing limits), so they
    are not validated again; :func:`estimate_crossing` is the checked entry point.
    """

    __slots__ = ("batch", "method", "params", "scalar", "spec", "tol", "weights")

    def __init__(self, method: str, params: dict):
        self.tol = check_method_params(method, params)
        self.spec = spec = method_spec(method)
        self.method = method
        self.params = dict(params)
        self.weights = weights = None
        if spec.sigma:
            # every size the env's covariance can have (0 to 6 uncertain inputs), up front
            weights = self.weights = SigmaWeights(sigma_point_params(self.params))
            for n in range(7):
                weights[n]
        tol = self.tol
        kernel = spec.scalar_blocks
        if kernel is not None:
            def scalar(m, hv, pv, ph, trig=None):
                return kernel(m, hv, pv, ph, tol, weights, trig)
        else:
            def scalar(m, hv, pv, ph, trig=None):
                return self._scalar_whole(m, hv, pv, ph)
        self.scalar = scalar
        self.batch = self._batch_kernel if spec.batch is not None else self._batch_whole

    def __repr__(self) -> str:
        return f"CrossingEstimator({self.method!r}, {self.params!r})"

    def __reduce__(self):
        # ``scalar`` is a closure, which pickle cannot store: rebuild from the method
        return CrossingEstimator, (self.method, self.params)

    def _scalar_whole(self, m, hv, pv, ph) -> tuple:
        est = estimate_crossing(np.array(m), np.array(fastpath.block_cov(hv, pv, ph)),
                                self.method, **self.params)
        return (float(est.mean[0]), float(est.mean[1]), float(est.cov[0, 0]),
                float(est.cov[0, 1]), float(est.cov[1, 1]), float(est.s_robot),
                float(est.s_human), float(est.sin_angle), bool(est.valid))

    def _batch_kernel(self, mean: np.ndarray, cov: np.ndarray) -> tuple:
        # the environments' block structure: the factor written out directly
        res = _blocks_batch(self.spec, mean, cov, self.tol, self.weights)
        if res is not None:
            return res
        return _tuple_of_arrays([estimate_crossing(mean, cov, self.method, **self.params)])

    def batch_blocks(self, m, hv, pv: float, ph: np.ndarray, split: int | None = None
                     ) -> tuple:
        """``batch`` of :func:`~hrnav_env.core.batched.block_cov` ``(hv, pv, ph)`` with
        the inputs' means ``m`` (six arrays of shape (M,), paper order); class docstring.

        ``split``: the problems are two batches stacked, the first ``split`` rows and the
        rest, and each gets the numbers it would get alone. The block kernel is
        elementwise, and its conditions hold for each part when they hold for the whole,
        so one call serves both; otherwise each part takes its own path, as it would alone.
        """
        if self.spec.batch is not None:
            blocks = batched.block_factor(hv, pv, ph)
            if blocks is not None:
                s, L = blocks
                return self.spec.batch(list(m), s, L, ALL_INPUTS, self.tol, self.weights)
        if split is not None:
            parts = [self.batch_blocks(tuple(a[rows] for a in m),
                                       hv[rows] if np.ndim(hv) else hv, pv, ph[rows])
                     for rows in (slice(None, split), slice(split, None))]
            return tuple(np.concatenate(pair) for pair in zip(*parts, strict=True))
        return self.batch(np.stack(m, axis=-1), batched.block_cov(hv, pv, ph))

    def _batch_whole(self, mean: np.ndarray, cov: np.ndarray) -> tuple:
        return _tuple_of_arrays([estimate_crossing(mean[j], cov[j], self.method, **self.params)
                                 for j in range(len(mean))])


def _tuple_of_arrays(ests: list) -> tuple:
    """The 9-tuple of (M,) arrays from estimates of one problem each, or of one batch."""
    mean = np.array([e.mean for e in ests]).reshape(-1, 2)
    cov = np.array([e.cov for e in ests]).reshape(-1, 2, 2)
    s_r, s_h, s_ang, valid = (np.array([getattr(e, a) for e in ests]).reshape(-1)
                              for a in ("s_robot", "s_human", "sin_angle", "valid"))
    return (mean[:, 0], mean[:, 1], cov[:, 0, 0], cov[:, 0, 1], cov[:, 1, 1], s_r, s_h, s_ang,
            valid.astype(bool))


def crossing_estimator(method: str = "sigma_point", **params) -> CrossingEstimator:
    """The :class:`CrossingEstimator` of ``method`` (one of :data:`METHODS`) with the
    method's ``params`` (names as in :func:`estimate_crossing`).

    Names and values are checked here, once: ``ValueError`` names the method or the
    parameter and what it allows.
    """
    return CrossingEstimator(method, params)


def _estimate_scalar(m_arr, c_arr, spec: MethodSpec, weights, tol) -> CrossingEstimate:
    m = m_arr.tolist()
    if not math.isfinite(sum(m)) and not all(map(math.isfinite, m)):
        raise ValueError("mean must be finite; got NaN or inf entries")
    pos = max(abs(m[2]), abs(m[3]), abs(m[4]), abs(m[5]))
    if pos > MAX_POSITION:
        check_crossing_limits(pos_max=pos)
    C, L, active = fastpath.check_cov_scalar(c_arr.tolist())
    return result_from_scalar(spec.scalar(m, C, L, active, tol, weights), spec.name)


def result_from_scalar(res: tuple, method: str) -> CrossingEstimate:
    """Wrap a fast-path tuple ``(x_c, y_c, Pxx, Pxy, Pyy, s_R, s_H, sin, valid)``."""
    xc, yc, pxx, pxy, pyy, s_r, s_h, s, valid = res
    sx = pxx ** 0.5 if pxx > 0.0 else 0.0
    sy = pyy ** 0.5 if pyy > 0.0 else 0.0
    rho = pxy / (sx * sy) if sx > 0.0 and sy > 0.0 else 0.0
    rho = min(1.0, max(-1.0, rho))
    return CrossingEstimate(
        mean=np.array((xc, yc)), cov=np.array(((pxx, pxy), (pxy, pyy))), std=np.array((sx, sy)),
        rho=np.float64(rho), valid=np.bool_(valid), s_robot=np.float64(s_r),
        s_human=np.float64(s_h), sin_angle=np.float64(s), method=method,
    )

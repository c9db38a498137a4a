"""Sigma-point (unscented) Kalman filter and a walking-agent tracker (paper Section 5, eq 35-48).

The paper embeds its sigma-point transformation in an unscented Kalman filter (Section 5.2-5.4,
after Cao's MATLAB UKF, ref. [25]). With a state ``x (..., n)``, covariance ``P (..., n, n)``,
a process model ``x(k) = f(x(k-1), dt) + w``, ``w ~ N(0, Q)`` (eq 35) and a measurement
``z(k) = h(x(k)) + v``, ``v ~ N(0, R)`` (eq 36), one filter cycle is:

**Predict** (:func:`ukf_predict`, eq 37-42 with ``P`` in place of the input covariance): draw
the ``2n + 1`` Merwe-scaled sigma points of ``N(x, P)`` (eq 37-40), push them through ``f``
(eq 41) and take the weighted moments of the images plus ``Q`` (eq 42).

**Update** (:func:`ukf_update`, eq 43-48): redraw the sigma points of the prior ``N(x^f, P^f)``
(so that ``Q`` is reflected in their spread), push them through ``h`` (eq 43), and form

* the predicted measurement ``z^f`` and innovation covariance ``S = Cov(z^f) + R`` (eq 44),
* the cross-covariance ``C = Cov(x^f, z^f)`` (eq 45),
* the gain ``K = C S^{-1}`` (eq 47), computed by solving ``S K^T = C^T`` (``S`` is symmetric
  positive definite), never by inverting ``S``,
* the posterior mean ``x = x^f + K (z - z^f)`` (eq 46) and covariance
  ``P = P^f - K S K^T`` (eq 48), symmetrised.

This is the same cycle as filterpy's ``UnscentedKalmanFilter`` with ``MerweScaledSigmaPoints``
(a test checks agreement to 1e-8); on a linear-Gaussian model it is exactly the Kalman filter.

**Stable moments.** All weighted sums are accumulated around the centre image
(:func:`hrnav_env.core.sigma_points.moments_around_centre`): with ``d_j = y_j - y_0`` and
``delta = sum_{j>0} W_j d_j``, ``mean = y_0 + delta`` and
``cov = sum_{j>0} W_j d_j d_j^T + (sum_j Wc_j - 2) delta delta^T`` (and the same with two
residual sets for the cross-covariance). This is algebraically eq 42/44/45 but does not form
the huge cancelling terms ``Wc_0 (y_0 - mean)(y_0 - mean)^T`` that ``Wc_0 ~ -1/alpha^2``
produces for small ``alpha``, so the covariances stay accurate even at the paper's
``alpha = 1e-3``. (The *mean* of any sigma-point rule amplifies the round-off of the images by
``n / c = 1 / alpha^2``: about 1e-10 relative per step at ``alpha = 1e-3``, 1e-16 at 1.)

**Default ``alpha = 1`` (with ``beta = 2``, ``kappa = 0``).** The paper's ``alpha = 1e-3`` (fine
for its one-shot transformation) puts the sigma points within ``1e-3`` standard deviations of
the mean; the filter then degenerates to a central-difference linearization (an EKF) that
ignores the curvature of ``cos``/``sin`` over the actual heading spread -- the reason for using
sigma points in the first place -- and the mean amplifies round-off by ``1/alpha^2 = 1e6``.
With ``alpha = 1`` the points sit at ``+-sqrt(n)`` standard deviations (2 sigma for the 4-state
tracker), so the process model is sampled over the range the state occupies, the centre mean
weight is 0 and no weight is large. Either way the predicted covariance is positive
semi-definite by construction: the centred form is ``sum_{j>0} W d_j d_j^T + (beta - alpha^2)
delta delta^T + Q`` with ``W > 0``, and parameters for which ``beta - alpha^2`` could make it
indefinite (``beta < -alpha^2 kappa / n``) are rejected (:mod:`.sigma_points`, "Accepted
parameters"). Pass ``alpha=1e-3`` to reproduce the paper's setting.

**Angles.** Components listed in ``angles`` (state) and ``z_angles`` (measurement) are
headings. Their residuals against the centre image, the innovation ``z - z^f`` and the
posterior mean are wrapped to ``(-pi, pi]`` (:func:`wrap_angle`). The mean of angular sigma
images is the *circular mean taken in the tangent space at the centre image*,
``y_0 + sum_{j>0} W_j wrap(y_j - y_0)`` (one Gauss-Newton step of the intrinsic mean on the
circle): it is continuous across ``+-pi``, equals the ordinary weighted mean whenever no
residual wraps (so the filter coincides with the plain UKF away from ``+-pi``), and unlike
``atan2(sum W sin, sum W cos)`` it stays well defined with the negative centre weight of small
``alpha``. Without this a heading near ``+-pi`` averages ``pi - e`` and ``-pi + e`` to 0.

**Agent tracker.** :class:`AgentTracker` tracks a pedestrian from noisy ``(heading, x, y)``
measurements with the state ``(phi, x, y, v)`` and a constant-speed-along-heading model; the
environment takes :meth:`AgentTracker.heading_position_cov` as the human block of the 6-input
covariance of :mod:`hrnav_env.core.geometry`. A single agent runs on a pure-Python ``math``
fast path (no numpy on 4-vectors), equal to the batched numpy filter to round-off.

Conventions: float64, leading axes are a batch (a single problem has none), bad input raises
``ValueError`` naming the parameter.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from ._checks import (
    MAX_HEADING_STD,
    MAX_POSITION,
    PSD_RTOL,
    as_covariance,
    as_vector,
    check_bool,
    check_positive,
    psd_cholesky,
    show,
)
from .geometry import _wrap_scalar, wrap_angle
from .sigma_points import _points_from_chol, point_weights

#: Default Merwe parameters for *filtering* (see the module docstring for why alpha = 1).
#: ``sum(Wc) - 2 = beta - alpha^2`` is the weight of ``delta delta^T`` in the centred moments.
DEFAULT_FILTER_ALPHA = 1.0
DEFAULT_FILTER_BETA = 2.0
DEFAULT_FILTER_KAPPA = 0.0

_PI = math.pi


def _angle_index(angles, size: int, name: str) -> tuple[int, ...]:
    """Validate a collection of component indices into a vector of length ``size``."""
    try:
        idx = tuple(int(i) for i in angles)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a sequence of integer indices; got {angles!r}") from None
    if any(not (-size <= i < size) for i in idx):
        raise ValueError(f"{name} must hold indices in [-{size}, {size}); got {angles!r}")
    idx = tuple(sorted({i % size for i in idx}))
    return idx


def _wrap_columns(arr: np.ndarray, idx: tuple[int, ...]) -> np.ndarray:
    """Copy of ``arr`` with components ``idx`` of the last axis wrapped to (-pi, pi]."""
    if not idx:
        return arr
    arr = np.array(arr, dtype=np.float64, copy=True)
    cols = list(idx)
    arr[..., cols] = wrap_angle(arr[..., cols])
    return arr


# ----------------------------------------------------------------------------- core UKF


class UkfUpdate(NamedTuple):
    """Result of :func:`ukf_update` (eq 43-48).

    Attributes
    ----------
    mean : ndarray (..., n)
        Posterior mean (eq 46); angle components wrapped to ``(-pi, pi]``.
    cov : ndarray (..., n, n)
        Posterior covariance ``P^f - K S K^T`` (eq 48), symmetrised.
    innovation : ndarray (..., m)
        ``z - z^f`` (angle components wrapped).
    innovation_cov : ndarray (..., m, m)
        ``S = Cov(z^f) + R`` (eq 44).
    gain : ndarray (..., n, m)
        Kalman gain ``K`` (eq 47).
    """

    mean: np.ndarray
    cov: np.ndarray
    innovation: np.ndarray
    innovation_cov: np.ndarray
    gain: np.ndarray


def _filter_weights(alpha, beta, kappa, n):
    """``(c, W, k)``: spread, weight of the non-centre points and ``sum(Wc) - 2`` (eq 38-40).

    The parameters are checked by :func:`~hrnav_env.core.sigma_points.point_weights` (real
    numbers, spread ``alpha^2 (n + kappa)`` in ``[1e-8, 1e4]``, ``beta`` in
    ``[-alpha^2 kappa / n, 1e3]``: the ranges of the transformation).
    """
    c, w, wc_sum = point_weights(n, "merwe", alpha, beta, kappa)
    return c, w, wc_sum - 2.0


def _centred(images: np.ndarray, w: float, idx: tuple[int, ...]):
    """Residuals ``d_j = y_j - y_0`` (j > 0, angles wrapped) and ``delta = W sum d_j``."""
    y0 = images[..., 0, :]
    d = images[..., 1:, :] - y0[..., None, :]
    if idx:
        cols = list(idx)
        d[..., cols] = wrap_angle(d[..., cols])
    delta = w * d.sum(axis=-2)
    return y0, d, delta


def _moments(d1, delta1, d2, delta2, w: float, k: float) -> np.ndarray:
    """``sum_{j>0} W d1_j d2_j^T + k delta1 delta2^T`` with ``k = sum(Wc) - 2``."""
    out = w * np.einsum("...ja,...jb->...ab", d1, d2)
    out += k * delta1[..., :, None] * delta2[..., None, :]
    return out


def _sym(a: np.ndarray) -> np.ndarray:
    return 0.5 * (a + np.swapaxes(a, -1, -2))


def _call_model(fn, points, args, name, m_expected=None):
    out = np.asarray(fn(points, *args), dtype=np.float64)
    if out.ndim < 2 or out.shape[:-1] != points.shape[:-1] or (
        m_expected is not None and out.shape[-1] != m_expected
    ):
        want = f"(..., {points.shape[-2]}, {m_expected if m_expected is not None else 'm'})"
        raise ValueError(
            f"{name} must map sigma points of shape {points.shape} to shape {want}; "
            f"got {out.shape}"
        )
    if not np.all(np.isfinite(out)):
        raise ValueError(f"{name} returned NaN or inf for finite sigma points")
    return out


def ukf_predict(mean, cov, fx: Callable, Q, dt: float = 1.0, *, angles: Sequence[int] = (),
                alpha: float = DEFAULT_FILTER_ALPHA, beta: float = DEFAULT_FILTER_BETA,
                kappa: float = DEFAULT_FILTER_KAPPA):
    """Prior ``(x^f, P^f)`` of one sigma-point prediction step (eq 37-42 with ``P``, plus ``Q``).

    Parameters
    ----------
    mean : array_like (..., n)
        Current state mean.
    cov : array_like (..., n, n)
        Current state covariance, symmetric PSD.
    fx : callable
        Process model ``fx(points, dt) -> images`` mapping sigma points (..., 2n+1, n) to
        (..., 2n+1, n); must accept any leading batch shape (eq 41).
    Q : array_like (n, n) or (..., n, n)
        Additive process-noise covariance for this step, symmetric PSD.
    dt : float
        Time step passed to ``fx`` (finite, >= 0).
    angles : sequence of int
        State components that are angles (residuals and the mean wrapped, see module doc).
    alpha, beta, kappa : float
        Merwe sigma-point parameters (eq 38-40).

    Returns
    -------
    (mean, cov) : ndarray (..., n), ndarray (..., n, n)
        ``x^f = y_0 + delta`` and ``P^f = sum_{j>0} W d d^T + (sum Wc - 2) delta delta^T + Q``
        (eq 42 in centred form), symmetrised.
    """
    mean = as_vector(mean, "mean")
    n = mean.shape[-1]
    cov, chol = as_covariance(cov, "cov", n, mean.shape[:-1])
    Q, _ = as_covariance(Q, "Q", n, mean.shape[:-1])
    dt = _check_dt(dt, allow_zero=True)
    idx = _angle_index(angles, n, "angles")
    c, w, k = _filter_weights(alpha, beta, kappa, n)
    return _predict_core(mean, chol, fx, Q, dt, idx, c, w, k)


def _predict_core(mean, chol, fx, Q, dt, idx, c, w, k):
    """:func:`ukf_predict` on validated arrays."""
    points = _points_from_chol(mean, chol, c)
    images = _call_model(fx, points, (dt,), "fx", mean.shape[-1])
    y0, d, delta = _centred(images, w, idx)
    x_f = _wrap_columns(y0 + delta, idx)
    p_f = _moments(d, delta, d, delta, w, k) + Q
    return x_f, _sym(p_f)


def ukf_update(mean, cov, z, hx: Callable, R, *, angles: Sequence[int] = (),
               z_angles: Sequence[int] = (), alpha: float = DEFAULT_FILTER_ALPHA,
               beta: float = DEFAULT_FILTER_BETA,
               kappa: float = DEFAULT_FILTER_KAPPA) -> UkfUpdate:
    """Posterior of one sigma-point measurement update (eq 43-48).

    Parameters
    ----------
    mean, cov : array_like (..., n), (..., n, n)
        Prior (e.g. from :func:`ukf_predict`).
    z : array_like (..., m)
        Measurement.
    hx : callable
        Measurement model ``hx(points) -> images`` mapping (..., 2n+1, n) to (..., 2n+1, m)
        (eq 43); must accept any leading batch shape.
    R : array_like (m, m) or (..., m, m)
        Measurement-noise covariance; ``S = Cov(z^f) + R`` must be positive definite.
    angles, z_angles : sequence of int
        State and measurement components that are angles.
    alpha, beta, kappa : float
        Merwe sigma-point parameters.

    Returns
    -------
    UkfUpdate
        Posterior mean and covariance, innovation, innovation covariance and gain.
    """
    mean = as_vector(mean, "mean")
    n = mean.shape[-1]
    cov, chol = as_covariance(cov, "cov", n, mean.shape[:-1])
    z = as_vector(z, "z")
    idx = _angle_index(angles, n, "angles")
    c, w, k = _filter_weights(alpha, beta, kappa, n)
    return _update_core(mean, cov, chol, z, hx, R, idx, z_angles, c, w, k)


def _update_core(mean, cov, chol, z, hx, R, idx, z_angles, c, w, k,
                 checked: bool = False) -> UkfUpdate:
    """:func:`ukf_update` on a validated state; ``z`` finite; ``R``, ``z_angles`` raw unless
    ``checked`` (then ``R`` is a validated (m, m) covariance and ``z_angles`` an index tuple)."""
    points = _points_from_chol(mean, chol, c)
    images = _call_model(hx, points, (), "hx")
    m = images.shape[-1]
    if z.shape[-1] != m:
        raise ValueError(f"z must have shape (..., {m}) like the output of hx; got {z.shape}")
    if checked:
        zidx = z_angles
    else:
        R, _ = as_covariance(R, "R", m)
        zidx = _angle_index(z_angles, m, "z_angles")
    try:
        np.broadcast_shapes(z.shape[:-1], images.shape[:-2], R.shape[:-2])
    except ValueError:
        raise ValueError(
            f"z batch shape {z.shape[:-1]} does not broadcast with the state batch shape "
            f"{images.shape[:-2]}"
        ) from None
    _, dx, deltax = _centred(points, w, ())  # exact offsets: never wrapped
    z0, dz, deltaz = _centred(images, w, zidx)
    z_f = _wrap_columns(z0 + deltaz, zidx)
    s = _sym(_moments(dz, deltaz, dz, deltaz, w, k) + R)
    pxz = _moments(dx, deltax, dz, deltaz, w, k)
    innov = _wrap_columns(z - z_f, zidx)
    try:
        np.linalg.cholesky(s)
    except np.linalg.LinAlgError:
        raise ValueError(
            "R must make the innovation covariance S = Cov(z) + R positive definite"
        ) from None
    # K = Pxz S^-1  <=>  S K^T = Pxz^T (S symmetric positive definite)
    gain = np.swapaxes(np.linalg.solve(s, np.swapaxes(pxz, -1, -2)), -1, -2)
    x_post = mean + np.einsum("...ij,...j->...i", gain, innov)
    x_post = _wrap_columns(x_post, idx)
    p_post = cov - gain @ s @ np.swapaxes(gain, -1, -2)
    return UkfUpdate(x_post, _sym(p_post), innov, s, gain)


def _cholesky(cov: np.ndarray, name: str) -> np.ndarray:
    """Lower Cholesky factor; semi-definite fallback (zero pivots) via ``psd_cholesky``."""
    try:
        return np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        chol, ok = psd_cholesky(cov)
        if not np.all(ok):
            raise ValueError(f"{name} must be positive semi-definite") from None
        return chol


def _check_dt(dt, allow_zero: bool = False) -> float:
    return check_positive(dt, "dt", allow_zero=allow_zero)


def _check_std(value, name: str, limit: float, unit: str, allow_zero: bool = False) -> float:
    """A noise standard deviation in ``(0, limit]`` (``[0, limit]`` with ``allow_zero``).

    The limits are the crossing inputs' (:data:`~._checks.MAX_HEADING_STD` for headings,
    :data:`~._checks.MAX_POSITION` for positions and speeds): the tracker's covariance
    feeds the crossing estimate, and larger values only overflowed when squared.
    """
    v = check_positive(value, name, allow_zero=allow_zero)
    if v > limit:
        raise ValueError(f"{name} must be <= {limit:g} {unit}; got {show(value)}")
    return v


class SigmaPointKalmanFilter:
    """A (batched) unscented Kalman filter holding its state (eq 37-48).

    ``mean (..., n)`` and ``cov (..., n, n)`` are the current estimate; :meth:`predict` and
    :meth:`update` call :func:`ukf_predict` / :func:`ukf_update` with the filter's angle
    components and Merwe parameters. After an update, :attr:`last_update` holds the
    :class:`UkfUpdate` (innovation, ``S``, gain).
    """

    def __init__(self, mean, cov, *, angles: Sequence[int] = (),
                 alpha: float = DEFAULT_FILTER_ALPHA, beta: float = DEFAULT_FILTER_BETA,
                 kappa: float = DEFAULT_FILTER_KAPPA):
        mean = as_vector(mean, "mean")
        n = mean.shape[-1]
        cov, _ = as_covariance(cov, "cov", n, mean.shape[:-1])
        self.angles = _angle_index(angles, n, "angles")
        self._c, self._w, self._k = _filter_weights(alpha, beta, kappa, n)
        self.alpha, self.beta, self.kappa = float(alpha), float(beta), float(kappa)
        shape = np.broadcast_shapes(mean.shape[:-1], cov.shape[:-2])
        self._mean = _wrap_columns(np.broadcast_to(mean, (*shape, n)).copy(), self.angles)
        self._cov = np.broadcast_to(cov, (*shape, n, n)).copy()
        self.last_update: UkfUpdate | None = None

    @property
    def dim_x(self) -> int:
        return self._mean.shape[-1]

    @property
    def mean(self) -> np.ndarray:
        """State mean (..., n) (a copy)."""
        return self._mean.copy()

    @property
    def cov(self) -> np.ndarray:
        """State covariance (..., n, n) (a copy)."""
        return self._cov.copy()

    def predict(self, fx: Callable, Q, dt: float = 1.0) -> None:
        """Replace the estimate by the prior of :func:`ukf_predict` (eq 37-42)."""
        Q, _ = as_covariance(Q, "Q", self.dim_x, self._mean.shape[:-1])
        self._predict(fx, Q, _check_dt(dt, allow_zero=True))

    def _predict(self, fx, Q, dt) -> None:
        chol = _cholesky(self._cov, "cov")
        self._mean, self._cov = _predict_core(self._mean, chol, fx, Q, dt, self.angles,
                                              self._c, self._w, self._k)

    def update(self, z, hx: Callable, R, *, z_angles: Sequence[int] = ()) -> UkfUpdate:
        """Replace the estimate by the posterior of :func:`ukf_update` (eq 43-48)."""
        return self._update(as_vector(z, "z"), hx, R, z_angles)

    def _update(self, z, hx, R, z_angles, checked: bool = False) -> UkfUpdate:
        chol = _cholesky(self._cov, "cov")
        res = _update_core(self._mean, self._cov, chol, z, hx, R, self.angles, z_angles,
                           self._c, self._w, self._k, checked)
        self._mean, self._cov = res.mean, res.cov
        self.last_update = res
        return res


# ----------------------------------------------------------------------------- agent model


def agent_fx(points, dt: float) -> np.ndarray:
    """Constant-speed-along-heading process model on states ``(phi, x, y, v)`` (..., 4).

    ``phi' = phi``, ``x' = x + v cos(phi) dt``, ``y' = y + v sin(phi) dt``, ``v' = v``.
    """
    points = np.asarray(points, dtype=np.float64)
    out = points.copy()
    phi, v = points[..., 0], points[..., 3]
    out[..., 1] += v * np.cos(phi) * dt
    out[..., 2] += v * np.sin(phi) * dt
    return out


def agent_hx(points) -> np.ndarray:
    """Measurement model of the tracker: ``(phi, x, y)`` of states ``(phi, x, y, v)``."""
    return np.asarray(points, dtype=np.float64)[..., :3].copy()


def agent_process_noise(dt: float, heading_walk_std: float, speed_walk_std: float,
                        position_walk_std: float) -> np.ndarray:
    """Process-noise covariance ``Q(dt)`` (4, 4) of the tracker state ``(phi, x, y, v)``.

    Independent random walks over the step: ``diag(s_phi^2, s_p^2, s_p^2, s_v^2) * dt`` with
    ``s_phi`` in rad/sqrt(s), ``s_p`` in m/sqrt(s), ``s_v`` in (m/s)/sqrt(s).
    """
    dt = _check_dt(dt)
    q = [_check_std(heading_walk_std, "heading_walk_std", MAX_HEADING_STD, "rad/sqrt(s)",
                    allow_zero=True),
         _check_std(position_walk_std, "position_walk_std", MAX_POSITION, "m/sqrt(s)",
                    allow_zero=True),
         _check_std(position_walk_std, "position_walk_std", MAX_POSITION, "m/sqrt(s)",
                    allow_zero=True),
         _check_std(speed_walk_std, "speed_walk_std", MAX_POSITION, "(m/s)/sqrt(s)",
                    allow_zero=True)]
    return np.diag([s * s * dt for s in q])


class AgentTracker:
    """Unscented Kalman tracker of a walking agent from noisy ``(heading, x, y)`` measurements.

    State ``(phi, x, y, v)``: heading (rad, kept in ``(-pi, pi]``), position (m) and speed
    along the heading (m/s). Process model :func:`agent_fx` (constant speed along a constant
    heading over a step) with additive noise :func:`agent_process_noise` (independent random
    walks of heading, position and speed, variances proportional to ``dt``); measurement
    ``z = (phi, x, y) + N(0, diag(heading_std_meas^2, position_std_meas^2,
    position_std_meas^2))``, heading residuals wrapped.

    Each :meth:`step` is one UKF predict (eq 37-42) and update (eq 43-48) with the Merwe
    parameters ``alpha, beta, kappa`` (default 1, 2, 0; see the module docstring).

    **Batching.** :meth:`initialize` with ``z0`` of shape (3,) tracks one agent; shape (..., 3)
    tracks a batch of independent agents (sharing the noise parameters and ``dt``) with the
    numpy filter.

    **Fast path.** A single agent with ``fast=True`` (the default) runs in pure Python floats:
    a 4x4 Cholesky, the 9 sigma points (only the two points displaced along the first Cholesky
    column move the heading, so 3 cosines/sines serve all 9 images and the 6 others come in
    exact +- pairs), and the update in closed form. Because the measurement is linear
    (``h(x) = H x`` with ``H = [I_3 0]``) and the update redraws the sigma points symmetrically
    from the prior, eq 43-45 reduce *exactly* to ``z^f = H x^f``, ``S = H P^f H^T + R``,
    ``Cov(x, z) = P^f H^T``; the fast path uses these forms. It equals the numpy filter to
    about 1e-15 (tested to 1e-9). A 1-D batch (``z0`` of shape (M, 3)) with ``fast=True``
    runs the same closed forms on arrays (one array per state and covariance entry), so
    its rows equal single-agent trackers to rounding; other batch shapes and
    ``fast=False`` use the generic numpy filter, the reference both are tested against.
    Both fast forms assume the heading spread ``sqrt(n) * std(phi)`` stays below ``pi`` (a
    heading std below ~1.5 rad); beyond that the numpy path wraps sigma residuals
    differently.

    Parameters
    ----------
    heading_std_meas : float
        Std of the heading measurement noise (rad), in (0, 1e3].
    position_std_meas : float
        Std of each position-coordinate measurement noise (m), in (0, 1e6].
    heading_walk_std : float
        Heading random walk (rad / sqrt(s)), in [0, 1e3].
    speed_walk_std : float
        Speed random walk ((m/s) / sqrt(s)), in [0, 1e6].
    position_walk_std : float
        Position random walk (m / sqrt(s)), in [0, 1e6]; absorbs unmodelled lateral motion.
    speed_std0 : float
        Prior std of the (unmeasured) initial speed (m/s), in (0, 1e6], used by :meth:`initialize`
        when no ``P0`` is given.
    alpha, beta, kappa : float
        Merwe sigma-point parameters (accepted ranges as in :mod:`.sigma_points`).
    fast : bool
        Use the pure-Python fast path for a single agent.
    """

    dim_x = 4
    dim_z = 3
    #: State component names.
    STATE_NAMES = ("phi", "x", "y", "v")

    def __init__(self, heading_std_meas: float = 0.05, position_std_meas: float = 0.05, *,
                 heading_walk_std: float = 0.3, speed_walk_std: float = 0.3,
                 position_walk_std: float = 0.05, speed_std0: float = 0.5,
                 alpha: float = DEFAULT_FILTER_ALPHA, beta: float = DEFAULT_FILTER_BETA,
                 kappa: float = DEFAULT_FILTER_KAPPA, fast: bool = True):
        self.heading_std_meas = _check_std(heading_std_meas, "heading_std_meas",
                                           MAX_HEADING_STD, "rad")
        self.position_std_meas = _check_std(position_std_meas, "position_std_meas",
                                            MAX_POSITION, "m")
        self.heading_walk_std = _check_std(heading_walk_std, "heading_walk_std",
                                           MAX_HEADING_STD, "rad/sqrt(s)", allow_zero=True)
        self.speed_walk_std = _check_std(speed_walk_std, "speed_walk_std", MAX_POSITION,
                                         "(m/s)/sqrt(s)", allow_zero=True)
        self.position_walk_std = _check_std(position_walk_std, "position_walk_std",
                                            MAX_POSITION, "m/sqrt(s)", allow_zero=True)
        self.speed_std0 = _check_std(speed_std0, "speed_std0", MAX_POSITION, "m/s")
        self._c, self._w, self._k = _filter_weights(alpha, beta, kappa, 4)
        self.alpha, self.beta, self.kappa = float(alpha), float(beta), float(kappa)
        self.fast = check_bool(fast, "fast")
        self._sqrt_c = math.sqrt(self._c)
        self._r = (self.heading_std_meas**2, self.position_std_meas**2,
                   self.position_std_meas**2)
        self._R = np.diag(self._r)
        self._q_rate = (self.heading_walk_std**2, self.position_walk_std**2,
                        self.position_walk_std**2, self.speed_walk_std**2)
        self._scalar = False
        self._batch_fast = False  # a 1-D batch on the closed forms (_predict_batch)
        self._x: list[float] | None = None  # fast path state
        self._P: list[list[float]] | None = None
        self._filter: SigmaPointKalmanFilter | None = None  # numpy path
        self._default_p0: tuple | None = None  # (key, checked P0) of _start_state

    # -- set-up ---------------------------------------------------------------------------

    def initialize(self, z0, v0=0.0, P0=None) -> None:
        """Start tracking at the measurement ``z0 = (phi, x, y)`` (3,) or (..., 3).

        The initial state is ``(phi, x, y, v0)``; the initial covariance ``P0`` (4, 4) or
        (..., 4, 4) defaults to ``diag(heading_std_meas^2, position_std_meas^2,
        position_std_meas^2, speed_std0^2)`` (the measurement's own uncertainty and an
        uninformed speed).
        """
        mean, P0, shape = self._start_state(z0, v0, P0)
        self._scalar = shape == () and self.fast
        self._batch_fast = len(shape) == 1 and self.fast
        if self._scalar:
            self._x = mean.tolist()
            self._P = P0.tolist()
            self._filter = None
        else:
            self._filter = SigmaPointKalmanFilter(mean, P0, angles=(0,), alpha=self.alpha,
                                                  beta=self.beta, kappa=self.kappa)
            self._x = self._P = None

    reset = initialize

    def _start_state(self, z0, v0, P0):
        """:meth:`initialize`'s checked start: ``(mean (..., 4), P0 (..., 4, 4), batch
        shape)``, fresh arrays. The default ``P0`` is checked once per value of the noise
        parameters and kept (its check, a semi-definite Cholesky, cost about half of a
        one-row :meth:`reinitialize`)."""
        z0 = as_vector(z0, "z0", 3)
        v0 = np.asarray(v0, dtype=np.float64)
        if not np.all(np.isfinite(v0)):
            raise ValueError("v0 must be finite")
        try:
            shape = np.broadcast_shapes(z0.shape[:-1], v0.shape)
        except ValueError:
            raise ValueError(
                f"v0 shape {v0.shape} does not broadcast with the batch shape {z0.shape[:-1]}"
            ) from None
        mean = np.empty((*shape, 4))
        mean[..., :3] = z0
        mean[..., 3] = v0
        mean[..., 0] = wrap_angle(mean[..., 0])
        if P0 is None:
            # keyed on the parameters it is made of (speed_std0 is a public attribute)
            key = (*self._r, self.speed_std0)
            if self._default_p0 is None or self._default_p0[0] != key:
                self._default_p0 = (key, as_covariance(
                    np.diag([*self._r, self.speed_std0**2]), "P0", 4)[0])
            P0 = self._default_p0[1]
        else:
            P0, _ = as_covariance(P0, "P0", 4, shape)
        shape = np.broadcast_shapes(shape, P0.shape[:-2])
        mean = np.broadcast_to(mean, (*shape, 4)).copy()
        P0 = np.broadcast_to(P0, (*shape, 4, 4)).copy()
        return mean, P0, shape

    def reinitialize(self, rows, z0, v0=0.0, P0=None) -> None:
        """Restart the agents ``rows`` of a batch of M, leaving the others untouched.

        For a tracker initialised with ``z0`` of shape (M, 3) (the numpy path). ``rows``
        are distinct integer indices in [0, M - 1]; ``z0`` (3,) or (len(rows), 3), ``v0``
        scalar or (len(rows),) and ``P0`` None, (4, 4) or (len(rows), 4, 4) are read as in
        :meth:`initialize`, and the listed rows get exactly the state :meth:`initialize`
        would give them; the other rows' means and covariances keep every bit.
        """
        self._require()
        shape = self.batch_shape
        if len(shape) != 1:
            raise ValueError(f"reinitialize needs a tracker of a 1-D batch (initialize with "
                             f"z0 of shape (M, 3)); this one has batch shape {shape}")
        m = shape[0]
        try:
            idx = np.asarray(rows)
        except (TypeError, ValueError):
            idx = None
        if (idx is None or idx.ndim != 1 or (idx.size and idx.dtype.kind not in "iu")
                or (idx.size and (idx.min() < 0 or idx.max() >= m))
                or len(np.unique(idx)) != idx.size):
            raise ValueError(f"rows must be a sequence of distinct integers in [0, {m - 1}]; "
                             f"got {show(rows)}")
        k = idx.size
        z0 = as_vector(z0, "z0", 3)
        if z0.shape not in ((3,), (k, 3)):
            raise ValueError(f"z0 must have shape (3,) or ({k}, 3) (one row per entry of "
                             f"rows); got shape {z0.shape}")
        if np.ndim(v0) not in (0, 1) or np.shape(v0) not in ((), (k,)):
            raise ValueError(f"v0 must be a scalar or have shape ({k},); got shape "
                             f"{np.shape(v0)}")
        if P0 is not None and np.shape(P0) not in ((4, 4), (k, 4, 4)):
            raise ValueError(f"P0 must be None or have shape (4, 4) or ({k}, 4, 4); got "
                             f"shape {np.shape(P0)}")
        if k == 0:
            return
        # the rows' start state is initialize's (_start_state), stored as the filter
        # stores it: SigmaPointKalmanFilter wraps the heading column once more, and its
        # symmetrisation 0.5 (P + P^T) returns the already symmetric P0 bit for bit
        mean, P0, _ = self._start_state(np.broadcast_to(z0, (k, 3)), v0, P0)
        f = self._filter
        idx = idx.astype(np.int64)
        f._mean[idx] = _wrap_columns(mean, f.angles)
        f._cov[idx] = P0

    def _require(self):
        if self._x is None and self._filter is None:
            raise ValueError("AgentTracker is not initialised: call initialize(z0) first")

    # -- filtering ------------------------------------------------------------------------

    def process_noise(self, dt: float) -> np.ndarray:
        """``Q(dt)`` (4, 4) of this tracker (see :func:`agent_process_noise`)."""
        return np.diag(self._q_rate) * _check_dt(dt)

    def predict(self, dt: float) -> None:
        """Propagate the estimate by ``dt`` seconds (eq 37-42), ``dt > 0``."""
        self._require()
        dt = _check_dt(dt)
        if self._scalar:
            self._predict_fast(dt)
        elif self._batch_fast:
            f = self._filter
            f._mean, f._cov = _predict_batch(f._mean, f._cov, self._q_rate, self._sqrt_c,
                                             self._w, self._k, dt)
        else:
            self._filter._predict(agent_fx, self.process_noise(dt), dt)

    def update(self, z) -> None:
        """Assimilate the measurement ``z = (phi, x, y)`` ((3,), or (..., 3) for a batch)."""
        self._require()
        if self._scalar:
            self._update_fast(z)
        else:
            z = as_vector(z, "z", 3)
            if z.shape[:-1] != self._filter._mean.shape[:-1]:
                raise ValueError(
                    f"z must have shape {(*self._filter._mean.shape[:-1], 3)}; got {z.shape}"
                )
            f = self._filter
            if self._batch_fast:  # z is finite (as_vector)
                f.last_update = _update_batch(f._mean, f._cov, z, self._r)
                f._mean, f._cov = f.last_update.mean, f.last_update.cov
            else:
                f._update(z, agent_hx, self._R, (0,), checked=True)

    def step(self, z, dt: float) -> None:
        """One filter cycle: :meth:`predict` by ``dt``, then :meth:`update` with ``z``.

        ``z=None`` (no measurement this step) only predicts.
        """
        if self._scalar:
            # the single agent's per-step cycle (the environments' hot path): the same
            # checks as predict and update, each made once (a positive finite float, what
            # the envs pass, needs no conversion)
            if not (type(dt) is float and 0.0 < dt < math.inf):
                dt = _check_dt(dt)
            self._predict_fast(dt)
            if z is not None:
                self._update_fast(z)
            return
        self.predict(dt)
        if z is not None:
            self.update(z)

    # -- results --------------------------------------------------------------------------

    @property
    def batch_shape(self) -> tuple[int, ...]:
        self._require()
        return () if self._scalar else self._filter._mean.shape[:-1]

    @property
    def mean(self) -> np.ndarray:
        """State mean ``(phi, x, y, v)``, shape (..., 4)."""
        self._require()
        return np.array(self._x) if self._scalar else self._filter.mean

    @property
    def cov(self) -> np.ndarray:
        """State covariance, shape (..., 4, 4)."""
        self._require()
        return np.array(self._P) if self._scalar else self._filter.cov

    def heading_position_cov(self):
        """Mean (..., 3) and covariance (..., 3, 3) of ``(phi, x, y)``.

        This is the marginal of the state estimate over heading and position: the human
        block ``(phi_H, x_H, y_H)`` of the 6-input covariance (order ``phi_R, phi_H, x_R,
        y_R, x_H, y_H``) of :mod:`hrnav_env.core.geometry`.
        """
        self._require()
        if self._scalar:
            x, P = self._x, self._P
            return (np.array(x[:3]),
                    np.array([P[0][:3], P[1][:3], P[2][:3]]))
        m = self._filter._mean
        P = self._filter._cov
        return m[..., :3].copy(), P[..., :3, :3].copy()

    def heading_position_cov_tuple(self):
        """Fast-path variant of :meth:`heading_position_cov` returning plain floats.

        ``((phi, x, y), ((p00, p01, p02), (p10, p11, p12), (p20, p21, p22)))``; single agent
        only (raises ``ValueError`` for a batch).
        """
        self._require()
        if not self._scalar:
            if self.batch_shape != ():
                raise ValueError("heading_position_cov_tuple needs a single agent (no batch)")
            m, P = self.heading_position_cov()
            return tuple(m.tolist()), tuple(tuple(r) for r in P.tolist())
        x, P = self._x, self._P
        return ((x[0], x[1], x[2]),
                (tuple(P[0][:3]), tuple(P[1][:3]), tuple(P[2][:3])))

    def state_tuple(self) -> tuple[float, float, float, float]:
        """The state mean ``(phi, x, y, v)`` as plain floats; single agent only."""
        self._require()
        if self._scalar:
            return tuple(self._x)
        if self.batch_shape != ():
            raise ValueError("state_tuple needs a single agent (no batch)")
        return tuple(self._filter._mean.tolist())

    def speed_and_variance(self):
        """The speed estimate (m/s) and its variance ((m/s)^2): floats for a single agent,
        arrays of the batch shape (copies) for a batch."""
        self._require()
        if self._scalar:
            return self._x[3], self._P[3][3]
        f = self._filter
        if self.batch_shape == ():
            return float(f._mean[3]), float(f._cov[3, 3])
        # only the speed entries: the mean and cov properties would copy the whole state
        return f._mean[..., 3].copy(), f._cov[..., 3, 3].copy()

    # -- scalar fast path -------------------------------------------------------------------

    def _predict_fast(self, dt: float) -> None:
        phi, x, y, v = self._x
        P = self._P
        # semi-definite Cholesky of the 4x4 P, as _checks.psd_cholesky (zero pivots allowed)
        p0, p1, p2, p3 = P
        tol = PSD_RTOL * max(p0[0], p1[1], p2[2], p3[3])
        a = p0[0]
        l00 = math.sqrt(a) if a > tol else 0.0
        i0 = 1.0 / l00 if l00 > 0.0 else 0.0
        l10 = p1[0] * i0
        l20 = p2[0] * i0
        l30 = p3[0] * i0
        a = p1[1] - l10 * l10
        l11 = math.sqrt(a) if a > tol else 0.0
        i1 = 1.0 / l11 if l11 > 0.0 else 0.0
        l21 = (p2[1] - l20 * l10) * i1
        l31 = (p3[1] - l30 * l10) * i1
        a = p2[2] - l20 * l20 - l21 * l21
        l22 = math.sqrt(a) if a > tol else 0.0
        i2 = 1.0 / l22 if l22 > 0.0 else 0.0
        l32 = (p3[2] - l30 * l20 - l31 * l21) * i2
        a = p3[3] - l30 * l30 - l31 * l31 - l32 * l32
        l33 = math.sqrt(a) if a > tol else 0.0
        sc = self._sqrt_c
        c0 = math.cos(phi)
        s0 = math.sin(phi)
        vdt = v * dt
        # offsets of column 0 (moves the heading): +-sc*(l00, l10, l20, l30)
        a0, a1, a2, a3 = sc * l00, sc * l10, sc * l20, sc * l30
        cp, sp = math.cos(phi + a0), math.sin(phi + a0)
        cm, sm = math.cos(phi - a0), math.sin(phi - a0)
        # residuals of the images against the centre image (x + v c0 dt, y + v s0 dt)
        e0 = _wrap_scalar(a0) if a0 > _PI else a0
        dxp = a1 + ((v + a3) * cp - v * c0) * dt
        dyp = a2 + ((v + a3) * sp - v * s0) * dt
        dxm = -a1 + ((v - a3) * cm - v * c0) * dt
        dym = -a2 + ((v - a3) * sm - v * s0) * dt
        # columns 1..3 keep the heading: images are linear in the offset, d_minus = -d_plus
        b1, b2, b3 = sc * l11, sc * l21, sc * l31
        g2, g3 = sc * l22, sc * l32
        h3 = sc * l33
        c0dt, s0dt = c0 * dt, s0 * dt
        # column 1: (0, b1, b2, b3); column 2: (0, 0, g2, g3); column 3: (0, 0, 0, h3)
        u1x = b1 + b3 * c0dt
        u1y = b2 + b3 * s0dt
        u2x = g3 * c0dt
        u2y = g2 + g3 * s0dt
        u3x = h3 * c0dt
        u3y = h3 * s0dt
        w = self._w
        k = self._k
        # delta: only the column-0 pair fails to cancel (heading and speed offsets cancel)
        dx = w * (dxp + dxm)
        dy = w * (dyp + dym)
        w2 = 2.0 * w
        # sum_{j>0} W d d^T: column-0 pair explicitly, symmetric pairs doubled
        q = self._q_rate
        P00 = w2 * e0 * e0 + q[0] * dt
        P01 = w * e0 * (dxp - dxm)
        P02 = w * e0 * (dyp - dym)
        P03 = w2 * e0 * a3
        P11 = (w * (dxp * dxp + dxm * dxm) + w2 * (u1x * u1x + u2x * u2x + u3x * u3x)
               + k * dx * dx + q[1] * dt)
        P12 = (w * (dxp * dyp + dxm * dym) + w2 * (u1x * u1y + u2x * u2y + u3x * u3y)
               + k * dx * dy)
        P13 = w * a3 * (dxp - dxm) + w2 * (u1x * b3 + u2x * g3 + u3x * h3)
        P22 = (w * (dyp * dyp + dym * dym) + w2 * (u1y * u1y + u2y * u2y + u3y * u3y)
               + k * dy * dy + q[2] * dt)
        P23 = w * a3 * (dyp - dym) + w2 * (u1y * b3 + u2y * g3 + u3y * h3)
        P33 = w2 * (a3 * a3 + b3 * b3 + g3 * g3 + h3 * h3) + q[3] * dt
        if not math.isfinite(P00 + P11 + P22 + P33 + P12 + dx + dy + tol):
            raise ValueError(f"the prediction over dt = {dt!r} overflowed (non-finite state)")
        self._x = [_wrap_scalar(phi), x + vdt * c0 + dx, y + vdt * s0 + dy, v]
        self._P = [[P00, P01, P02, P03], [P01, P11, P12, P13],
                   [P02, P12, P22, P23], [P03, P13, P23, P33]]

    def _update_fast(self, z) -> None:
        if (type(z) is tuple and len(z) == 3 and type(z[0]) is float and type(z[1]) is float
                and type(z[2]) is float):
            z0, z1, z2 = z  # the env's sensor hands plain floats
        elif type(z) is np.ndarray and z.shape == (3,) and z.dtype == np.float64:
            z0, z1, z2 = z.tolist()
        else:
            try:
                arr = np.asarray(z, dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"z must be 3 numbers (phi, x, y); got {z!r}") from None
            if arr.shape != (3,):
                raise ValueError(f"z must have shape (3,) (phi, x, y); got shape {arr.shape}")
            z0, z1, z2 = (float(t) for t in arr.tolist())
        if not (math.isfinite(z0) and math.isfinite(z1) and math.isfinite(z2)):
            raise ValueError("z must be finite; got NaN or inf entries")
        phi, x, y, v = self._x
        P = self._P
        r0, r1, r2 = self._r
        p0, p1, p2 = P[0], P[1], P[2]
        # S = H P H^T + R (eq 44) and its Cholesky factor (S is PD: R > 0)
        s00 = p0[0] + r0
        s10 = p1[0]
        s11 = p1[1] + r1
        s20 = p2[0]
        s21 = p2[1]
        s22 = p2[2] + r2
        m00 = math.sqrt(s00)
        i00 = 1.0 / m00
        m10 = s10 * i00
        m20 = s20 * i00
        m11 = math.sqrt(s11 - m10 * m10)
        i11 = 1.0 / m11
        m21 = (s21 - m20 * m10) * i11
        m22 = math.sqrt(s22 - m20 * m20 - m21 * m21)
        i22 = 1.0 / m22
        # innovation (eq 46), heading wrapped
        y0 = _wrap_scalar(z0 - phi)
        y1 = z1 - x
        y2 = z2 - y
        # K row i solves S k_i = c_i with c_i = (P[i][0], P[i][1], P[i][2]) (eq 45, 47)
        K = []
        for row in P:
            f0 = row[0] * i00
            f1 = (row[1] - m10 * f0) * i11
            k2 = (row[2] - m20 * f0 - m21 * f1) * i22 * i22
            k1 = (f1 - m21 * k2) * i11
            K.append(((f0 - m10 * k1 - m20 * k2) * i00, k1, k2))
        (k00, k01, k02), (k10, k11, k12), (k20, k21, k22), (k30, k31, k32) = K
        self._x = [_wrap_scalar(phi + k00 * y0 + k01 * y1 + k02 * y2),
                   x + k10 * y0 + k11 * y1 + k12 * y2,
                   y + k20 * y0 + k21 * y1 + k22 * y2,
                   v + k30 * y0 + k31 * y1 + k32 * y2]
        # P - K S K^T = P - K C^T with C = P H^T (eq 48), symmetric by construction
        a00, a01, a02, a03 = p0
        a11, a12, a13 = p1[1], p1[2], p1[3]
        a22, a23 = p2[2], p2[3]
        a33 = P[3][3]
        n00 = a00 - (k00 * a00 + k01 * a01 + k02 * a02)
        n01 = a01 - (k00 * a01 + k01 * a11 + k02 * a12)
        n02 = a02 - (k00 * a02 + k01 * a12 + k02 * a22)
        n03 = a03 - (k00 * a03 + k01 * a13 + k02 * a23)
        n11 = a11 - (k10 * a01 + k11 * a11 + k12 * a12)
        n12 = a12 - (k10 * a02 + k11 * a12 + k12 * a22)
        n13 = a13 - (k10 * a03 + k11 * a13 + k12 * a23)
        n22 = a22 - (k20 * a02 + k21 * a12 + k22 * a22)
        n23 = a23 - (k20 * a03 + k21 * a13 + k22 * a23)
        n33 = a33 - (k30 * a03 + k31 * a13 + k32 * a23)
        self._P = [[n00, n01, n02, n03], [n01, n11, n12, n13],
                   [n02, n12, n22, n23], [n03, n13, n23, n33]]


# ----------------------------------------------------------------------------- batch fast path
# AgentTracker's closed forms on 1-D batches: the scalar fast path's operations, in the
# same order, on (M,) arrays (one array per state and covariance entry), so each row
# equals the single-agent fast path to rounding and the generic numpy filter (the oracle
# kept for other shapes and for fast=False) to about 1e-15.


def _predict_batch(mean: np.ndarray, cov: np.ndarray, q_rate, sqrt_c: float, w: float,
                   k: float, dt: float):
    """:meth:`AgentTracker._predict_fast` for ``mean (M, 4)``, ``cov (M, 4, 4)``; returns
    the new ``(mean, cov)`` (fresh arrays)."""
    phi, x, y, v = mean.T
    c = cov.reshape(-1, 16).T  # c[4 i + j] = P[:, i, j]
    p00, p10, p20, p30 = c[0], c[4], c[8], c[12]
    p11, p21, p31, p22, p32, p33 = c[5], c[9], c[13], c[10], c[14], c[15]
    tol = PSD_RTOL * np.maximum(np.maximum(p00, p11), np.maximum(p22, p33))
    with np.errstate(divide="ignore", invalid="ignore"):
        l00 = np.where(p00 > tol, np.sqrt(p00), 0.0)
        i0 = np.where(l00 > 0.0, 1.0 / l00, 0.0)
        l10, l20, l30 = p10 * i0, p20 * i0, p30 * i0
        a = p11 - l10 * l10
        l11 = np.where(a > tol, np.sqrt(a), 0.0)
        i1 = np.where(l11 > 0.0, 1.0 / l11, 0.0)
        l21 = (p21 - l20 * l10) * i1
        l31 = (p31 - l30 * l10) * i1
        a = p22 - l20 * l20 - l21 * l21
        l22 = np.where(a > tol, np.sqrt(a), 0.0)
        i2 = np.where(l22 > 0.0, 1.0 / l22, 0.0)
        l32 = (p32 - l30 * l20 - l31 * l21) * i2
        a = p33 - l30 * l30 - l31 * l31 - l32 * l32
        l33 = np.where(a > tol, np.sqrt(a), 0.0)
    c0, s0 = np.cos(phi), np.sin(phi)
    vdt = v * dt
    a0, a1, a2, a3 = sqrt_c * l00, sqrt_c * l10, sqrt_c * l20, sqrt_c * l30
    cp, sp = np.cos(phi + a0), np.sin(phi + a0)
    cm, sm = np.cos(phi - a0), np.sin(phi - a0)
    e0 = np.where(a0 > _PI, wrap_angle(a0), a0)
    vc0, vs0 = v * c0, v * s0
    dxp = a1 + ((v + a3) * cp - vc0) * dt
    dyp = a2 + ((v + a3) * sp - vs0) * dt
    dxm = -a1 + ((v - a3) * cm - vc0) * dt
    dym = -a2 + ((v - a3) * sm - vs0) * dt
    b1, b2, b3 = sqrt_c * l11, sqrt_c * l21, sqrt_c * l31
    g2, g3 = sqrt_c * l22, sqrt_c * l32
    h3 = sqrt_c * l33
    c0dt, s0dt = c0 * dt, s0 * dt
    u1x = b1 + b3 * c0dt
    u1y = b2 + b3 * s0dt
    u2x = g3 * c0dt
    u2y = g2 + g3 * s0dt
    u3x = h3 * c0dt
    u3y = h3 * s0dt
    dx = w * (dxp + dxm)
    dy = w * (dyp + dym)
    w2 = 2.0 * w
    out = np.empty_like(cov)
    P = out.reshape(-1, 16)
    P[:, 0] = w2 * e0 * e0 + q_rate[0] * dt
    P[:, 1] = P[:, 4] = w * e0 * (dxp - dxm)
    P[:, 2] = P[:, 8] = w * e0 * (dyp - dym)
    P[:, 3] = P[:, 12] = w2 * e0 * a3
    P[:, 5] = (w * (dxp * dxp + dxm * dxm) + w2 * (u1x * u1x + u2x * u2x + u3x * u3x)
               + k * dx * dx + q_rate[1] * dt)
    P[:, 6] = P[:, 9] = (w * (dxp * dyp + dxm * dym)
                         + w2 * (u1x * u1y + u2x * u2y + u3x * u3y) + k * dx * dy)
    P[:, 7] = P[:, 13] = w * a3 * (dxp - dxm) + w2 * (u1x * b3 + u2x * g3 + u3x * h3)
    P[:, 10] = (w * (dyp * dyp + dym * dym) + w2 * (u1y * u1y + u2y * u2y + u3y * u3y)
                + k * dy * dy + q_rate[2] * dt)
    P[:, 11] = P[:, 14] = w * a3 * (dyp - dym) + w2 * (u1y * b3 + u2y * g3 + u3y * h3)
    P[:, 15] = w2 * (a3 * a3 + b3 * b3 + g3 * g3 + h3 * h3) + q_rate[3] * dt
    new = np.empty_like(mean)
    new[:, 0] = wrap_angle(phi)
    new[:, 1] = x + vdt * c0 + dx
    new[:, 2] = y + vdt * s0 + dy
    new[:, 3] = v
    if not (np.isfinite(P).all() and np.isfinite(new).all()):
        raise ValueError(f"the prediction over dt = {dt!r} overflowed (non-finite state)")
    return new, out


def _update_batch(mean: np.ndarray, cov: np.ndarray, z: np.ndarray, r) -> UkfUpdate:
    """:meth:`AgentTracker._update_fast` for ``mean (M, 4)``, ``cov (M, 4, 4)`` and finite
    ``z (M, 3)``: the linear Kalman update ``S = H P H^T + R``, ``K = P H^T S^-1`` (what
    eq 43-48 reduce to for the tracker's measurement ``H = [I_3 0]``), heading innovation
    wrapped. Returns the :class:`UkfUpdate` (fresh arrays)."""
    phi, x, y = mean.T[:3]
    c = cov.reshape(-1, 16).T
    s00, s10, s11 = c[0] + r[0], c[4], c[5] + r[1]
    s20, s21, s22 = c[8], c[9], c[10] + r[2]
    m00 = np.sqrt(s00)
    i00 = 1.0 / m00
    m10 = s10 * i00
    m20 = s20 * i00
    m11 = np.sqrt(s11 - m10 * m10)
    i11 = 1.0 / m11
    m21 = (s21 - m20 * m10) * i11
    m22 = np.sqrt(s22 - m20 * m20 - m21 * m21)
    i22 = 1.0 / m22
    y0 = wrap_angle(z[:, 0] - phi)
    y1 = z[:, 1] - x
    y2 = z[:, 2] - y
    # the four gain rows at once: row i of K solves S k_i = (P[i][0], P[i][1], P[i][2]);
    # each (4, M) operation is the scalar path's per row (elementwise, the same bits)
    f0 = c[0::4] * i00
    f1 = (c[1::4] - m10 * f0) * i11
    k2 = (c[2::4] - m20 * f0 - m21 * f1) * i22 * i22
    k1 = (f1 - m21 * k2) * i11
    k0 = (f0 - m10 * k1 - m20 * k2) * i00
    gain = np.stack((k0.T, k1.T, k2.T), axis=-1)  # (M, 4, 3)
    new = (mean.T + k0 * y0 + k1 * y1 + k2 * y2).T.copy()
    new[:, 0] = wrap_angle(new[:, 0])
    out = np.empty_like(cov)
    P = out.reshape(-1, 16)
    # P - K C^T with C = P H^T (eq 48), the upper triangle mirrored (entry by entry: at
    # thousands of rows, gathering the ten entries into one array costs more than it saves)
    for i in range(4):
        for j in range(i, 4):
            val = c[4 * i + j] - (k0[i] * c[j] + k1[i] * c[4 + j] + k2[i] * c[8 + j])
            P[:, 4 * i + j] = val
            P[:, 4 * j + i] = val
    innov = np.stack((y0, y1, y2), axis=-1)
    s = np.empty((len(mean), 3, 3))
    s.reshape(-1, 9)[:] = np.stack((s00, s10, s20, s10, s11, s21, s20, s21, s22), axis=-1)
    return UkfUpdate(new, out, innov, s, gain)

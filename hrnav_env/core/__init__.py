"""Pure math core of hrnav: crossing-point geometry and its uncertainty (numpy only).

Implements Palm & Lilienthal, "Crossing-Point Estimation in Human-Robot Navigation --
Statistical Linearization versus Sigma-Point Transformation", Sensors 24 (2024) 3303:

* :mod:`.geometry` -- crossing point, signed distances, validity, ``A_RH`` (eq 3-5, 8);
* :mod:`.linearization` -- statistical linearization (eq 13-33);
* :mod:`.sigma_points` -- sigma-point transformation (eq 37-42);
* :mod:`.fuzzy` -- Takagi-Sugeno approximations (eq 6-7, 25-26, 54-57);
* :mod:`.inverse` -- allowed input noise for a wanted output noise (eq 27-28, 59);
* :mod:`.kalman` -- sigma-point Kalman filter and agent tracker (eq 43-48);
* :mod:`.monte_carlo` -- sampled reference ("measured" in Section 6);
* :mod:`.registry` -- one record per method: parameters, scalar and batch kernels;
* :mod:`.estimate` -- :func:`estimate_crossing`, the entry point the rest uses, and
  :func:`crossing_estimator`, the environments' per-step estimator built from the registry.

This package must not import gymnasium, pymunk or pygame (a test enforces it).
"""

from .estimate import (
    METHODS,
    CrossingEstimate,
    CrossingEstimator,
    crossing_estimator,
    estimate_crossing,
)
from .geometry import INPUT_NAMES, Crossing, a_rh_matrix, crossing_jacobian, crossing_point
from .linearization import linearize, std_and_rho
from .sigma_points import sigma_points, sigma_weights, unscented_transform

__all__ = [
    "INPUT_NAMES",
    "METHODS",
    "Crossing",
    "CrossingEstimate",
    "CrossingEstimator",
    "a_rh_matrix",
    "crossing_estimator",
    "crossing_jacobian",
    "crossing_point",
    "estimate_crossing",
    "linearize",
    "sigma_points",
    "sigma_weights",
    "std_and_rho",
    "unscented_transform",
]

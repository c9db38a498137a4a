"""Shared fixtures and settings for the test suite."""

import os

import numpy as np
import pytest
from hypothesis import settings

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

settings.register_profile("ci", max_examples=60, deadline=None)
settings.load_profile("ci")

#: The paper's scenario (Section 6): x_R=(2,0), x_H=(4,10), phi_R=1.78, phi_H=3.69.
PAPER_X = np.array([1.78, 3.69, 2.0, 0.0, 4.0, 10.0])


@pytest.fixture
def paper_x():
    return PAPER_X.copy()


def heading_cov(std_r, std_h, pos_std=0.0):
    """Diagonal 6-input covariance: heading stds and a common position std."""
    return np.diag([std_r**2, std_h**2] + [pos_std**2] * 4)


def random_geometry(rng, n, min_sin=0.3):
    """``n`` random problems whose mean paths cross ahead of both agents at an angle."""
    out = []
    while len(out) < n:
        phi_r, phi_h = rng.uniform(-np.pi, np.pi, 2)
        if abs(np.sin(phi_h - phi_r)) < min_sin:
            continue
        xc = rng.uniform(-5, 5, 2)
        s_r, s_h = rng.uniform(2.0, 10.0, 2)
        p_r = xc - s_r * np.array([np.cos(phi_r), np.sin(phi_r)])
        p_h = xc - s_h * np.array([np.cos(phi_h), np.sin(phi_h)])
        out.append([phi_r, phi_h, *p_r, *p_h])
    return np.array(out)

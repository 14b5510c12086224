"""Integrating the error-free IMU reproduces the truth: the kinematics are exact.

The reference integration (tests/sim/refnav.py) is fourth-order in the samples; what it
leaves is its own truncation error, far below the budgets the estimator tests need (1 m and
5 mm/s after 20 min at 400 Hz).
"""

from __future__ import annotations

import numpy as np
import pytest

from sinsnav.geo import earth
from sinsnav.geo.rotations import mat_to_euler, quat_to_mat
from sinsnav.sim import simulate_flight

from .refnav import integrate_truth


def _errors(truth):
    ix, s = integrate_truth(truth)
    d = earth.ned_difference(
        s[:, 7],
        s[:, 8],
        s[:, 9],
        np.radians(truth.lat_deg[ix]),
        np.radians(truth.lon_deg[ix]),
        truth.height_m[ix],
    )
    dv = s[:, 4:7] - truth.vel_ned[ix]
    r, p, y = mat_to_euler(quat_to_mat(s[:, :4]))
    da = np.degrees(np.column_stack([r, p, y])) - np.column_stack(
        [truth.roll_deg[ix], truth.pitch_deg[ix], truth.yaw_deg[ix]]
    )
    da = (da + 180.0) % 360.0 - 180.0
    return np.abs(d).max(), np.abs(dv).max(), np.abs(da).max()


def test_short_flight_integrates_to_the_truth(short_flight):
    pos, vel, att = _errors(short_flight.truth)
    assert pos < 1e-3  # m
    assert vel < 1e-5  # m/s
    assert att < 1e-6  # deg


@pytest.fixture(scope="module")
def paper_400hz():
    return simulate_flight("paper", 11, duration_s=1200.0, imu_rate_hz=400.0, mag=False, att=False)


def test_twenty_minutes_at_400hz_integrate_to_the_truth(paper_400hz):
    """The lead's acceptance budget is 1 m and 0.005 m/s; the trajectory gives far less."""
    pos, vel, att = _errors(paper_400hz.truth)
    assert pos < 0.01
    assert vel < 1e-4
    assert att < 1e-5

"""A segment's start (nav.align.align_segment): tilt from the accelerometers at rest, heading
from the onboard estimate (corrected by its later resets) or the magnetometer, the gyro bias
at rest, biases carried across a gap; rest confirmed by the GNSS speed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sinsnav.config import resolve
from sinsnav.geo.rotations import euler_to_mat, mat_to_euler, quat_to_mat
from sinsnav.nav import aiding
from sinsnav.nav.align import align_segment, rest_mask
from sinsnav.nav.filter import ImuArrays
from sinsnav.types import AttitudeRef, GnssData, MagData

CFG = resolve()
G = 9.80665
ROLL, PITCH, YAW = math.radians(2.0), math.radians(-3.0), math.radians(40.0)
RATE = 100.0


def _imu(n: int = 3000, gyro_bias=(0.002, -0.001, 0.003)) -> ImuArrays:
    t = np.arange(n) / RATE + 10.0
    c = euler_to_mat(ROLL, PITCH, YAW)
    f_b = c.T @ np.array([0.0, 0.0, -G])  # at rest, level frame: specific force up
    return ImuArrays(t, np.tile(gyro_bias, (n, 1)), np.tile(f_b, (n, 1)), False)


def _aiding(speed: float = 0.0) -> aiding.Aiding:
    n = 30
    t_us = 10_000_000 + 1_000_000 * np.arange(n, dtype=np.int64)
    g = GnssData(
        t_us,
        np.full(n, 47.0),
        np.full(n, 8.0),
        np.full(n, 400.0),
        np.tile([speed, 0.0, 0.0], (n, 1)),
        np.ones(n, bool),
        np.full(n, 3),
    )
    return aiding.build(g, (), CFG)


def _att(heading_valid: bool = True) -> AttitudeRef:
    t_us = 9_000_000 + 100_000 * np.arange(300, dtype=np.int64)
    return AttitudeRef(
        t_us, np.full(300, 2.0), np.full(300, -3.0), np.full(300, 50.0), heading_valid=heading_valid
    )


def _rpy(nav0: np.ndarray) -> np.ndarray:
    return np.degrees(np.array(mat_to_euler(quat_to_mat(nav0[6:10]))))


def test_stationary_start_levels_and_takes_the_onboard_heading():
    imu, a = _imu(), _aiding()
    rest = rest_mask(imu, a)
    assert rest.all()
    al = align_segment(imu, RATE, 0, imu.t.size - 1, rest, a, (_att(),), [], (), CFG.imu, 0.2)
    assert al.stationary and al.tilt_source == "accelerometers at rest (30.0 s)"  # the cap
    assert al.heading_source == "onboard (ATT)" and al.yaw_sd_deg == 5.0
    roll, pitch, yaw = _rpy(al.nav0)
    assert (roll, pitch) == (pytest.approx(2.0, abs=1e-9), pytest.approx(-3.0, abs=1e-9))
    assert yaw == pytest.approx(50.0)  # the onboard estimate's, not the truth's
    np.testing.assert_allclose(al.nav0[3:6], 0.0)
    # the gyro bias at rest: the mean rate less the Earth rate seen in the body
    w_ie = 7.292115e-5 * np.array(
        [math.cos(math.radians(47.0)), 0.0, -math.sin(math.radians(47.0))]
    )
    m = imu.gyro[0] - quat_to_mat(al.nav0[6:10]).T @ w_ie
    np.testing.assert_allclose(al.bg0, m, rtol=0.05)
    assert al.p0[12, 12] < (CFG.imu.gyro_bias_sd**2 + CFG.imu.gyro_turn_on_sd**2)
    assert al.notes == []


def test_later_heading_resets_correct_the_onboard_heading():
    imu, a = _imu(), _aiding()
    resets = [(5.0, 90.0), (20.0, -7.5), (30.0, 2.5)]  # the first is before the start
    al = align_segment(
        imu, RATE, 0, imu.t.size - 1, rest_mask(imu, a), a, (_att(),), resets, (), CFG.imu, 0.2
    )
    assert _rpy(al.nav0)[2] == pytest.approx(50.0 - 5.0)
    assert al.notes == [
        ("onboard heading at the start corrected by its later reset(s) of -5.0 deg")
    ]


def test_an_untrusted_onboard_heading_gives_way_to_the_magnetometer():
    imu, a = _imu(), _aiding()
    c = euler_to_mat(ROLL, PITCH, YAW)
    field_b = c.T @ np.array([20.0, 0.0, 40.0])  # north and down, uT
    mag = MagData(9_000_000 + 100_000 * np.arange(300, dtype=np.int64), np.tile(field_b, (300, 1)))
    al = align_segment(
        imu,
        RATE,
        0,
        imu.t.size - 1,
        rest_mask(imu, a),
        a,
        (_att(heading_valid=False),),
        [],
        (mag,),
        CFG.imu,
        0.2,
    )
    assert al.heading_source == "magnetometer" and al.yaw_sd_deg == 15.0
    assert _rpy(al.nav0)[2] == pytest.approx(40.0, abs=1e-6)
    # in flight (the GNSS says it moves), the onboard tilt is used instead of levelling
    moving = _aiding(speed=5.0)
    rest = rest_mask(imu, moving)
    assert not rest.any()
    al = align_segment(
        imu, RATE, 0, imu.t.size - 1, rest, moving, (_att(False),), [], (mag,), CFG.imu, 0.2
    )
    assert not al.stationary and al.tilt_source == "onboard estimate (ATT)"
    np.testing.assert_allclose(al.nav0[3:6], [5.0, 0.0, 0.0])


def test_biases_carried_across_a_gap_relax_towards_zero():
    imu, a = _imu(), _aiding()
    pb = np.diag(np.full(6, 1e-8))
    carry = (float(imu.t[0]) - 60.0, np.full(3, 0.02), np.full(3, 1e-4), pb)
    al = align_segment(
        imu, RATE, 0, imu.t.size - 1, rest_mask(imu, a), a, (_att(),), [], (), CFG.imu, 0.2, carry
    )
    fa = math.exp(-60.0 / CFG.imu.accel_bias_tau_eff_s)
    fg = math.exp(-60.0 / CFG.imu.gyro_bias_tau_eff_s)
    np.testing.assert_allclose(al.ba0, 0.02 * fa)
    np.testing.assert_allclose(al.bg0, 1e-4 * fg)  # not the gyro bias at rest
    assert (al.p0[9:15, :9] == 0).all()

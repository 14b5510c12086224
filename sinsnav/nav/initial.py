"""The starting covariance of a segment and the gyro bias seen at rest: shared by the
alignment (:mod:`.align`) and the Gaussian-sum yaw bank (:mod:`.gsf`), each hypothesis of
which gets the covariance built for its own yaw."""

from __future__ import annotations

import math

import numpy as np

from ..config import ImuModel
from ..geo import earth
from .states import ATT, BA, BG, N_STATES, POS, VEL

TILT_SD_FLIGHT_DEG = 3.0  # roll/pitch from an onboard estimate or specific force in flight


def initial_covariance(
    imu_model: ImuModel,
    pos_sd: np.ndarray,
    vel_sd: float,
    tilt_sd: float,
    yaw_sd: float,
    stationary: bool,
    mat_nb: np.ndarray,
) -> np.ndarray:
    P = np.zeros((N_STATES, N_STATES))
    P[POS, POS] = np.diag(np.asarray(pos_sd, float) ** 2)
    P[VEL, VEL] = np.eye(3) * vel_sd**2
    ba_var = imu_model.accel_turn_on_sd**2 + imu_model.accel_bias_sd**2
    bg_var = imu_model.gyro_turn_on_sd**2 + imu_model.gyro_bias_sd**2
    P[BA, BA] = np.eye(3) * ba_var
    P[BG, BG] = np.eye(3) * bg_var
    if stationary:
        # Levelling absorbs the horizontal accelerometer bias: psi = J b_a with
        # psi_N = -(C b)_E / g, psi_E = (C b)_N / g.
        g = 9.80665
        J = np.zeros((3, 3))
        J[0] = -mat_nb[1] / g
        J[1] = mat_nb[0] / g
        pb = P[BA, BA]
        P[ATT, ATT] = J @ pb @ J.T + np.diag([tilt_sd**2, tilt_sd**2, yaw_sd**2])
        P[ATT, BA] = J @ pb
        P[BA, ATT] = (J @ pb).T
    else:
        P[ATT, ATT] = np.diag([tilt_sd**2, tilt_sd**2, yaw_sd**2])
    return P


def gyro_bias_at_rest(
    gyro: np.ndarray,
    mat_nb: np.ndarray,
    lat: float,
    duration_s: float,
    imu_model: ImuModel,
    p0: np.ndarray,
) -> np.ndarray:
    """Gyro biases from a stationary stretch: the mean rate minus the Earth rate seen in the
    body, combined with the prior as a Bayesian update per axis (the "zero angular rate"
    information a ZUPT alone does not give for the vertical gyro). Updates p0's gyro block
    in place; returns the bias estimate (rad/s)."""
    w_ie_n = np.array([earth.OMEGA_IE * math.cos(lat), 0.0, -earth.OMEGA_IE * math.sin(lat)])
    m = gyro.mean(axis=0) - mat_nb.T @ w_ie_n
    # measurement variance of a mean over the window; doubled because the same samples also
    # drive the attitude, which the ZUPT then observes (some of it is counted twice)
    r = 2.0 * imu_model.gyro_psd / max(duration_s, 1e-3) + (1e-3 * np.abs(m)) ** 2
    prior = np.diag(p0[BG, BG]).copy()
    k = prior / (prior + r)
    post = (1.0 - k) * prior
    p0[BG, BG] = np.diag(post)
    bias: np.ndarray = k * m
    return bias

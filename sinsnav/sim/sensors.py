"""Sensor error models of the simulator: IMU, temperature, GNSS, magnetometer, onboard attitude.

Every random draw comes from its own stream, ``numpy.random.default_rng([seed, STREAM])``,
so that switching one feature off (``mag=False``) or changing one parameter leaves the other
sources' draws unchanged, and the same seed gives paired flights across scenarios (the white
noise and Gauss-Markov shapes of ``paper`` and ``paper-temp`` are the same, scaled).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter

G0 = 9.80665  # m/s^2 per g (the config's mg unit)
DEG_H = math.pi / 180.0 / 3600.0  # rad/s per deg/h

# Random stream numbers (never reuse one for a different purpose).
S_GYRO_WHITE, S_ACCEL_WHITE, S_GYRO_GM, S_ACCEL_GM, S_TURN_ON = 1, 2, 3, 4, 5
S_GNSS_WHITE, S_GNSS_VEL, S_GNSS_CORR, S_MAG, S_ATT, S_TEMP = 6, 7, 8, 9, 10, 11


def rng_for(seed: int, stream: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), int(stream)])


def gauss_markov(
    rng: np.random.Generator,
    n: int,
    dt: float,
    sd,
    tau,
    width: int = 3,
    start: np.ndarray | None = None,
) -> np.ndarray:
    """First-order Gauss-Markov sequences by the exact discrete recursion.

    x[0] ~ N(0, sd^2) (stationary start) unless ``start`` is given; x[k+1] = phi x[k] + w[k],
    phi = exp(-dt / tau), var(w) = sd^2 (1 - phi^2). sd, tau : scalars or (width,).
    Returns (n, width).
    """
    sd = np.broadcast_to(np.asarray(sd, dtype=float), (width,))
    tau = np.broadcast_to(np.asarray(tau, dtype=float), (width,))
    out = np.empty((n, width))
    z = rng.standard_normal((n, width))
    for i in range(width):
        phi = math.exp(-dt / tau[i])
        q = sd[i] * math.sqrt(max(1.0 - phi * phi, 0.0))
        x = z[:, i] * q
        x[0] = sd[i] * z[0, i] if start is None else start[i]
        out[:, i] = lfilter([1.0], [1.0, -phi], x)
    return out


def temperature(t_boot: np.ndarray, start_c: float, rise_c: float, tau_s: float) -> np.ndarray:
    """Warm-up profile shared by the three gyro axes, deg C: T0 + dT (1 - exp(-t / tau)),
    t from boot (power-on)."""
    return start_c + rise_c * (1.0 - np.exp(-np.asarray(t_boot) / tau_s))


def white_sd(density_per_rt_h: float, rate_hz: float, unit: float) -> float:
    """Per-sample sd of white noise given as a random walk per sqrt(hour) (ARW deg/sqrt(h)
    or VRW m/s/sqrt(h)), sampled at ``rate_hz``: (density / 60 per sqrt(s)) * sqrt(rate)."""
    return density_per_rt_h * unit / 60.0 * math.sqrt(rate_hz)

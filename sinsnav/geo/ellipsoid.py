"""The WGS-84 ellipsoid in plain numpy (no numba, so that readers of the outputs, the report,
need not load it): its constants, the radii of curvature, normal gravity, ECEF and local NED
coordinates. :mod:`sinsnav.geo.earth` re-exports all of it and compiles :func:`radii` and
:func:`gravity` into its kernels.
"""

from __future__ import annotations

from typing import Any

import numpy as np

A = 6378137.0  # semi-major axis, m
F = 1.0 / 298.257223563  # flattening
B = A * (1.0 - F)
E2 = F * (2.0 - F)  # first eccentricity squared
OMEGA_IE = 7.292115e-5  # Earth rotation rate, rad/s
GM = 3.986004418e14  # m^3/s^2
# Somigliana normal gravity
GAMMA_E = 9.7803253359
GAMMA_P = 9.8321849378
K_SOM = (B * GAMMA_P - A * GAMMA_E) / (A * GAMMA_E)
M_GRAV = OMEGA_IE**2 * A**2 * B / GM


def radii(lat: Any) -> Any:
    """Meridian (north-south) and prime-vertical (east-west) radii of curvature, m."""
    s2 = np.sin(lat) ** 2
    d = 1.0 - E2 * s2
    rm = A * (1.0 - E2) / d**1.5
    rn = A / np.sqrt(d)
    return rm, rn


def gravity(lat: Any, h: Any) -> Any:
    """Normal gravity magnitude (Somigliana, with the second-order height term), m/s^2.

    Points down along the ellipsoid normal; the small north component (< 1e-5 g) is neglected.
    """
    s2 = np.sin(lat) ** 2
    g0 = GAMMA_E * (1.0 + K_SOM * s2) / np.sqrt(1.0 - E2 * s2)
    return g0 * (1.0 - 2.0 / A * (1.0 + F + M_GRAV - 2.0 * F * s2) * h + 3.0 / A**2 * h * h)


def lla_to_ecef(lat, lon, h):
    """Geodetic (rad, rad, m) to ECEF metres, shape (..., 3)."""
    _, rn = radii(np.asarray(lat, dtype=float))
    cl, sl = np.cos(lat), np.sin(lat)
    x = (rn + h) * cl * np.cos(lon)
    y = (rn + h) * cl * np.sin(lon)
    z = (rn * (1.0 - E2) + h) * sl
    return np.stack([x, y, z], -1)


def mat_en(lat, lon):
    """Rotation NED -> ECEF at (lat, lon): vec_e = mat_en @ vec_n. Shape (..., 3, 3)."""
    sl, cl = np.sin(lat), np.cos(lat)
    so, co = np.sin(lon), np.cos(lon)
    m = np.empty((*np.shape(lat), 3, 3))
    m[..., 0, 0] = -sl * co
    m[..., 0, 1] = -so
    m[..., 0, 2] = -cl * co
    m[..., 1, 0] = -sl * so
    m[..., 1, 1] = co
    m[..., 1, 2] = -cl * so
    m[..., 2, 0] = cl
    m[..., 2, 1] = 0.0
    m[..., 2, 2] = -sl
    return m


def ned_offset(lat, lon, h, lat0, lon0, h0):
    """NED metres of points (lat, lon, h) from a reference point, exact through ECEF."""
    d = lla_to_ecef(lat, lon, h) - lla_to_ecef(lat0, lon0, h0)
    return np.einsum("ji,...j->...i", mat_en(lat0, lon0), d)

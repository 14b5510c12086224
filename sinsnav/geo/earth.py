"""WGS-84 Earth model: radii of curvature, normal gravity, Earth and transport rates.

Functions take latitude in radians and height in metres above the ellipsoid and work on
scalars and on numpy arrays. :func:`radii` and :func:`gravity` are also compiled into the
numba kernels that call them (``register_jitable``: plain numpy from Python, so no compiled
specialisation per array type). The ellipsoid itself (its constants, :func:`radii`, ECEF
and local NED coordinates) is :mod:`sinsnav.geo.ellipsoid`, which needs no numba.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
from numba import njit
from numba.extending import register_jitable
from numpy.typing import ArrayLike

from .ellipsoid import E2, A, B, F
from .ellipsoid import lla_to_ecef as lla_to_ecef  # re-exported, as are the two below
from .ellipsoid import mat_en as mat_en
from .ellipsoid import ned_offset as ned_offset
from .ellipsoid import radii as _radii

FloatArray = npt.NDArray[np.float64]

OMEGA_IE = 7.292115e-5  # Earth rotation rate, rad/s
GM = 3.986004418e14  # m^3/s^2
# Somigliana normal gravity
GAMMA_E = 9.7803253359
GAMMA_P = 9.8321849378
K_SOM = (B * GAMMA_P - A * GAMMA_E) / (A * GAMMA_E)
M_GRAV = OMEGA_IE**2 * A**2 * B / GM


# compiled into the kernels that call it too (numpy from Python)
radii = register_jitable(_radii)


@register_jitable
def gravity(lat: Any, h: Any) -> Any:
    """Normal gravity magnitude (Somigliana, with the second-order height term), m/s^2.

    Points down along the ellipsoid normal; the small north component (< 1e-5 g) is neglected.
    """
    s2 = np.sin(lat) ** 2
    g0 = GAMMA_E * (1.0 + K_SOM * s2) / np.sqrt(1.0 - E2 * s2)
    return g0 * (1.0 - 2.0 / A * (1.0 + F + M_GRAV - 2.0 * F * s2) * h + 3.0 / A**2 * h * h)


def _earth_rate(lat):
    """North and down components of the Earth rate in NED, rad/s (east is zero)."""
    return OMEGA_IE * np.cos(lat), -OMEGA_IE * np.sin(lat)


def _transport_rate(lat, h, vn, ve):
    """North, east and down components of the transport rate in NED, rad/s."""
    rm, rn = radii(lat)
    return ve / (rn + h), -vn / (rm + h), -ve * np.tan(lat) / (rn + h)


# The same two formulas compiled for the kernels (numpy callers keep numpy's evaluation).
earth_rate_nd = njit(cache=True)(_earth_rate)
transport_rate_ned = njit(cache=True)(_transport_rate)


@njit(cache=True)
def nav_rates(lat, h, vn, ve):
    """Earth rate and transport rate in NED (rad/s, (3,) each) at a point moving with
    (vn, ve): the kernels' form of :func:`earth_rate_n` and :func:`transport_rate_n`."""
    ie_n, ie_d = earth_rate_nd(lat)
    en_n, en_e, en_d = transport_rate_ned(lat, h, vn, ve)
    return np.array([ie_n, 0.0, ie_d]), np.array([en_n, en_e, en_d])


def earth_rate_n(lat: ArrayLike) -> FloatArray:
    """Earth rotation rate in NED, rad/s, shape (..., 3)."""
    lat = np.asarray(lat, dtype=float)
    north, down = _earth_rate(lat)
    return np.stack([north, np.zeros_like(lat), down], -1)


def transport_rate_n(lat: ArrayLike, h: ArrayLike, vel_ned: FloatArray) -> FloatArray:
    """Transport rate (rotation of NED relative to the Earth) in NED, rad/s."""
    lat = np.asarray(lat, dtype=float)
    return np.stack(_transport_rate(lat, h, vel_ned[..., 0], vel_ned[..., 1]), -1)


def ned_difference(lat_a, lon_a, h_a, lat_b, lon_b, h_b):
    """Small NED difference a - b in metres (for errors of metres to kilometres), at a."""
    rm, rn = radii(np.asarray(lat_b, dtype=float))
    dn = (lat_a - lat_b) * (rm + h_b)
    de = (lon_a - lon_b) * (rn + h_b) * np.cos(lat_b)
    dd = -(h_a - h_b)
    return np.stack([dn, de, dd], -1)

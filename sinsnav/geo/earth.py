"""WGS-84 Earth model: radii of curvature, normal gravity, Earth and transport rates.

Functions take latitude in radians and height in metres above the ellipsoid and work on
scalars and on numpy arrays. :func:`radii` and :func:`gravity` are also compiled into the
numba kernels that call them (``register_jitable``: plain numpy from Python, so no compiled
specialisation per array type). The ellipsoid itself (its constants, :func:`radii`, normal
gravity, ECEF and local NED coordinates) is :mod:`sinsnav.geo.ellipsoid`, which needs no numba.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit
from numba.extending import register_jitable
from numpy.typing import ArrayLike

# the ellipsoid's constants and coordinates, re-exported
from .ellipsoid import E2 as E2
from .ellipsoid import GAMMA_E as GAMMA_E
from .ellipsoid import GAMMA_P as GAMMA_P
from .ellipsoid import GM as GM
from .ellipsoid import K_SOM as K_SOM
from .ellipsoid import M_GRAV as M_GRAV
from .ellipsoid import OMEGA_IE as OMEGA_IE
from .ellipsoid import A as A
from .ellipsoid import B as B
from .ellipsoid import F as F
from .ellipsoid import gravity as _gravity
from .ellipsoid import lla_to_ecef as lla_to_ecef
from .ellipsoid import mat_en as mat_en
from .ellipsoid import ned_offset as ned_offset
from .ellipsoid import radii as _radii

FloatArray = npt.NDArray[np.float64]

# compiled into the kernels that call them too (numpy from Python)
radii = register_jitable(_radii)
gravity = register_jitable(_gravity)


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

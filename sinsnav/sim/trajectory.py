"""Analytic flight trajectories and their exact inverse kinematics (the error-free IMU).

A trajectory is a chain of segments. In each segment six channels are polynomials of degree 9
in the normalised time ``tau = (t - t0) / T`` (0..1):

    north, east, down  metres of a local curvilinear grid about the start point
    yaw                rad (unwrapped, commanded separately from the course)
    droll, dpitch      rad, attitude offsets added to the multicopter attitude (non-zero on
                       the ground only: the vehicle stands "level-ish" on uneven ground)

Each segment is the Hermite interpolant of the channel's value and its first four time
derivatives at both ends, so position is C^4 across the knots: velocity, acceleration, jerk and
snap are continuous, hence the attitude (which follows the specific force) is C^2 and the
angular rate C^1. Every sample is evaluated with the polynomials of the segment that contains
it, extended slightly beyond its ends where a difference stencil needs it, so no derivative is
ever taken across a knot.

Geodetic mapping (a definition, exact): ``lat = lat0 + N / (R_M(lat0) + h0)``,
``lon = lon0 + E / ((R_N(lat0) + h0) cos lat0)``, ``h = h0 - D`` (h ellipsoidal). Velocity is
then *defined* through the radii of curvature at the current point, ``v_n = (R_M + h) dlat/dt``,
``v_e = (R_N + h) cos(lat) dlon/dt``, ``v_d = -dh/dt``, and its derivative is taken
analytically (including dR/dlat). The specific force is
``f_n = dv_n/dt + (2 w_ie_n + w_en_n) x v_n - g_n`` with ``g_n = (0, 0, gravity(lat, h))``
(:mod:`sinsnav.geo.earth`: WGS-84, Somigliana), and the angular rate is
``w_ib_b = w_nb_b + mat_bn (w_ie_n + w_en_n)``.

Attitude of a multicopter: body z along minus the specific force (thrust), the Z-Y-X Euler yaw
commanded by the yaw channel, plus the (ground) offsets. Roll and pitch are closed-form
functions of the analytic specific force; their time derivatives are taken by a sixth-order
central difference of those analytic functions in ``tau`` (step :data:`DIFF_STEP_S`, 8 ms):
the rate error is about 1e-11 rad/s (2e-6 deg/h), round-off dominating, random from sample to
sample (``tests/sim/test_trajectory.py`` shows it).
The yaw rate is analytic. Nothing here integrates anything.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from ..geo import earth
from ..geo.rotations import euler_to_mat
from ..jit import njit

#: Channels of a segment's polynomial table.
CH_N, CH_E, CH_D, CH_YAW, CH_DROLL, CH_DPITCH = range(6)
N_CHANNELS = 6
DEGREE = 9
#: Step of the central difference of roll and pitch, seconds.
DIFF_STEP_S = 8e-3
# Sixth-order first-derivative stencil at offsets -3..3 (the centre weight is zero).
_STENCIL_OFFSETS = (-3, -2, -1, 1, 2, 3)
_STENCIL_WEIGHTS = (-1.0 / 60.0, 9.0 / 60.0, -45.0 / 60.0, 45.0 / 60.0, -9.0 / 60.0, 1.0 / 60.0)
_OFFSETS = np.array(_STENCIL_OFFSETS, dtype=float)
_WEIGHTS = np.array(_STENCIL_WEIGHTS)
_CHUNK = 1 << 18  # samples evaluated at once (bounds the memory of the gathered coefficients)


def _hermite_inverse() -> np.ndarray:
    """Inverse of the map from the 10 coefficients of a degree-9 polynomial in tau to its value
    and first four derivatives at tau = 0 and tau = 1 (exact rational arithmetic)."""
    n = DEGREE + 1
    m = [[Fraction(0)] * n for _ in range(n)]
    for d in range(5):
        m[d][d] = Fraction(math.factorial(d))
        for k in range(d, n):
            m[5 + d][k] = Fraction(math.factorial(k), math.factorial(k - d))
    # Gauss-Jordan on the rational matrix.
    inv = [[Fraction(int(i == j)) for j in range(n)] for i in range(n)]
    for c in range(n):
        p = next(r for r in range(c, n) if m[r][c] != 0)
        m[c], m[p] = m[p], m[c]
        inv[c], inv[p] = inv[p], inv[c]
        piv = m[c][c]
        m[c] = [x / piv for x in m[c]]
        inv[c] = [x / piv for x in inv[c]]
        for r in range(n):
            if r != c and m[r][c] != 0:
                f = m[r][c]
                m[r] = [a - f * b for a, b in zip(m[r], m[c], strict=False)]
                inv[r] = [a - f * b for a, b in zip(inv[r], inv[c], strict=False)]
    return np.array([[float(x) for x in row] for row in inv])


_HINV = _hermite_inverse()


def hermite_coefficients(start: np.ndarray, end: np.ndarray, duration: float) -> np.ndarray:
    """Coefficients (in tau, ascending powers) of the degree-9 polynomial with the given value
    and first four time derivatives at both ends.

    start, end : (..., 5) value, d/dt, d2/dt2, d3/dt3, d4/dt4 (time derivatives, SI).
    Returns (..., 10).
    """
    scale = duration ** np.arange(5)  # d^k/dtau^k = T^k d^k/dt^k
    start = np.array(start, dtype=float)
    end = np.array(end, dtype=float)
    x0 = start[..., 0].copy()
    # relative to the start value, so that a segment at rest is exactly constant
    start[..., 0] = 0.0
    end[..., 0] -= x0
    b = np.concatenate([start * scale, end * scale], axis=-1)
    c = b @ _HINV.T
    c[..., 0] += x0
    return c


@njit
def _horner(c, s, ch, x):
    """Polynomial c[s, ch, :] (ascending powers) at x."""
    m = c.shape[2]
    acc = c[s, ch, m - 1]
    for k in range(m - 2, -1, -1):
        acc = acc * x + c[s, ch, k]
    return acc


@njit
def _channels_kernel(c0, c1, c2, seg, tau):
    """Channel values (n, 6), d/dt of the position and yaw channels (n, 4) and d2/dt2 of the
    position channels (n, 3) at (seg, tau). c0 : (nseg, 6, 10) coefficients in tau; c1, c2 :
    (nseg, 4, 9) and (nseg, 3, 8) coefficients of d/dt and d2/dt2 (1/T^k folded in)."""
    n = seg.size
    p = np.empty((n, N_CHANNELS))
    dp = np.empty((n, 4))
    ddp = np.empty((n, 3))
    for i in range(n):
        s = seg[i]
        x = tau[i]
        for ch in range(N_CHANNELS):
            p[i, ch] = _horner(c0, s, ch, x)
        for ch in range(4):
            dp[i, ch] = _horner(c1, s, ch, x)
        for ch in range(3):
            ddp[i, ch] = _horner(c2, s, ch, x)
    return p, dp, ddp


@njit
def _tilt_rates_kernel(c0, c1, c2, seg, tau, dtau, offsets, weights, lat0, h0, rho_n, rho_e):
    """Weighted sums over the stencil of roll and pitch (the same chain as
    :meth:`Trajectory._evaluate_chunk`, written per sample): returns (n,) sums
    sum_k w_k roll(tau + offsets_k dtau) and the same for pitch."""
    n = seg.size
    out_r = np.zeros(n)
    out_p = np.zeros(n)
    for i in range(n):
        s = seg[i]
        for j in range(offsets.size):
            x = tau[i] + offsets[j] * dtau[i]
            lat = lat0 + _horner(c0, s, 0, x) / rho_n
            h = h0 - _horner(c0, s, 2, x)
            latd = _horner(c1, s, 0, x) / rho_n
            lond = _horner(c1, s, 1, x) / rho_e
            hd = -_horner(c1, s, 2, x)
            latdd = _horner(c2, s, 0, x) / rho_n
            londd = _horner(c2, s, 1, x) / rho_e
            hdd = -_horner(c2, s, 2, x)
            rm, rn = earth.radii(lat)
            sl = np.sin(lat)
            cl = np.cos(lat)
            d = 1.0 - earth.E2 * sl * sl
            drm = 3.0 * earth.A * (1.0 - earth.E2) * earth.E2 * sl * cl / d**2.5
            drn = earth.A * earth.E2 * sl * cl / d**1.5
            vn = (rm + h) * latd
            ve = (rn + h) * cl * lond
            vd = -hd
            an = (drm * latd + hd) * latd + (rm + h) * latdd
            ae = ((drn * latd + hd) * cl - (rn + h) * sl * latd) * lond + (rn + h) * cl * londd
            ad = -hdd
            ie_n, ie_d = earth.earth_rate_nd(lat)
            en_n, en_e, en_d = earth.transport_rate_ned(lat, h, vn, ve)
            wx = 2.0 * ie_n + en_n
            wy = en_e
            wz = 2.0 * ie_d + en_d
            fn = an + (wy * vd - wz * ve)
            fe = ae + (wz * vn - wx * vd)
            fd = ad + (wx * ve - wy * vn) - earth.gravity(lat, h)
            norm = np.sqrt(fn * fn + fe * fe + fd * fd)
            zx, zy, zz = -fn / norm, -fe / norm, -fd / norm
            yaw = _horner(c0, s, CH_YAW, x)
            cy = np.cos(yaw)
            sy = np.sin(yaw)
            ux = cy * zx + sy * zy
            uy = -sy * zx + cy * zy
            roll = np.arctan2(-uy, np.hypot(ux, zz)) + _horner(c0, s, CH_DROLL, x)
            pitch = np.arctan2(ux, zz) + _horner(c0, s, CH_DPITCH, x)
            out_r[i] += weights[j] * roll
            out_p[i] += weights[j] * pitch
    return out_r, out_p


@dataclass(frozen=True)
class Segment:
    """One piece of a trajectory: ``t_start_s`` .. ``t_start_s + duration_s`` on the log clock.

    kind : what the vehicle does (``ground``, ``liftoff``, ``climb``, ``hover``, ``cruise``,
    ``accel``, ``turn``, ``sideways``, ``yaw``, ``goto``, ``descent``, ``touchdown``, ``line``);
    ``cruise``, ``line``, ``hover`` and ``ground`` have no horizontal acceleration, so heading is
    unobservable there (see ``sinsnav.sim`` docstring).
    """

    t_start_s: float
    duration_s: float
    kind: str

    @property
    def t_end_s(self) -> float:
        return self.t_start_s + self.duration_s


UNOBSERVABLE_KINDS = frozenset({"ground", "hover", "cruise", "line"})


@dataclass(frozen=True, eq=False)
class Kinematics:
    """The exact state at a set of times (all at the IMU point).

    lat, lon : (n,) rad.  h : (n,) m above the WGS-84 ellipsoid.
    vel_ned : (n, 3) m/s.  acc_ned : (n, 3) m/s^2, d(vel_ned)/dt.
    roll, pitch, yaw : (n,) rad, Z-Y-X Euler of body FRD against NED (yaw unwrapped).
    mat_nb : (n, 3, 3), computed from the Euler angles when asked for.
    gyro : (n, 3) w_ib_b rad/s.  accel : (n, 3) f_b m/s^2.
    omega_nb_b, omega_eb_b : (n, 3) rad/s, body rate against NED and against the Earth.
    euler_rates : (n, 3) rad/s, d(roll, pitch, yaw)/dt.
    """

    lat: np.ndarray
    lon: np.ndarray
    h: np.ndarray
    vel_ned: np.ndarray
    acc_ned: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    yaw: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    omega_nb_b: np.ndarray
    omega_eb_b: np.ndarray
    euler_rates: np.ndarray

    @property
    def mat_nb(self) -> np.ndarray:
        return euler_to_mat(self.roll, self.pitch, self.yaw)


def _dradii(lat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """d R_M / d lat and d R_N / d lat, m/rad."""
    s, c = np.sin(lat), np.cos(lat)
    d = 1.0 - earth.E2 * s * s
    drm = 3.0 * earth.A * (1.0 - earth.E2) * earth.E2 * s * c / d**2.5
    drn = earth.A * earth.E2 * s * c / d**1.5
    return drm, drn


class Trajectory:
    """A chain of polynomial segments about a start point.

    lat0_deg, lon0_deg : start point (WGS-84).  h0_m : start height above the ellipsoid.
    """

    def __init__(
        self,
        lat0_deg: float,
        lon0_deg: float,
        h0_m: float,
        segments: list[Segment],
        coefs: np.ndarray,
    ) -> None:
        self.lat0 = math.radians(lat0_deg)
        self.lon0 = math.radians(lon0_deg)
        self.h0 = float(h0_m)
        rm0, rn0 = earth.radii(self.lat0)
        self._rho_n = float(rm0) + self.h0  # metres per radian of latitude at the start
        self._rho_e = (float(rn0) + self.h0) * math.cos(self.lat0)
        self.segments = tuple(segments)
        self.coefs = np.ascontiguousarray(coefs, dtype=float)  # (nseg, 6, 10)
        self._t0 = np.array([s.t_start_s for s in segments])
        self._dur = np.array([s.duration_s for s in segments])
        # Time-derivative tables (position and yaw; position), 1/T^k folded in.
        c1 = self.coefs[:, :4, 1:] * np.arange(1, DEGREE + 1) / self._dur[:, None, None]
        c2 = c1[:, :3, 1:] * np.arange(1, DEGREE) / self._dur[:, None, None]
        self._c1 = np.ascontiguousarray(c1)
        self._c2 = np.ascontiguousarray(c2)

    @property
    def t_start(self) -> float:
        return float(self._t0[0])

    @property
    def t_end(self) -> float:
        return float(self._t0[-1] + self._dur[-1])

    def segment_index(self, t: np.ndarray) -> np.ndarray:
        """Index of the segment containing each time (clipped to the first and last)."""
        i = np.searchsorted(self._t0, t, side="right") - 1
        return np.clip(i, 0, len(self.segments) - 1)

    # --- the kinematic chain ------------------------------------------------------------
    def _channels(self, seg: np.ndarray, tau: np.ndarray):
        """Channel values (n, 6) and the position channels' d/dt and d2/dt2 (n, 3)."""
        return _channels_kernel(self.coefs, self._c1, self._c2, seg, tau)

    def _geodetic(self, p: np.ndarray, dp: np.ndarray, ddp: np.ndarray):
        """lat, lon, h, velocity and acceleration (NED) from the local grid's N, E, D."""
        lat = self.lat0 + p[:, 0] / self._rho_n
        lon = self.lon0 + p[:, 1] / self._rho_e
        h = self.h0 - p[:, 2]
        latd, lond, hd = dp[:, 0] / self._rho_n, dp[:, 1] / self._rho_e, -dp[:, 2]
        latdd, londd, hdd = ddp[:, 0] / self._rho_n, ddp[:, 1] / self._rho_e, -ddp[:, 2]
        rm, rn = earth.radii(lat)
        drm, drn = _dradii(lat)
        cl, sl = np.cos(lat), np.sin(lat)
        vel = np.empty((lat.size, 3))
        acc = np.empty((lat.size, 3))
        vel[:, 0] = (rm + h) * latd
        vel[:, 1] = (rn + h) * cl * lond
        vel[:, 2] = -hd
        acc[:, 0] = (drm * latd + hd) * latd + (rm + h) * latdd
        acc[:, 1] = ((drn * latd + hd) * cl - (rn + h) * sl * latd) * lond + (rn + h) * cl * londd
        acc[:, 2] = -hdd
        return lat, lon, h, vel, acc

    def _specific_force_n(self, lat, h, vel, acc):
        w_ie, w_en = earth.earth_rate_n(lat), earth.transport_rate_n(lat, h, vel)
        f = acc + np.cross(2.0 * w_ie + w_en, vel)
        f[:, 2] -= earth.gravity(lat, h)
        return f, w_ie, w_en

    @staticmethod
    def _tilt(f_n: np.ndarray, yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Roll and pitch putting body z along -f_n at the given yaw (closed form)."""
        z = -f_n / np.linalg.norm(f_n, axis=1)[:, None]
        cy, sy = np.cos(yaw), np.sin(yaw)
        ux = cy * z[:, 0] + sy * z[:, 1]  # = sin(pitch) cos(roll)
        uy = -sy * z[:, 0] + cy * z[:, 1]  # = -sin(roll)
        uz = z[:, 2]  # = cos(pitch) cos(roll)
        return np.arctan2(-uy, np.hypot(ux, uz)), np.arctan2(ux, uz)

    def _evaluate_chunk(self, t: np.ndarray) -> dict[str, np.ndarray]:
        seg = self.segment_index(t)
        tau = (t - self._t0[seg]) / self._dur[seg]
        p, dp, ddp = self._channels(seg, tau)
        lat, lon, h, vel, acc = self._geodetic(p[:, :3], dp[:, :3], ddp)
        f_n, w_ie, w_en = self._specific_force_n(lat, h, vel, acc)
        yaw = p[:, CH_YAW]
        roll, pitch = self._tilt(f_n, yaw)
        roll = roll + p[:, CH_DROLL]
        pitch = pitch + p[:, CH_DPITCH]
        # Roll and pitch rates: central difference in tau of the analytic functions, with
        # the polynomials of this sample's own segment.
        dtau = DIFF_STEP_S / self._dur[seg]
        droll, dpitch = _tilt_rates_kernel(
            self.coefs,
            self._c1,
            self._c2,
            seg,
            tau,
            dtau,
            _OFFSETS,
            _WEIGHTS,
            self.lat0,
            self.h0,
            self._rho_n,
            self._rho_e,
        )
        droll /= DIFF_STEP_S
        dpitch /= DIFF_STEP_S
        dyaw = dp[:, CH_YAW]
        sr, cr = np.sin(roll), np.cos(roll)
        sp, cp = np.sin(pitch), np.cos(pitch)
        w_nb = np.empty((t.size, 3))
        w_nb[:, 0] = droll - dyaw * sp
        w_nb[:, 1] = dpitch * cr + dyaw * sr * cp
        w_nb[:, 2] = -dpitch * sr + dyaw * cr * cp
        mat_nb = euler_to_mat(roll, pitch, yaw)
        mat_bn = np.swapaxes(mat_nb, 1, 2)
        w_en_b = np.einsum("nij,nj->ni", mat_bn, w_en)
        gyro = w_nb + np.einsum("nij,nj->ni", mat_bn, w_ie) + w_en_b
        accel = np.einsum("nij,nj->ni", mat_bn, f_n)
        return {
            "lat": lat,
            "lon": lon,
            "h": h,
            "vel_ned": vel,
            "acc_ned": acc,
            "roll": roll,
            "pitch": pitch,
            "yaw": yaw,
            "gyro": gyro,
            "accel": accel,
            "omega_nb_b": w_nb,
            "omega_eb_b": w_nb + w_en_b,
            "euler_rates": np.stack([droll, dpitch, dyaw], axis=1),
        }

    def evaluate(self, t: np.ndarray | float) -> Kinematics:
        """The exact kinematic state at times ``t`` (log clock, s; any order, any count)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        n = t.size
        if n <= _CHUNK:
            return Kinematics(**self._evaluate_chunk(t))
        out: dict[str, np.ndarray] = {}
        for a in range(0, n, _CHUNK):
            part = self._evaluate_chunk(t[a : a + _CHUNK])
            for k, v in part.items():
                if k not in out:
                    out[k] = np.empty((n, *v.shape[1:]))
                out[k][a : a + _CHUNK] = v
        return Kinematics(**out)

    def local_ned(self, lat: np.ndarray, lon: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Inverse of the geodetic mapping: grid metres (N, E, D) of points, (n, 3)."""
        return np.stack(
            [(lat - self.lat0) * self._rho_n, (lon - self.lon0) * self._rho_e, self.h0 - h], axis=1
        )


# --- building trajectories ---------------------------------------------------------------


class Planner:
    """Builds a trajectory segment by segment from rest-to-rest and constant-velocity states.

    Every knot has zero acceleration, jerk and snap, zero yaw and offset rates: segments then
    join with C^4 continuity whatever their durations. Positions in local grid metres (NED)
    about the start point, times on the log clock.
    """

    def __init__(self, t_start: float, yaw_deg: float, ground_offsets_deg=(0.0, 0.0)) -> None:
        self.t = float(t_start)
        self.p = np.zeros(3)
        self.v = np.zeros(3)
        self.yaw = math.radians(yaw_deg)
        self.off = np.radians(np.asarray(ground_offsets_deg, dtype=float))
        self.segments: list[Segment] = []
        self._coefs: list[np.ndarray] = []

    # state helpers
    @property
    def speed(self) -> float:
        return float(np.hypot(self.v[0], self.v[1]))

    @property
    def course(self) -> float:
        """Horizontal course, rad."""
        return float(math.atan2(self.v[1], self.v[0]))

    def nearest_yaw(self, yaw: float) -> float:
        """The angle equivalent to ``yaw`` (rad) closest to the current unwrapped yaw."""
        return self.yaw + (yaw - self.yaw + math.pi) % (2 * math.pi) - math.pi

    def add(self, duration: float, p1, v1, kind: str, yaw1: float | None = None, off1=None) -> None:
        """Append a segment to the end state (p1, v1, yaw1 rad, offsets rad)."""
        if duration <= 0:
            raise ValueError(f"segment duration must be positive, got {duration}")
        p1 = np.asarray(p1, dtype=float)
        v1 = np.asarray(v1, dtype=float)
        yaw1 = self.yaw if yaw1 is None else float(yaw1)
        off1 = self.off if off1 is None else np.asarray(off1, dtype=float)
        start = np.zeros((N_CHANNELS, 5))
        end = np.zeros((N_CHANNELS, 5))
        start[:3, 0], start[:3, 1] = self.p, self.v
        end[:3, 0], end[:3, 1] = p1, v1
        start[CH_YAW, 0], end[CH_YAW, 0] = self.yaw, yaw1
        start[CH_DROLL:, 0], end[CH_DROLL:, 0] = self.off, off1
        self._coefs.append(hermite_coefficients(start, end, duration))
        self.segments.append(Segment(self.t, float(duration), kind))
        self.t += duration
        self.p, self.v, self.yaw, self.off = p1, v1, yaw1, off1

    # primitives
    def hold(
        self, duration: float, kind: str = "hover", yaw_deg: float | None = None, off_deg=None
    ) -> None:
        """Stay where the vehicle is (at rest), optionally turning to a yaw."""
        if self.speed > 1e-9 or abs(self.v[2]) > 1e-9:
            raise ValueError("hold needs the vehicle at rest")
        yaw1 = None if yaw_deg is None else self.nearest_yaw(math.radians(yaw_deg))
        off1 = None if off_deg is None else np.radians(off_deg)
        self.add(duration, self.p, self.v, kind, yaw1, off1)

    def cruise(self, duration: float, kind: str = "cruise") -> None:
        """Constant velocity (straight line)."""
        self.add(duration, self.p + self.v * duration, self.v, kind)

    def change_velocity(
        self,
        duration: float,
        course_deg: float,
        speed: float,
        vz: float = 0.0,
        yaw: str | float = "course",
        kind: str = "turn",
    ) -> None:
        """Blend the velocity to a new one: the velocity follows v0 + (v1 - v0) S(t/T) with S
        a smooth step, so the end point is p0 + T (v0 + v1) / 2.

        yaw : "course" (turn the nose to the new course), "keep" (fly sideways) or an angle
        in degrees.
        """
        c = math.radians(course_deg)
        v1 = np.array([speed * math.cos(c), speed * math.sin(c), vz])
        if yaw == "course":
            yaw1 = self.nearest_yaw(c) if speed > 0 else self.yaw
        elif yaw == "keep":
            yaw1 = self.yaw
        else:
            yaw1 = self.nearest_yaw(math.radians(float(yaw)))
        self.add(duration, self.p + 0.5 * duration * (self.v + v1), v1, kind, yaw1)

    def goto(
        self,
        p1,
        vmax: float,
        kind: str = "goto",
        yaw_deg: float | None = None,
        min_duration: float = 6.0,
        off_deg=None,
    ) -> None:
        """Rest-to-rest move to a point, peak speed about ``vmax`` (peak = 2.46 x mean)."""
        p1 = np.asarray(p1, dtype=float)
        dist = float(np.linalg.norm(p1 - self.p))
        duration = max(min_duration, 315.0 / 128.0 * dist / vmax)
        yaw1 = None if yaw_deg is None else self.nearest_yaw(math.radians(yaw_deg))
        off1 = None if off_deg is None else np.radians(off_deg)
        self.add(duration, p1, np.zeros(3), kind, yaw1, off1)

    def goto_duration(self, p1, vmax: float, min_duration: float = 6.0) -> float:
        dist = float(np.linalg.norm(np.asarray(p1, dtype=float) - self.p))
        return max(min_duration, 315.0 / 128.0 * dist / vmax)

    def build(self, lat0_deg: float, lon0_deg: float, h0_m: float) -> Trajectory:
        return Trajectory(lat0_deg, lon0_deg, h0_m, self.segments, np.stack(self._coefs))

"""The aiding sources built from a stream: GNSS noise (receiver accuracies floored, else the
config), fix instants and heights in the navigation's datum, the barometer tied to the GNSS
heights, zero-velocity updates only on the ground."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sinsnav.config import resolve
from sinsnav.nav import aiding
from sinsnav.nav.measurements import POS_SD_FLOOR_M, VEL_SD_FLOOR_MPS
from sinsnav.types import BaroData, GnssData

CFG = resolve(overrides={"gnss": {"delay_s": 0.2, "pos_sd_m": [3.0, 3.0, 6.0], "vel_sd_m_s": 0.3}})


def _gnss(n: int = 20, **kw) -> GnssData:
    t_us = 10_000_000 + 200_000 * np.arange(n, dtype=np.int64)
    fix = np.full(n, 3)
    fix[2] = 1  # one record without a fix
    vel_valid = np.ones(n, bool)
    vel_valid[5] = False
    return GnssData(
        t_us,
        np.full(n, 47.0),
        np.full(n, 8.0),
        400.0 + 0.5 * np.arange(n),
        np.tile([1.0, 0.0, -0.5], (n, 1)),
        vel_valid,
        fix,
        **kw,
    )


def test_sigmas_from_the_receiver_floored_else_the_config():
    n = 20
    h = np.full(n, 1.2)
    h[0] = 0.01  # an RTK fix's optimistic figure: floored
    h[1] = np.nan
    g = _gnss(h_acc_m=h, v_acc_m=np.full(n, 2.5), s_acc_mps=np.full(n, 0.001))
    pos, vel, src = aiding.gnss_sigmas(g, CFG)
    assert src == "receiver accuracy fields"
    np.testing.assert_allclose(pos[0], [POS_SD_FLOOR_M, POS_SD_FLOOR_M, 2.5])
    np.testing.assert_allclose(pos[1], [3.0, 3.0, 2.5])  # no hAcc there: the config's
    np.testing.assert_allclose(pos[4], [1.2, 1.2, 2.5])
    np.testing.assert_allclose(vel, VEL_SD_FLOOR_MPS)
    pos, vel, src = aiding.gnss_sigmas(_gnss(), CFG)
    assert src == "config"
    np.testing.assert_allclose(pos, [[3.0, 3.0, 6.0]] * n)
    np.testing.assert_allclose(vel, 0.3)


def test_sources_at_the_measurement_instants_in_the_navigation_datum():
    g = _gnss(undulation_m=np.full(20, 47.5))
    a = aiding.build(g, (), CFG)
    assert a.undulation_m == 47.5 and a.delay_s == 0.2 and a.baro is None
    fix = g.fix_type >= 3
    np.testing.assert_allclose(a.position.times, g.t[fix] - 0.2)
    np.testing.assert_allclose(a.position.h, g.height_m[fix] + 47.5)  # ellipsoidal
    np.testing.assert_allclose(a.position.lat, math.radians(47.0))
    ok = fix & g.vel_valid
    np.testing.assert_allclose(a.velocity.times, g.t[ok] - 0.2)
    assert a.velocity.times.size == 18 and a.has_velocity
    assert a.sources() == [a.position, a.velocity]


def test_the_barometer_is_tied_to_the_gnss_heights():
    g = _gnss()
    tb = np.arange(9_000_000, 14_500_000, 50_000, dtype=np.int64)
    # the barometer reads the same climb as the fixes, 120 m lower
    alt = np.interp(tb * 1e-6, g.t - 0.2, g.height_m) - 120.0
    a = aiding.build(g, (BaroData(tb, alt),), CFG)
    assert a.baro is not None and a.sources()[-1] is a.baro
    assert np.diff(a.baro.times) == pytest.approx(aiding.BARO_DT_S)
    h_gnss = np.interp(a.baro.times, a.position.times, a.position.h)
    inside = (a.baro.times >= a.position.times[0]) & (a.baro.times <= a.position.times[-1])
    np.testing.assert_allclose(a.baro.h[inside], h_gnss[inside], atol=1e-9)
    assert aiding.build(g, (BaroData(tb[:4], alt[:4]),), CFG).baro is None  # too few


def test_zero_velocity_only_on_the_ground():
    t = np.arange(0, 100, 0.01)
    rest = np.zeros(t.size, bool)
    rest[t < 10] = True  # before take-off
    rest[(t > 40) & (t < 50)] = True  # a quiet hover: not on the ground
    rest[t > 90] = True  # after landing
    z = aiding.ground_zupt(t, rest, 0, t.size - 1, has_velocity=True)
    assert z is not None and z.sd_mps == aiding.ZUPT_SD_MPS
    assert z.times.min() == 0.0 and z.times.max() > 99.0
    assert not ((z.times > 11) & (z.times < 89)).any()
    assert ((z.times < 10) | (z.times > 90)).all()
    z = aiding.ground_zupt(t, rest, 0, t.size - 1, has_velocity=False)
    assert z.sd_mps == aiding.ZUPT_SD_IMU_ONLY_MPS  # resting on the IMU alone
    assert aiding.ground_zupt(t, np.zeros(t.size, bool), 0, t.size - 1, True) is None

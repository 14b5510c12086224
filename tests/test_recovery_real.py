"""Issue 12, done-when: on every real log with GNSS, no stretch longer than 3 s where the
smoothed track is more than 5 sigma from GNSS fixes that are consistent with each other
(:mod:`sinsnav.analysis.track_check`); the Ascend hover log forced onto its IMU 0 (which
drifts, 23 s at 22 sigma before recovery) included."""

import warnings

import corpus
import numpy as np
import pytest

from sinsnav.analysis.track_check import off_track
from sinsnav.errors import MissingDataError
from sinsnav.nav.aiding import consistent_fixes
from sinsnav.options import ProcessOptions
from sinsnav.pipeline import process_stream, resolve_config
from sinsnav.readers import read_log

LOGS = corpus.names(suffixes=(".bin", ".ulg", ".bag"))
CASES = [(n, None) for n in LOGS] + [("px4/cubeorange_px4v1.15_hover_rtk_ascend.ulg", 0)]


@pytest.mark.parametrize(
    "name,imu", CASES, ids=[f"{n.rsplit('/', 1)[-1]}-imu{i}" for n, i in CASES]
)
def test_track_stays_with_consistent_fixes(real_log, name, imu):
    log = real_log(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = read_log(log)
        if not s.gnss or not s.primary_gnss().has_fix.any():
            return  # no GNSS: nothing to compare
        cfg = resolve_config(s, ProcessOptions(imu_instance=imu))
        try:
            res = process_stream(s, cfg, ProcessOptions(imu_instance=imu))
        except MissingDataError:
            return  # too short to smooth (test_process_real checks the one-line reason)
    ot = off_track(s, res.smoothed, cfg)
    print(log.name, imu, "longest", round(ot.longest_s, 2), ot.stretches[:3])
    assert ot.fixes > 100
    assert ot.longest_s <= 3.0, ot.stretches


def test_consistency_flags_a_jump_and_passes_a_smooth_track():
    t = np.arange(50) * 0.2
    vel = np.tile([5.0, 0.0, 0.0], (50, 1))
    lat = np.radians(47.0) + 5.0 * t / 6.371e6
    lon = np.full(50, np.radians(8.0))
    h = np.full(50, 400.0)
    sd = np.full((50, 3), 0.3)
    ok = consistent_fixes(t, lat, lon, h, vel, np.ones(50, bool), sd)
    assert not ok[0] and ok[1:].all()
    lat_j = lat.copy()
    lat_j[20:] += 30.0 / 6.371e6  # a 30 m jump
    ok = consistent_fixes(t, lat_j, lon, h, vel, np.ones(50, bool), sd)
    assert not ok[20] and ok[21:].all() and ok[1:20].all()
    ok = consistent_fixes(t, lat_j, lon, h, vel, np.zeros(50, bool), sd)  # positions only
    assert not ok[20] and not ok[21] and ok[2:20].all() and ok[22:].all()

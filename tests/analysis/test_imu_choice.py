"""IMU choice (issue 12): a saturated instance is not chosen, and the summary says why; the
real multi-IMU logs get a choice with a reason."""

import dataclasses
import warnings

import numpy as np
import pytest

from sinsnav.analysis import imu_choice
from sinsnav.config import resolve
from sinsnav.errors import MissingDataError
from sinsnav.pipeline import process_stream
from sinsnav.readers import read_log
from sinsnav.sim import simulate_flight
from sinsnav.types import ImuData

FS_GYRO = np.radians(2000.0)  # the clipped instance's range
FS_ACC = 16 * 9.80665
KNOCK_S = 100.0  # in the short scenario's flight


def _two_imus(sim):
    """Instance 0: the simulated IMU clipped at 2000 deg/s and 16 g through a knock that
    instance 1 (range 4000 deg/s, 32 g, own small noise) records whole. The knock rotates
    +50 rad/s for 0.1 s, then -25 rad/s for 0.2 s (no net rotation), and pushes 20 g."""
    imu = sim.stream.imus[0]
    t = imu.time_us * 1e-6
    gyro, acc = imu.gyro.copy(), imu.accel.copy()
    a = (t >= KNOCK_S) & (t < KNOCK_S + 0.1)
    b = (t >= KNOCK_S + 0.1) & (t < KNOCK_S + 0.3)
    gyro[a, 0] += 50.0
    gyro[b, 0] -= 25.0
    acc[a, 2] -= 20 * 9.80665
    rng = np.random.default_rng(3)
    g1 = gyro + rng.normal(0, 1e-4, gyro.shape)
    a1 = acc + rng.normal(0, 1e-3, acc.shape)
    imu0 = dataclasses.replace(
        imu,
        gyro=np.clip(gyro, -FS_GYRO, FS_GYRO),
        accel=np.clip(acc, -FS_ACC, FS_ACC),
        instance=0,
        name="IMU[0]",
    )
    imu1 = ImuData(
        time_us=imu.time_us,
        gyro=g1,
        accel=a1,
        kind=imu.kind,
        temperature_c=imu.temperature_c,
        instance=1,
        name="IMU[1]",
        source=imu.source,
    )
    return dataclasses.replace(sim.stream, imus=(imu0, imu1)), (a | b)


@pytest.fixture(scope="module")
def clipped():
    sim = simulate_flight("short", 7)
    stream, knock = _two_imus(sim)
    return sim, stream, knock


def test_clipped_instance_is_scored_and_not_chosen(clipped):
    _, stream, _ = clipped
    ch = imu_choice.choose(stream)
    assert ch.instance == 1 and ch.by == "score"
    s0, s1 = ch.scores
    # the 0.1 s at +50 rad/s clipped at 2000 deg/s: 20 samples at 200 Hz, on the plateau
    t = stream.imus[0].time_us * 1e-6
    in_a = (t >= KNOCK_S) & (t < KNOCK_S + 0.1)
    assert s0.gyro_at_range == int(in_a.sum())
    assert s0.accel_at_range == int(in_a.sum())
    assert s1.faults == 0
    assert "IMU[0]" in ch.reason and "2000 deg/s" in ch.reason and "16 g" in ch.reason
    # forced onto the clipped one: its stretch is reported, around the knock
    forced = imu_choice.choose(stream, 0)
    assert forced.by == "option" and forced.instance == 0
    st = forced.stretches(stream.imus[0])
    assert len(st) == 1
    assert KNOCK_S - 0.2 < st[0][0] <= KNOCK_S and KNOCK_S + 0.1 <= st[0][1] < KNOCK_S + 0.3
    with pytest.raises(MissingDataError, match="no IMU instance 5"):
        imu_choice.choose(stream, 5)


def test_a_stream_is_scored_once(clipped, monkeypatch):
    """Choosing again over the same stream (process_file: the sensor model, then the
    pipeline) reuses its scores; a new stream object, the same data, is scored afresh, and a
    stream let go of leaves nothing behind."""
    import gc

    _, stream, _ = clipped
    calls = []
    real = imu_choice.score
    monkeypatch.setattr(imu_choice, "score", lambda s: calls.append(s) or real(s))
    fresh = dataclasses.replace(stream)
    a, b, c = (imu_choice.choose(fresh), imu_choice.choose(fresh), imu_choice.choose(fresh, 0))
    assert calls == [fresh]
    assert a.to_dict(fresh.imus[1]) == b.to_dict(fresh.imus[1]) and a.scores is not b.scores
    assert c.by == "option" and c.scores == a.scores
    other = dataclasses.replace(stream)
    assert imu_choice.choose(other).to_dict(other.imus[1]) == a.to_dict(fresh.imus[1])
    assert calls == [fresh, other]
    n = len(imu_choice._SCORED)
    calls.clear()
    del fresh, other, a, b, c
    gc.collect()
    assert len(imu_choice._SCORED) == n - 2


def test_process_uses_the_unclipped_instance_and_says_why(clipped):
    sim, stream, _ = clipped
    cfg = resolve(sim.config)
    res = process_stream(stream, cfg)
    s = res.summary
    assert s["imu"]["instance"] == 1
    ch = s["imu_choice"]
    assert ch["instance"] == 1 and ch["by"] == "score"
    assert "IMU[0]" in ch["reason"] and "range" in ch["reason"]
    assert [x["instance"] for x in ch["scores"]] == [0, 1]
    assert ch["scores"][0]["gyro_at_range"] > 0 and ch["scores"][1]["faults"] == 0
    assert ch["saturation_stretches_s"] == []


def test_stuck_samples_are_faults():
    n = 400
    rng = np.random.default_rng(1)
    g = rng.normal(0, 0.01, (n, 3))
    a = rng.normal(0, 0.05, (n, 3)) + [0, 0, -9.8]  # noqa: RUF005 (numpy addition)
    g[100:110] = g[100]  # 10 samples frozen
    m = imu_choice._stuck(g)
    assert m.sum() == 10 and m[100:110].all()
    assert not imu_choice._stuck(a).any()


MULTI = [  # corpus logs with more than one IMU
    "ardupilot/discuss_copter344rc1_pixhawk_log0036.bin",
    "ardupilot/erle_pxf_copter33dev_2014-12-22_37_dualIMU.BIN",
    "ardupilot/SITL_copter470dev_uavsysid_00000001.BIN",
    "px4/cubeorange_px4v1.15_hover_rtk_ascend.ulg",
]


@pytest.mark.parametrize("name", MULTI)
def test_real_multi_imu_logs(name, real_log):
    p = real_log(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        stream = read_log(p)
    ch = imu_choice.choose(stream)
    assert len(ch.scores) >= 2 and ch.reason
    # no plateau at 1000-4000 deg/s or 8-32 g and no stuck samples in these logs
    assert all(s.gyro_at_range == 0 and s.stuck == 0 for s in ch.scores)
    if name.endswith(".ulg"):  # the 2 Hz vehicle_imu series are not usable
        assert ch.chosen.name == "sensor_combined"
        assert [s.usable for s in ch.scores].count(True) == 1
    if "log0036" in name:  # the logged VIBE clip counters: 28 on IMU, 30 on IMU2
        assert [s.counters.get("accel_clips") for s in ch.scores] == [28, 30]
        assert ch.instance == 0 and "28 logged accel clips" in ch.reason

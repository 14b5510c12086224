"""The pipeline's stages one by one, and a log whose clock runs 8 % slow against GPS time:
solved on GPS time (every series, the barometer included), reported on the log clock."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sinsnav.config import resolve
from sinsnav.nav import inputs, segments, solution
from sinsnav.nav import passes as nav_passes
from sinsnav.nav.solution import Joined, Solution
from sinsnav.options import ProcessOptions
from sinsnav.pipeline import ProcessResult, process_stream
from sinsnav.sim import simulate_flight
from sinsnav.types import BaroData, LogStream

RATE = 1.0832  # GPS seconds per log-clock second (the erle PXF boards)


def _with_baro(s: LogStream) -> LogStream:
    """The simulated stream with a barometer at 10 Hz: the GNSS heights, 150 m off."""
    g = s.gnss[0]
    t_us = np.arange(g.time_us[0], g.time_us[-1], 100_000, dtype=np.int64)
    alt = np.interp(t_us * 1e-6, g.t, g.height_m) - 150.0
    return dataclasses.replace(s, baros=(BaroData(t_us, alt),))


def _slow_clock(s: LogStream) -> LogStream:
    """The same flight logged by a board whose clock runs slow: every stamp on a clock that
    advances 1 / RATE s per GPS second from the first IMU sample on."""
    ref = int(s.imus[0].time_us[0])

    def slow(x):
        t = np.round(ref + (x.time_us - ref) / RATE).astype(np.int64)
        return dataclasses.replace(x, time_us=t)

    return dataclasses.replace(
        s,
        imus=tuple(map(slow, s.imus)),
        gnss=tuple(map(slow, s.gnss)),
        mags=tuple(map(slow, s.mags)),
        baros=tuple(map(slow, s.baros)),
        attitude_ref=tuple(map(slow, s.attitude_ref)),
        meta={**s.meta, "clock_rate_vs_gps": RATE},
    )


@pytest.fixture(scope="module")
def flight():
    sim = simulate_flight("short", 7)
    cfg = resolve(sim.config)
    straight = _with_baro(sim.stream)
    slow = _slow_clock(straight)
    return {
        "cfg": cfg,
        "straight": straight,
        "slow": slow,
        "res": process_stream(straight, cfg),
        "res_slow": process_stream(slow, cfg),
    }


def test_the_stages_chained_are_process_stream(flight):
    cfg, s = flight["cfg"], flight["straight"]
    inp = inputs.prepare(s, cfg)
    assert isinstance(inp, inputs.NavInputs) and not inp.clock.corrected
    assert inp.stream is s and inp.aiding.baro is not None
    two = nav_passes.solve(inp, cfg)  # segments.solve_all, twice
    solved = two.solved
    assert isinstance(solved, segments.Solved) and len(solved.segments) == 1
    assert not solved.skipped
    joined = solution.join(two.inputs, solved)
    assert isinstance(joined, Joined) and isinstance(joined.smoothed, Solution)
    res = flight["res"]
    assert isinstance(res, ProcessResult) and res.camera is None and res.nn is None
    for k in ("t", "lat_deg", "lon_deg", "alt_m", "vel", "rpy_deg", "sd_pos", "dphi"):
        np.testing.assert_array_equal(getattr(joined.smoothed, k), getattr(res.smoothed, k))
    assert joined.innovations == res.innovations
    assert res.summary["speed"]["over_limit_s"] == 0.0
    assert res.summary["speed"]["vehicle"] == "copter"


def test_a_slow_log_clock_is_solved_on_gps_time_barometer_included(flight):
    cfg, slow = flight["cfg"], flight["slow"]
    inp = inputs.prepare(slow, cfg)
    assert inp.clock.corrected and inp.clock.rate == RATE
    straight = inputs.prepare(flight["straight"], cfg)
    # every series back on GPS time, to the microsecond of the rounding
    np.testing.assert_allclose(inp.imu.t, straight.imu.t, rtol=0, atol=2e-6)
    np.testing.assert_allclose(
        inp.aiding.position.times, straight.aiding.position.times, rtol=0, atol=2e-6
    )
    assert inp.aiding.baro is not None and straight.aiding.baro is not None
    np.testing.assert_allclose(inp.aiding.baro.times, straight.aiding.baro.times, rtol=0, atol=2e-6)
    np.testing.assert_allclose(inp.aiding.baro.h, straight.aiding.baro.h, rtol=0, atol=1e-3)


def test_a_slow_log_clock_gives_the_same_flight_on_the_log_clock(flight):
    res, res_slow, slow = flight["res"], flight["res_slow"], flight["slow"]
    t_log = res_slow.smoothed.t
    imu_t = slow.imus[0].t
    # output rows at k / rate on the log clock, inside the log's own time span
    rate = res_slow.summary["output_rate_hz"]
    np.testing.assert_allclose(t_log * rate, np.round(t_log * rate), rtol=0, atol=1e-6)
    assert imu_t[0] <= t_log[0] and t_log[-1] <= imu_t[-1]
    # the same solution at the same instants (GPS time of the rows)
    ref = imu_t[0]
    t_gps = ref + (t_log - ref) * RATE
    inside = (t_gps >= res.smoothed.t[0]) & (t_gps <= res.smoothed.t[-1])
    assert inside.mean() > 0.98
    for k in ("alt_m", "lat_deg"):
        a = getattr(res_slow.smoothed, k)[inside]
        b = np.interp(t_gps[inside], res.smoothed.t, getattr(res.smoothed, k))
        d = (a - b) * (1.0 if k == "alt_m" else 111e3)
        print(k, "rms difference", np.sqrt(np.mean(d**2)))
        assert np.sqrt(np.mean(d**2)) < 0.05, k
    ta, tb = res_slow.gps_time[1][inside], np.interp(t_gps[inside], res.smoothed.t, res.gps_time[1])
    assert np.abs(ta - tb).max() < 1e-3
    # innovations and segments on the log clock too
    ti = np.array([r[0] for r in res_slow.innovations])
    assert ti.min() >= imu_t[0] - 1.0 and ti.max() <= imu_t[-1]
    seg = res_slow.summary["segments"][0]
    assert imu_t[0] <= seg["start_s"] < seg["end_s"] <= imu_t[-1]
    assert seg["end_s"] == pytest.approx(
        ref + (res.summary["segments"][0]["end_s"] - ref) / RATE, abs=0.5
    )


def test_one_clock_statement(flight):
    """The pipeline says it solved on GPS time, without a second (different) rate figure: the
    reader's note is the one that states the rate."""
    notes = flight["res_slow"].summary["notes"]
    assert sum("GPS time" in n for n in notes) == 1
    assert not any("% slow" in n or "% fast" in n for n in notes)
    assert not any("GPS time" in n for n in flight["res"].summary["notes"])


def test_vehicle_option_reaches_the_constraints(flight):
    """--vehicle ground forces the ground-vehicle path (said in the summary, recorded in the
    options), auto keeps the log's own answer."""
    from sinsnav.outputs.summary import run_options

    auto = flight["res"].summary["vehicle"]
    assert auto["type"] == "air", auto
    res = process_stream(flight["straight"], flight["cfg"], ProcessOptions(vehicle="ground"))
    got = res.summary["vehicle"]
    assert got["type"] == "ground" and got["type_from"] == "--vehicle", got
    assert "vehicle" not in run_options()
    assert run_options(ProcessOptions(vehicle="ground"))["vehicle"] == "ground"


@pytest.mark.parametrize("log", ["straight", "slow"])
def test_the_stages_after_solving_need_no_imu_sample(flight, log):
    """process_file lets go of the decoded log's IMU samples once the segments are solved
    (an hour at 400 Hz: about 100 MB): joined and summarised from inputs holding no IMU
    sample, the result is the one process_stream gives, to the bit."""
    from sinsnav.pipeline import FILTER_DT_S, _result, _solve

    stream, cfg = flight[log], flight["cfg"]
    solving = _solve(stream, cfg, ProcessOptions(passes=1), FILTER_DT_S, None).without_samples()
    inp = solving.solve.inputs
    assert inp.imu.t.size == 0 and inp.imu.gyro.shape == (0, 3)
    for s in (inp.log, inp.stream):
        assert s.imus and all(len(i) == 0 and i.gyro.shape == (0, 3) for i in s.imus)
    assert inp.imu_log in inp.log.imus and inp.imu_log.name == stream.imus[0].name
    assert (inp.stream is inp.log) == (log == "straight")
    # the smoothed covariances kept only as the output rows need them
    for sg in solving.solve.solved.segments:
        assert len(sg.ps) == 0 and sg.ps_rows is not None
    got, ref = (
        _result(solving, None, ProcessOptions()),
        flight["res" if log == "straight" else "res_slow"],
    )
    for name in Solution.__dataclass_fields__:
        for sol in ("smoothed", "forward"):
            a, b = getattr(getattr(got, sol), name), getattr(getattr(ref, sol), name)
            np.testing.assert_array_equal(a, b, err_msg=f"{sol}.{name}")
    np.testing.assert_array_equal(got.temp_c, ref.temp_c)
    assert got.innovations == ref.innovations
    a, b = dict(got.summary), dict(ref.summary)
    a.pop("timing_s"), b.pop("timing_s")
    assert a == b
    assert a["imu"]["rate_hz"] == round(stream.imus[0].rate_hz, 3) > 0


@pytest.mark.parametrize("log", ["straight", "slow"])
def test_output_temperature_taken_before_solving_is_the_samples(flight, log):
    """The temperature at the output rows taken from the output grid before solving (so
    that the log's samples can go: OutputTemperature) is the one interpolated from the IMU
    samples at the solved rows, to the bit, also on a log solved on GPS time."""
    from types import SimpleNamespace

    stream, cfg = flight[log], flight["cfg"]
    res = flight["res" if log == "straight" else "res_slow"]
    inp = inputs.prepare(stream, cfg)
    assert inp.clock.corrected == (log == "slow")
    temp = stream.imus[0].temperature_c
    assert np.isfinite(temp).all() and np.ptp(temp) > 0  # a temperature that moves
    solved = SimpleNamespace(segments=[SimpleNamespace(hist=h) for h in res.histories])
    grid = solution.OutputTemperature.of(inp)
    got = grid.at(solved)
    np.testing.assert_array_equal(got, solution.output_temperature(inp, solved))
    np.testing.assert_array_equal(got, res.temp_c)
    assert grid.temp_c.size > got.size > 0  # the grid spans the whole IMU, the rows the fixes
    between = res.histories[0].out_t[:2] + 1e-4  # times between two rows of the grid
    off = SimpleNamespace(segments=[SimpleNamespace(hist=SimpleNamespace(out_t=between))])
    with pytest.raises(RuntimeError, match="output grid"):
        grid.at(off)


@pytest.mark.parametrize("block", [997, 4096, 10**9])
def test_free_attitude_in_blocks_is_one_span(flight, block, monkeypatch):
    """The free-running attitude integrated a block of samples at a time (its rates made
    per block) is the one integrated over the span at once, to the bit."""
    from sinsnav.geo import earth
    from sinsnav.nav.strapdown import free_attitude_at

    cfg, res = flight["cfg"], flight["res"]
    inp = inputs.prepare(flight["straight"], cfg)
    hist = res.histories[0]
    i0, i1 = int(hist.epoch_idx[0]), int(hist.epoch_idx[-1])
    assert i1 - i0 > 3 * 4096
    imu, out_t, q0 = inp.imu, hist.out_t, res.histories[0].nav[0, 6:10]
    monkeypatch.setattr(segments, "NAV_RATE_BLOCK", block)
    got = segments.free_attitude(imu, i0, i1, q0, hist, out_t)
    ts, et = imu.t[i0 : i1 + 1], hist.epoch_t
    lat, h = np.interp(ts, et, hist.nav[:, 0]), np.interp(ts, et, hist.nav[:, 2])
    vel = np.stack([np.interp(ts, et, hist.nav[:, 3 + k]) for k in range(3)], -1)
    w = earth.earth_rate_n(lat) + earth.transport_rate_n(lat, h, vel)
    ref, q = np.empty((out_t.size, 4)), np.array(q0, dtype=float)
    k = free_attitude_at(imu.t, imu.gyro, imu.average, i0, i1, q, w, out_t, ref, 0)
    ref[k:] = q
    np.testing.assert_array_equal(got, ref)
    assert np.ptp(got[:, 3]) > 0.01  # it turns

"""The IMU noise learned from the log (`process`'s default, `--learn-imu`), measured: on
simulated flights with truth (the datasheet config; no config with the preset's noise,
`--no-learn-imu`; no config as a user runs it, the noise learned) and on the real logs of the
corpus (no config, without and with the learning: the smoothed attitude against the log's
onboard estimate, the smoothed track against the GNSS fixes).

    python benchmarks/learn_imu.py [--sim mems:1,mems:2,paper:1,paper:2] [--no-real]

Real logs come from $SINSNAV_TEST_DATA (else ../shared/logs); absent ones are skipped.
"""

from __future__ import annotations

import argparse
import math
import os
import time
import warnings
from pathlib import Path

import numpy as np

from sinsnav.config import resolve
from sinsnav.geo import earth
from sinsnav.options import ProcessOptions
from sinsnav.pipeline import process_stream, resolve_config
from sinsnav.readers import read_log
from sinsnav.sim import simulate_flight
from sinsnav.sim.evaluate import solution_errors

ROOT = Path(__file__).resolve().parents[1]
CORPUS = Path(os.environ.get("SINSNAV_TEST_DATA") or ROOT.parent / "shared" / "logs")
REAL = [
    "ardupilot/discuss_copter344rc1_pixhawk_log0036.bin",
    "ardupilot/erle_pxf_copter33dev_2014-11-26_181_gpsglitch.BIN",
    "ardupilot/erle_pxf_copter33dev_2014-12-22_37_dualIMU.BIN",
    "ardupilot/erle_pxf_copter33dev_2014-11-06_Loiter_RTL.bin",
    "ardupilot/SITL_copter470dev_uavsysid_00000001.BIN",
    "px4/cubeorange_px4v1.15_hover_rtk_ascend.ulg",
    "px4/pyulog_SITL_px4_events_takeoff.ulg",
    "rosbag1/robot_localization_test1_husky_imu_fix_odom.bag",
]


def _factors(res) -> str:
    b = res.summary.get("imu_noise_scale")
    if b is None or "config sets" in b.get("reason", ""):
        return "-"
    turn_on = b.get("accel_turn_on_scale", b["accel_bias_scale"])
    own = f" (turn-on {turn_on:.3g})" if turn_on != b["accel_bias_scale"] else ""
    return (
        f"{b['gyro_scale']:g}, {b['gyro_bias_scale']:g} / {b['accel_scale']:g}, "
        f"{b['accel_bias_scale']:g}{own} ({len(b['scales_tried'])} runs)"
    )


def sim_row(case: str, model: str, res, sim) -> str:
    e, ev, ea = solution_errors(res.smoothed, sim.truth)
    sol = res.smoothed
    pos = np.sqrt(np.mean(np.sum(e**2, 1)))
    vel = np.sqrt(np.mean(np.sum(ev**2, 1)))
    att = np.sqrt(np.mean(ea**2, 0)) * 60.0
    in3 = [float(np.mean(np.abs(x) / s < 3)) for x, s in ((e, sol.sd_pos), (ev, sol.sd_vel))]
    in3.append(float(np.min(np.mean(np.abs(ea) / sol.sd_rpy_deg < 3, axis=0))))
    return (
        f"| {case} | {model} | {pos:.3f} | {vel:.4f} | "
        + "/".join(f"{a:.2f}" for a in att)
        + " | "
        + "/".join(f"{v:.3f}" for v in in3)
        + f" | {_factors(res)} |"
    )


def simulated(cases: list[str]) -> None:
    print(
        "| flight | model | pos m | vel m/s | roll/pitch/yaw ' | in 3 sd | "
        "factors gyro white, bias / accel white, bias |"
    )
    print("|---" * 7 + "|")
    for case in cases:
        name, seed = case.split(":")
        sim = simulate_flight(name, int(seed))
        cfg = resolve_config(sim.stream)
        print(
            sim_row(case, "datasheet config", process_stream(sim.stream, resolve(sim.config)), sim)
        )
        preset = process_stream(sim.stream, cfg, ProcessOptions(learn_imu=False))
        print(sim_row(case, "preset (--no-learn-imu)", preset, sim))
        t0 = time.perf_counter()
        learned = process_stream(sim.stream, cfg, ProcessOptions(learn_imu=True))
        dt = time.perf_counter() - t0
        print(sim_row(case, f"learned, the default ({dt:.1f} s)", learned, sim), flush=True)


def _onboard(st, sol) -> str:
    if not st.attitude_ref:
        return "no onboard estimate"
    ref = st.attitude_ref[0]
    m = (sol.t >= ref.t[0]) & (sol.t <= ref.t[-1])
    out = []
    for j, k in enumerate(("roll", "pitch", "yaw")):
        y = np.degrees(np.unwrap(np.radians(getattr(ref, f"{k}_deg"))))
        d = (sol.rpy_deg[m, j] - np.interp(sol.t[m], ref.t, y) + 180.0) % 360.0 - 180.0
        out.append(float(np.median(np.abs(d))))
    return "/".join(f"{v:.2f}" for v in out) + f" ({ref.name})"


def _track(st, sol) -> str:
    g = st.primary_gnss()
    ok = g.has_fix
    t = g.t[ok]
    m = (t >= sol.t[0]) & (t <= sol.t[-1])
    lat = np.interp(t[m], sol.t, sol.lat_deg)
    lon = np.interp(t[m], sol.t, sol.lon_deg)
    rm, rn = earth.radii(math.radians(float(lat[0])))
    dn = np.radians(lat - g.lat_deg[ok][m]) * rm
    de = np.radians(lon - g.lon_deg[ok][m]) * rn * math.cos(math.radians(float(lat[0])))
    return f"{np.median(np.hypot(dn, de)):.2f}"


def real() -> None:
    print(
        "| log | factors gyro white, bias / accel white, bias | "
        "roll/pitch/yaw off onboard, deg: without / with | "
        "track off GNSS m: without / with |"
    )
    print("|---" * 4 + "|")
    for name in REAL:
        path = CORPUS / name
        if not path.exists():
            print(f"| {name} | not found, skipped | | |")
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            st = read_log(path)
            cfg = resolve_config(st)
            off = process_stream(st, cfg, ProcessOptions(learn_imu=False))
            on = process_stream(st, cfg, ProcessOptions(learn_imu=True))
        print(
            f"| {path.name} | {_factors(on)} | {_onboard(st, off.smoothed)} / "
            f"{_onboard(st, on.smoothed)} | {_track(st, off.smoothed)} / "
            f"{_track(st, on.smoothed)} |",
            flush=True,
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim", default="mems:1,mems:2,paper:1,paper:2")
    ap.add_argument("--no-real", action="store_true")
    args = ap.parse_args()
    if args.sim:
        simulated(args.sim.split(","))
    if not args.no_real:
        real()


if __name__ == "__main__":
    main()

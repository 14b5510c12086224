"""Verdicts that discriminate (issue 12, item 4): a logging pause between flights is a note, a
gap in flight still fails and says why; gap lengths with the precision of the rule."""

from pathlib import Path

import numpy as np

from sinsnav.report import checks as C
from sinsnav.report.data import FlightOutputs


def _outputs(speed_before: float, speed_after: float, gap=(100.0, 130.0)) -> FlightOutputs:
    """Two flights' worth of trajectory around one 30 s IMU (and GNSS) gap."""
    t = np.concatenate([np.arange(0.0, gap[0], 0.1), np.arange(gap[1], 200.0, 0.1)])
    v = np.where(t < gap[0], speed_before, speed_after)
    v[(t > 10) & (t < gap[0] - 5)] = 5.0  # both flights fly in the middle
    v[(t > gap[1] + 5) & (t < 195)] = 5.0
    z = np.zeros_like(t)
    traj = {"time_s": t, "vn_mps": v, "ve_mps": z, "vd_mps": z}
    summary = {
        "imu": {"name": "IMU"},
        "gnss": {"name": "GPS"},
        "gaps": [
            {"series": "IMU", "start_s": gap[0], "end_s": gap[1]},
            {"series": "GPS", "start_s": gap[0] + 0.1, "end_s": gap[1] + 0.1},
        ],
        "segments": [
            {"start_s": 0.0, "stationary_start": True},
            {"start_s": gap[1], "stationary_start": speed_after < 0.5},
        ],
        "skipped_segments": [],
    }
    return FlightOutputs(Path("x"), traj, traj, {}, {}, summary)


def test_pause_between_flights_is_a_note():
    c = C.recording_gaps(_outputs(0.1, 0.1))
    assert c.status == C.PASS and c.reason == ""
    assert "logging pause 30.0 s at 100.0 s" in c.value
    assert c.data["pauses"] == [[100.0, 130.0]] and c.data["imu"] == [] and c.data["gnss"] == []


def test_gap_in_flight_fails_and_names_why():
    c = C.recording_gaps(_outputs(4.0, 0.1))
    assert c.status == C.FAIL
    assert "IMU gap 30.0 s > 2 s in flight" in c.reason
    assert "GNSS gap 30.0 s > 10 s" in c.reason
    assert c.data["pauses"] == []


def test_gap_lengths_with_the_precision_of_the_rule():
    assert C.fmt_vs(2.02, 2.0) == "2.02"
    assert C.fmt_vs(2.0, 2.0) == "2.0"
    assert C.fmt_vs(1.96, 2.0) == "1.96"
    assert C.fmt_vs(22.24, 2.0) == "22.2"
    c = C.recording_gaps(_outputs(4.0, 0.1, gap=(100.0, 102.02)))
    assert c.status == C.FAIL and "longest 2.02 s" in c.value
    assert "IMU gap 2.02 s > 2 s" in c.reason


def _yaw_sd(sd_deg: float) -> FlightOutputs:
    t = np.arange(0.0, 60.0, 0.1)
    traj = {"time_s": t, "sd_yaw_deg": np.linspace(sd_deg / 2, sd_deg, t.size)}
    return FlightOutputs(Path("x"), traj, traj, {}, {}, {})


def test_unobserved_heading_warns_and_only_a_heading_beyond_the_linear_range_fails():
    assert C.heading_uncertainty(_yaw_sd(1.5)).status == C.PASS
    hover = C.heading_uncertainty(_yaw_sd(8.6))  # the PX4 hover's p95 without aiding
    assert hover.status == C.WARN and hover.reason == ""
    assert "did not observe" in hover.detail and "position and velocity" in hover.detail
    lost = C.heading_uncertainty(_yaw_sd(20.0))
    assert lost.status == C.FAIL
    assert lost.reason == f"p95 heading sd {lost.data['p95']:.2f} deg > 15 deg"


def _nis(rms: float, noise_from: str) -> FlightOutputs:
    """Accepted GNSS position innovations whose normalised RMS is ``rms``."""
    n = 100
    z = np.where(np.arange(n) % 2 == 0, rms, -rms)
    inn = {
        "source": np.full(3 * n, "gnss_pos"),
        "component": np.repeat(["pn", "pe", "pd"], n),
        "normalised": np.tile(z, 3),
        "accepted": np.ones(3 * n, bool),
    }
    summary = {"gnss": {"noise_from": noise_from}}
    return FlightOutputs(Path("x"), {}, {}, {}, inn, summary)


def test_pessimism_on_receiver_accuracies_warns_and_over_confidence_fails():
    c, vel = C.innovation_consistency(_nis(0.1, "receiver accuracy fields"))
    assert vel.key == "nis_gnss_vel" and vel.status == C.NA  # no velocity updates here
    assert c.status == C.WARN and c.reason == ""
    assert "slowly varying errors" in c.detail
    c = C.innovation_consistency(_nis(0.1, "config"))[0]  # a config's noise set too high
    assert c.status == C.FAIL and c.reason.endswith(": pessimistic")
    c = C.innovation_consistency(_nis(3.0, "receiver accuracy fields"))[0]
    assert c.status == C.FAIL and "pn RMS 3.00 outside 0.3-2.5" in c.reason


def _timeline(n: int) -> dict:
    t0 = 30.0 * np.arange(n)
    return {"t_start": t0, "t_end": t0 + 30.0, "unobservable": np.ones(n, bool), "t_last": 30.0 * n}


def test_a_heading_aid_observes_what_acceleration_does_not():
    """A hover of 8 windows without acceleration change: unobservable for 240 s without aid;
    a magnetometer accepted in the first 5 windows leaves the last 3 (90 s); rejected or
    other updates do not count."""
    obs = _timeline(8)
    plain = C.unobservable_spans(obs, 240.0)
    assert plain.status == C.WARN and plain.data["longest_s"] == 240.0
    t = np.array([5.0, 35.0, 65.0, 95.0, 125.0, 155.0, 185.0, 215.0])
    inn = {
        "time_s": np.concatenate([t, t]),
        "source": np.array(["mag"] * 5 + ["gnss_pos"] * 3 + ["gnss_pos"] * 5 + ["mag"] * 3),
        "accepted": np.array([1] * 8 + [1] * 5 + [0] * 3),
    }
    c = C.unobservable_spans(obs, 240.0, inn)
    assert c.status == C.WARN and c.data["spans"] == [(150.0, 240.0)]
    assert "5 window(s) without acceleration change aided by magnetometer" in c.value
    inn["accepted"][-3:] = 1  # the last three magnetometer updates accepted: all observed
    c = C.unobservable_spans(obs, 240.0, inn)
    assert c.status == C.PASS and c.data["longest_s"] == 0.0 and "magnetometer" in c.detail


def _updates(refused: int) -> FlightOutputs:
    inn = {"source": np.zeros(0, str), "component": np.zeros(0, str), "accepted": np.zeros(0, bool)}
    summary = {
        "updates": {
            "gnss_pos": {"used": 1000, "rejected": 0},
            "gnss_vel": {"used": 1000 - refused, "rejected": 0},
        },
        "gnss": {"velocity_refused": refused, "position_jumped": 0},
    }
    return FlightOutputs(Path("x"), {}, {}, {}, inn, summary)


def test_velocity_fixes_refused_before_the_filter_count_as_rejected():
    c = C.rejected_fraction(_updates(0))
    assert c.status == C.PASS and "refused" not in c.detail
    c = C.rejected_fraction(_updates(80))  # 8 % of the velocity fixes: no attitude allows them
    assert c.status == C.FAIL and "velocity 8.0 % rejected > 5 %" in c.reason
    assert c.value.endswith("velocity 80/1000 (8.0 %)")
    assert "80 of the velocity fixes counted were refused before the filter" in c.detail


def test_position_fixes_that_jumped_are_named_among_the_rejected():
    out = _updates(0)
    out.summary["updates"]["gnss_pos"] = {"used": 500, "rejected": 500}
    out.summary["gnss"]["position_jumped"] = 350
    c = C.rejected_fraction(out)
    assert c.status == C.FAIL and "position 50.0 % rejected > 5 %" in c.reason
    assert "350 of the position fixes rejected jumped" in c.detail

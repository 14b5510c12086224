"""Pass / warn / fail verdicts on a processed flight, in the spirit of PX4's post-flight EKF
analysis (``ecl_ekf``): each check measures one thing a navigation engineer looks at, against
thresholds written here once (the README explains each, and what to do when it fails).

Pure numpy: no figures. A check whose data are absent is ``n/a`` (shown, never counted).
The overall verdict is the worst of the others.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..nav.gates import HEADING_AIDS
from ..types import ImuHealth
from .data import FlightOutputs

PASS, WARN, FAIL, NA = "pass", "warn", "fail", "n/a"
_RANK = {NA: -1, PASS: 0, WARN: 1, FAIL: 2}

# -- thresholds (the README's verdict section quotes these) --------------------------------
#: RMS of the normalised innovations of accepted updates, per component: 1 when consistent.
NIS_PASS = (0.5, 1.5)
NIS_WARN = (0.3, 2.5)
#: zero-velocity updates are a pseudo-measurement whose noise is set wide on purpose (rest
#: detection is imperfect, a parked drone still shakes): only their upper bound counts
ZUPT_PASS = (0.0, NIS_PASS[1])
ZUPT_WARN = (0.0, NIS_WARN[1])
#: fewer accepted updates of a component than this: no verdict on it
NIS_MIN_SAMPLES = 20
#: rejected fraction of GNSS position and velocity epochs (the gate's false-alarm rate is 1e-4)
REJECT_PASS = 0.01
REJECT_WARN = 0.05
#: covariance resets (re-anchoring on GNSS after 10 s of rejected fixes)
RESETS_PASS = 0
RESETS_WARN = 2
#: smoothed heading sd (1 sigma), deg, at the 95th percentile of the flight; 5 deg is the prior
#: an onboard heading gets at alignment: a heading no better than that was not estimated. That
#: is a warning about the heading, not a failure of the run: a heading the flight does not
#: observe (a hover, no magnetometer aiding) is one the GNSS fixes are insensitive to, so the
#: position and velocity are not hurt by it, and an honest wide sd is the right answer. The
#: run fails only where the sd leaves the range the small-angle error model is linearised in:
#: 15 deg, the widest prior an alignment starts from (a magnetometer heading; 3 sigma 45 deg)
YAW_SD_PASS_DEG = 2.0
YAW_SD_WARN_DEG = 5.0
YAW_SD_FAIL_DEG = 15.0
YAW_SD_PERCENTILE = 95.0
#: longest run of windows where the heading is unobservable, s (no fail: it is the flight's
#: nature, and the heading-uncertainty check judges the consequence)
UNOBS_SPAN_PASS_S = 60.0
#: recording gaps: IMU gaps split the flight into separately aligned segments
IMU_GAP_WARN_S = 2.0
GNSS_GAP_PASS_S = 2.0
GNSS_GAP_WARN_S = 10.0
SKIPPED_WARN_FRACTION = 0.10
#: a logging pause between two flights: an IMU gap with the vehicle at rest at both
#: ends (smoothed speed under PAUSE_REST_MPS over PAUSE_REST_S before and after, or the next
#: segment aligned at rest) is a note, not a gap in a flight
PAUSE_REST_MPS = 0.5
PAUSE_REST_S = 2.0
#: vibration (ArduPilot VIBE, m/s^2): the ArduPilot wiki's "normally acceptable" / "problems";
#: judged on the 99th percentile of the worst axis so one landing spike does not decide
VIBE_PASS = 30.0
VIBE_WARN = 60.0
VIBE_PERCENTILE = 99.0
#: accelerometer clipping events over the log (any is a warning)
CLIP_WARN = 100
#: smoothed sd may exceed forward sd by this (relative, absolute in the column's unit) before
#: it counts: interpolation between filter epochs
FWD_REL_TOL = 0.01
FWD_ABS_TOL = 1e-3
FWD_WARN_FRACTION = 0.01

SD_COLUMNS = (
    "sd_n_m",
    "sd_e_m",
    "sd_d_m",
    "sd_vn_mps",
    "sd_ve_mps",
    "sd_vd_mps",
    "sd_roll_deg",
    "sd_pitch_deg",
    "sd_yaw_deg",
)
#: innovation groups: source name -> (title, components)
GROUPS = {
    "gnss_pos": ("GNSS position", ("pn", "pe", "pd")),
    "gnss_vel": ("GNSS velocity", ("vn", "ve", "vd")),
    "zupt": ("zero-velocity updates", ("zvn", "zve", "zvd")),
}


@dataclass
class Check:
    """One verdict: ``status`` in pass / warn / fail / n/a, ``value`` the measured numbers in
    a few words, ``detail`` what they mean for this flight, ``criterion`` the thresholds."""

    key: str
    title: str
    status: str
    value: str
    detail: str
    criterion: str
    data: dict[str, Any] = field(default_factory=dict)
    #: for a fail, what crossed which threshold, in a few words
    reason: str = ""


def fmt_vs(x: float, limit: float, unit: str = "", min_nd: int = 1) -> str:
    """``x`` with the decimals it needs to show which side of ``limit`` it is on (a 2.02 s gap
    against a 2 s rule is 2.02 s, not 2.0 s); at least one, at most four decimals."""
    for nd in range(min_nd, max(min_nd, 4) + 1):
        txt = f"{x:.{nd}f}"
        v = float(txt)
        if (v > limit) == (x > limit) and (v == limit) == (x == limit):
            break
    return txt + (f" {unit}" if unit else "")


def _pct(f: float) -> str:
    return f"{100 * f:.1f} %" if f >= 0.01 or f == 0 else f"{100 * f:.2f} %"


def worst(statuses) -> str:
    statuses = [s for s in statuses if s != NA]
    return max(statuses, key=_RANK.__getitem__) if statuses else NA


def _band(x: float, pass_band: tuple[float, float], warn_band: tuple[float, float]) -> str:
    if pass_band[0] <= x <= pass_band[1]:
        return PASS
    if warn_band[0] <= x <= warn_band[1]:
        return WARN
    return FAIL


def _upper(x: float, pass_max: float, warn_max: float) -> str:
    return PASS if x <= pass_max else WARN if x <= warn_max else FAIL


def innovation_consistency(out: FlightOutputs) -> list[Check]:
    """Per group: the RMS of each component's normalised innovations (accepted updates)."""
    inn = out.innovations
    checks = []
    crit = (
        f"RMS of normalised innovations per component: pass {NIS_PASS[0]}-{NIS_PASS[1]}, "
        f"warn {NIS_WARN[0]}-{NIS_WARN[1]}, else fail (at least {NIS_MIN_SAMPLES} updates)"
    )
    crit_z = (
        f"RMS of normalised innovations per component: pass <= {ZUPT_PASS[1]}, warn <= "
        f"{ZUPT_WARN[1]}, else fail (a pseudo-measurement with deliberately wide noise: "
        "no lower bound)"
    )
    for src, (title, comps) in GROUPS.items():
        sel_src = inn["source"] == src
        if src == "zupt" and not sel_src.any():
            continue  # no rest detected: nothing to say
        bands = (ZUPT_PASS, ZUPT_WARN) if src == "zupt" else (NIS_PASS, NIS_WARN)
        rms, stat = _component_rms(inn, sel_src, comps, bands)
        learned = _learned_low(out, src, rms, bands[1][0])
        for c in learned:
            stat[c] = WARN  # pessimistic on receiver accuracies or learned noise: conservative
        status = worst(stat.values())
        if not rms:
            checks.append(
                Check(
                    f"nis_{src}",
                    f"Innovation consistency: {title}",
                    NA,
                    "too few updates",
                    f"fewer than {NIS_MIN_SAMPLES} accepted {title} updates per component",
                    crit,
                )
            )
            continue
        value = ", ".join(f"{c} {v:.2f}" for c, v in rms.items())
        checks.append(
            Check(
                f"nis_{src}",
                f"Innovation consistency: {title}",
                status,
                value,
                _nis_detail(src, status, rms, bands, learned),
                crit_z if src == "zupt" else crit,
                {"rms": rms},
                _nis_reason(rms, stat, bands),
            )
        )
    return checks


def _component_rms(inn, sel_src, comps, bands) -> tuple[dict[str, float], dict[str, str]]:
    """The RMS of the accepted normalised innovations of each component with enough of
    them, and its band."""
    rms: dict[str, float] = {}
    stat: dict[str, str] = {}
    for c in comps:
        z = inn["normalised"][sel_src & (inn["component"] == c) & inn["accepted"]]
        z = z[np.isfinite(z)]
        if z.size >= NIS_MIN_SAMPLES:
            rms[c] = float(np.sqrt(np.mean(z**2)))
            stat[c] = _band(rms[c], *bands)
    return rms, stat


def _nis_detail(src: str, status: str, rms: dict[str, float], bands, learned: list[str]) -> str:
    """What the innovations' RMS says about the filter."""
    if status == PASS:
        if src == "zupt":
            return (
                "the vehicle was at rest where the rest detector said so (the "
                "updates' noise is wide on purpose)"
            )
        return (
            "the innovations are as large as the filter predicts: its covariance "
            "and the measurement noise agree with the data"
        )
    hi = [c for c, v in rms.items() if v > bands[0][1]]
    lo = [c for c, v in rms.items() if v < bands[0][0]]
    parts = []
    if hi:
        parts.append(
            f"{', '.join(hi)} larger than predicted: the filter is "
            "over-confident (noise set too low, unmodelled errors, a wrong "
            "lever arm or latency)"
        )
    if lo:
        parts.append(
            f"{', '.join(lo)} smaller than predicted: the filter is "
            "pessimistic (noise set too high; its sigmas are too large)"
        )
    detail = "; ".join(parts)
    if learned:
        detail += (
            f" ({', '.join(learned)}: the receiver's accuracies, or the noise learned "
            "from them within bounds and floors, hold slowly varying errors the "
            "fix-to-fix innovations cannot see: a warning, not a failure)"
        )
    return detail


def _nis_reason(rms: dict[str, float], stat: dict[str, str], bands) -> str:
    """The failing components against the warn band, and which way they fail."""

    def lim(v: float) -> float:
        return bands[1][1] if v > bands[1][1] else bands[1][0]

    reason = "; ".join(
        f"{c} RMS {fmt_vs(v, lim(v), min_nd=2)} outside {bands[1][0]:g}-{bands[1][1]:g}"
        for c, v in rms.items()
        if stat[c] == FAIL
    )
    if reason:
        reason += (
            ": over-confident"
            if any(rms[c] > bands[1][1] for c in rms if stat[c] == FAIL)
            else ": pessimistic"
        )
    return reason


def _learned_low(out: FlightOutputs, src: str, rms: dict[str, float], low: float) -> list[str]:
    """The GNSS components of ``src`` whose RMS is below ``low`` although their noise was
    learned (the scale reached its lower bound, or the accuracy floors keep the sds above a
    simulator's perfect fixes) or comes from the receiver's own accuracy fields. Those
    (hAcc, vAcc, sAcc) state the receiver's whole error, its slowly varying part
    (multipath, atmosphere) included, which fix-to-fix innovations cannot see: the inertial
    solution follows it. Too small an RMS then says the sds are conservative by
    construction, not that the run went wrong: a warning. Over-confidence still fails."""
    s = out.summary or {}
    source = (s.get("gnss_noise_scale") or {}).get("source") or {}
    receiver = (s.get("gnss") or {}).get("noise_from") == "receiver accuracy fields"
    if src not in ("gnss_pos", "gnss_vel"):
        return []
    return [c for c, v in rms.items() if v < low and (receiver or source.get(c) == "learned")]


def rejected_fraction(out: FlightOutputs) -> Check:
    upd = dict(out.summary.get("updates", {}))
    ep = out.summary.get("epochs", {})
    if "gnss_pos" not in upd and ep.get("gnss_position"):
        upd["gnss_pos"] = {"used": ep.get("used", 0), "rejected": ep.get("rejected", 0)}
    crit = (
        f"rejected GNSS epochs: pass <= {100 * REJECT_PASS:g} %, warn <= "
        f"{100 * REJECT_WARN:g} %, else fail (chi-square gate, false alarms 0.01 %)"
    )
    frac: dict[str, float] = {}
    counts: dict[str, tuple[int, int]] = {}
    refused = int((out.summary.get("gnss") or {}).get("velocity_refused", 0))
    jumped = int((out.summary.get("gnss") or {}).get("position_jumped", 0))
    for src in ("gnss_pos", "gnss_vel"):
        c = upd.get(src)
        if c is None:
            continue
        # velocity fixes refused before the filter (a change no attitude allows) count too
        r = int(c.get("rejected", 0)) + (refused if src == "gnss_vel" else 0)
        n = int(c.get("used", 0)) + r
        if n:
            frac[src] = r / n
            counts[src] = (r, n)
    if not frac:
        return Check(
            "rejected",
            "Rejected GNSS epochs",
            NA,
            "no GNSS updates",
            "the summary counts no GNSS updates",
            crit,
        )
    status = worst(_upper(f, REJECT_PASS, REJECT_WARN) for f in frac.values())
    names = {"gnss_pos": "position", "gnss_vel": "velocity"}
    value = "; ".join(
        f"{names[s]} {counts[s][0]}/{counts[s][1]} ({_pct(f)})" for s, f in frac.items()
    )
    z = out.innovations
    zr = int(np.sum((z["source"] == "zupt") & ~z["accepted"] & (z["component"] == "zvn")))
    if status == PASS:
        detail = "GNSS and the inertial solution agree almost everywhere"
    else:
        detail = (
            "fixes the gate refused as inconsistent with the inertial solution: GNSS "
            "glitches (multipath, few satellites), or the inertial solution drifting "
            "(bad alignment, wrong sensor model); the innovation figure shows when"
        )
    if jumped:
        detail += (
            f"; {jumped} of the position fixes rejected jumped: their step from the previous "
            "fix disagrees with the receiver's own velocities"
        )
    if refused:
        detail += (
            f"; {refused} of the velocity fixes counted were refused before the filter: "
            "their change from both neighbours exceeds what any attitude allows"
        )
    if zr:
        detail += f"; {zr} zero-velocity updates were also rejected"
    reason = "; ".join(
        f"{names[s]} {_pct(f)} rejected > {100 * REJECT_WARN:g} %"
        for s, f in frac.items()
        if f > REJECT_WARN
    )
    return Check(
        "rejected",
        "Rejected GNSS epochs",
        status,
        value,
        detail,
        crit,
        {"fraction": frac, "zupt_rejected": zr},
        reason,
    )


def resets(out: FlightOutputs) -> Check:
    n = int(out.summary.get("epochs", {}).get("resets", 0))
    crit = f"resets: pass {RESETS_PASS}, warn <= {RESETS_WARN}, else fail"
    status = PASS if n <= RESETS_PASS else WARN if n <= RESETS_WARN else FAIL
    detail = (
        "none"
        if n == 0
        else "after 10 s of rejected fixes the filter re-anchored on GNSS by inflating its "
        "position and velocity covariance: the solution jumped there"
    )
    return Check(
        "resets",
        "Covariance resets",
        status,
        str(n),
        detail,
        crit,
        {"resets": n},
        f"{n} resets > {RESETS_WARN}" if status == FAIL else "",
    )


def heading_uncertainty(out: FlightOutputs) -> Check:
    sd = out.trajectory["sd_yaw_deg"]
    sd = sd[np.isfinite(sd)]
    crit = (
        f"smoothed heading sd, {YAW_SD_PERCENTILE:g}th percentile: pass <= "
        f"{YAW_SD_PASS_DEG:g} deg, warn <= {YAW_SD_FAIL_DEG:g} deg (the error model's linear "
        "range), else fail"
    )
    if not sd.size:
        return Check("heading_sd", "Heading uncertainty", NA, "no heading sd", "", crit)
    p = float(np.percentile(sd, YAW_SD_PERCENTILE))
    status = _upper(p, YAW_SD_PASS_DEG, YAW_SD_FAIL_DEG)
    value = f"median {np.median(sd):.2f} deg, p{YAW_SD_PERCENTILE:g} {p:.2f}, max {sd.max():.2f}"
    detail = {
        PASS: "the heading was estimated well",
        WARN: "the heading is known only to a few degrees: little horizontal "
        "acceleration, or an uncertain start"
        if p <= YAW_SD_WARN_DEG
        else "the heading is no better known than at alignment: the flight did not observe "
        "it (hover, straight flight at constant speed) and nothing else held it; position "
        "and velocity do not depend on it there, the yaw output does (its sd says how much)",
        FAIL: "the heading sd left the range the error model is linearised in: the whole "
        "solution is suspect once the vehicle accelerates",
    }[status]
    return Check(
        "heading_sd",
        "Heading uncertainty",
        status,
        value,
        detail,
        crit,
        {"p95": p},
        f"p{YAW_SD_PERCENTILE:g} heading sd {fmt_vs(p, YAW_SD_FAIL_DEG, min_nd=2)} deg > "
        f"{YAW_SD_FAIL_DEG:g} deg"
        if status == FAIL
        else "",
    )


def _aided_windows(obs: dict[str, Any], inn: Any) -> tuple[np.ndarray, list[str]]:
    """Per window of the timeline: an accepted update of a heading aid (magnetometer, a ground
    vehicle's motion or odometry: :data:`sinsnav.nav.gates.HEADING_AIDS`) falls inside it;
    and the aids seen. Horizontal acceleration is not all that observes heading."""
    t0, t1 = np.asarray(obs["t_start"], float), np.asarray(obs["t_end"], float)
    if inn is None or not len(inn["source"]):
        return np.zeros(t0.size, bool), []
    src = np.asarray(inn["source"]).astype(str)
    sel = np.isin(src, list(HEADING_AIDS)) & (np.asarray(inn["accepted"]) > 0)
    t = np.sort(np.asarray(inn["time_s"], float)[sel])
    aids = [HEADING_AIDS[k] for k in HEADING_AIDS if np.any(src[sel] == k)]
    inside = np.searchsorted(t, t1, "right") > np.searchsorted(t, t0, "left")
    return inside, aids


def unobservable_spans(obs: dict[str, Any] | None, duration_s: float, inn: Any = None) -> Check:
    """The longest run of windows where nothing observes the heading: no horizontal
    acceleration change (``obs``) and no accepted update of a heading aid (``inn``, the
    innovation table)."""
    crit = (
        f"longest run of heading-unobservable windows (no horizontal acceleration change and "
        f"no heading aid): pass <= {UNOBS_SPAN_PASS_S:g} s, else warn"
    )
    if obs is None:
        return Check(
            "unobservable",
            "Unobservable heading spans",
            NA,
            "not computed",
            "the observability analysis could not run",
            crit,
        )
    t0, t1 = obs["t_start"], obs["t_end"]
    aided, aids = _aided_windows(obs, inn)
    un = np.asarray(obs["unobservable"], bool) & ~aided
    spans = []
    k = 0
    while k < un.size:
        if un[k]:
            j = k
            while j + 1 < un.size and un[j + 1]:
                j += 1
            spans.append((float(t0[k]), float(min(t1[j], obs["t_last"]))))
            k = j + 1
        else:
            k += 1
    total = sum(b - a for a, b in spans)
    longest = max((b - a for a, b in spans), default=0.0)
    status = PASS if longest <= UNOBS_SPAN_PASS_S else WARN
    value = (
        f"longest {longest:.0f} s; {total:.0f} s of {duration_s:.0f} s "
        f"({100 * total / duration_s if duration_s else 0:.0f} %)"
    )
    n_aided = int(np.sum(np.asarray(obs["unobservable"], bool) & aided))
    if n_aided:
        value += f"; {n_aided} window(s) without acceleration change aided by " + ", ".join(aids)
    detail = (
        "the heading was observable most of the time"
        + (f" (acceleration changes, {', '.join(aids)})" if aids else "")
        if status == PASS
        else "long stretches without horizontal acceleration change: the heading drifted "
        "with the vertical gyro there (where the heading network, process --nn, applies)"
    )
    return Check(
        "unobservable",
        "Unobservable heading spans",
        status,
        value,
        detail,
        crit,
        {"spans": spans, "longest_s": longest, "method": obs.get("method", "")},
    )


def _at_rest(out: FlightOutputs, t0: float, t1: float) -> bool | None:
    """Smoothed speed under PAUSE_REST_MPS throughout [t0, t1]; None without samples there."""
    tr = out.trajectory
    sel = (tr["time_s"] >= t0) & (tr["time_s"] <= t1)
    if not sel.any():
        return None
    spd = np.sqrt(tr["vn_mps"][sel] ** 2 + tr["ve_mps"][sel] ** 2 + tr["vd_mps"][sel] ** 2)
    spd = spd[np.isfinite(spd)]
    return bool(spd.size) and bool(np.all(spd < PAUSE_REST_MPS))


def _is_pause(out: FlightOutputs, g0: float, g1: float) -> bool:
    """An IMU gap between two flights: at rest before it and after it (the smoothed speed,
    or the next segment's alignment at rest)."""
    before = _at_rest(out, g0 - PAUSE_REST_S, g0)
    after = _at_rest(out, g1, g1 + PAUSE_REST_S)
    if not after:
        nxt = [sg for sg in out.summary.get("segments", []) if sg.get("start_s", -1e18) >= g1]
        after = bool(nxt) and bool(min(nxt, key=lambda sg: sg["start_s"]).get("stationary_start"))
    return bool(before) and bool(after)


def recording_gaps(out: FlightOutputs) -> Check:
    s = out.summary
    imu_name = s.get("imu", {}).get("name")
    gnss_name = s.get("gnss", {}).get("name")
    gaps = s.get("gaps", [])
    crit = (
        f"IMU gaps: pass none, warn each <= {IMU_GAP_WARN_S:g} s; GNSS gaps: pass <= "
        f"{GNSS_GAP_PASS_S:g} s, warn <= {GNSS_GAP_WARN_S:g} s; unprocessed stretches: warn "
        f"<= {100 * SKIPPED_WARN_FRACTION:g} % of the log; else fail; a logging pause "
        f"between flights (at rest, speed < {PAUSE_REST_MPS:g} m/s, {PAUSE_REST_S:g} s "
        "before and after) is a note"
    )
    imu_g = [(g["start_s"], g["end_s"]) for g in gaps if g["series"] == imu_name]
    pauses = [(a, b) for a, b in imu_g if _is_pause(out, a, b)]
    imu = [b - a for a, b in imu_g if (a, b) not in pauses]

    def in_pause(a: float, b: float) -> bool:
        return any(a < pb + PAUSE_REST_S and b > pa - PAUSE_REST_S for pa, pb in pauses)

    gn_g = [(g["start_s"], g["end_s"]) for g in gaps if g["series"] == gnss_name]
    gn = [b - a for a, b in gn_g if not in_pause(a, b)]
    # what is skipped during a pause (the vehicle at rest, between flights) is not lost flight
    skipped = sum(
        k["end_s"] - k["start_s"]
        for k in s.get("skipped_segments", [])
        if not in_pause(k["start_s"], k["end_s"])
    )
    span = out.duration_s + sum(k["end_s"] - k["start_s"] for k in s.get("skipped_segments", []))
    st = [PASS]
    reasons = []
    if imu:
        st.append(WARN if max(imu) <= IMU_GAP_WARN_S else FAIL)
        if max(imu) > IMU_GAP_WARN_S:
            reasons.append(
                f"IMU gap {fmt_vs(max(imu), IMU_GAP_WARN_S)} s > {IMU_GAP_WARN_S:g} s in flight"
            )
    if gn:
        st.append(_upper(max(gn), GNSS_GAP_PASS_S, GNSS_GAP_WARN_S))
        if max(gn) > GNSS_GAP_WARN_S:
            reasons.append(f"GNSS gap {fmt_vs(max(gn), GNSS_GAP_WARN_S)} s > {GNSS_GAP_WARN_S:g} s")
    if skipped:
        st.append(WARN if skipped <= SKIPPED_WARN_FRACTION * span else FAIL)
        if skipped > SKIPPED_WARN_FRACTION * span:
            reasons.append(
                f"unprocessed {skipped:.0f} s > {100 * SKIPPED_WARN_FRACTION:g} % of {span:.0f} s"
            )
    status = worst(st)

    def longest(x: list[float], rule: float) -> str:
        return fmt_vs(max(x), rule) if x else "0.0"

    gn_rule = GNSS_GAP_WARN_S if gn and max(gn) > GNSS_GAP_WARN_S else GNSS_GAP_PASS_S
    value = (
        f"IMU {len(imu)} (longest {longest(imu, IMU_GAP_WARN_S)} s), GNSS {len(gn)} "
        f"(longest {longest(gn, gn_rule)} s), unprocessed {skipped:.0f} s"
    )
    if pauses:
        value += "; " + ", ".join(f"logging pause {b - a:.1f} s at {a:.1f} s" for a, b in pauses)
    other = len(gaps) - len(imu_g) - len(gn_g)
    if status == PASS:
        detail = "the sensors used recorded without interruption"
        if pauses:
            detail = (
                "the log pauses with the vehicle at rest on both sides (between flights, "
                "or on the ground): each part is aligned on its own, nothing was lost "
                "in flight"
            )
    else:
        detail = (
            "an IMU gap splits the flight into separately aligned segments; over a GNSS "
            "gap the solution coasts on the inertial sensors and its sigmas grow"
        )
        if pauses:
            detail += f"; {len(pauses)} logging pause(s) between flights are not counted"
    if other:
        detail += f"; {other} gaps in sensors not used"
    return Check(
        "gaps",
        "Recording gaps",
        status,
        value,
        detail,
        crit,
        {"imu": imu, "gnss": gn, "skipped_s": skipped, "pauses": [list(p) for p in pauses]},
        "; ".join(reasons),
    )


def imu_health(health: ImuHealth | None, why_not: str = "") -> Check:
    crit = (
        f"vibration (VIBE, worst axis, p{VIBE_PERCENTILE:g}): pass <= {VIBE_PASS:g} m/s^2, "
        f"warn <= {VIBE_WARN:g}, else fail; clipping: pass 0, warn <= {CLIP_WARN}, else "
        "fail; IMU error counts: any is a warning"
    )
    if health is None or not health.available:
        return Check(
            "imu_health",
            "IMU vibration and clipping",
            NA,
            "not logged",
            why_not or "the log has no vibration, clipping or IMU error records",
            crit,
        )
    st = []
    parts = []
    vib = {}
    for k, v in health.vibe.items():
        if v.size:
            vib[k] = float(np.percentile(np.max(v, axis=1), VIBE_PERCENTILE))
    if vib:
        w = max(vib.values())
        st.append(_upper(w, VIBE_PASS, VIBE_WARN))
        parts.append("vibration " + ", ".join(f"{k} {x:.1f}" for k, x in vib.items()) + " m/s^2")
    if health.clip:
        c = sum(health.clip.values())
        st.append(PASS if c == 0 else WARN if c <= CLIP_WARN else FAIL)
        parts.append(
            f"clipping {c}"
            + (" (" + ", ".join(f"{k} {n}" for k, n in health.clip.items()) + ")" if c else "")
        )
    if health.errors:
        e = sum(g + a for g, a in health.errors.values())
        st.append(PASS if e == 0 else WARN)
        parts.append(f"IMU errors {e}")
    status = worst(st)
    detail = {
        PASS: "the accelerometers worked within their range and the vibration is low",
        WARN: "vibration or clipping degrades the inertial solution: check the IMU "
        "mounting, the propellers' balance, hard landings",
        FAIL: "the accelerometers saturated or vibrate badly: the inertial solution is "
        "unreliable in those stretches",
        NA: "",
    }[status]
    if status == PASS and not vib:  # counters only (PX4): no vibration was judged
        detail = (
            "the IMU logged no clipping and no errors; its vibration is not judged (the log "
            "has no VIBE record)"
        )
    reasons = []
    if vib and max(vib.values()) > VIBE_WARN:
        reasons.append(
            f"vibration p{VIBE_PERCENTILE:g} {fmt_vs(max(vib.values()), VIBE_WARN)} "
            f"m/s^2 > {VIBE_WARN:g}"
        )
    if health.clip and sum(health.clip.values()) > CLIP_WARN:
        reasons.append(f"{sum(health.clip.values())} clipping events > {CLIP_WARN}")
    return Check(
        "imu_health",
        "IMU vibration and clipping",
        status,
        "; ".join(parts),
        detail,
        crit,
        {"vibe_p99": vib, "clip": health.clip, "errors": health.errors},
        "; ".join(reasons),
    )


ATT_COMPARABLE_DEG = 2.0  # forward and smoothed attitudes this close: Euler sigmas comparable
PITCH_COMPARABLE_DEG = 60.0


def forward_vs_smoothed(out: FlightOutputs) -> Check:
    crit = (
        f"smoothed sd <= forward sd at every output time (tolerance {100 * FWD_REL_TOL:g} % "
        f"+ {FWD_ABS_TOL:g}; attitude sigmas where both attitudes agree within "
        f"{ATT_COMPARABLE_DEG:g} deg and |pitch| <= {PITCH_COMPARABLE_DEG:g} deg): pass "
        f"everywhere, warn <= {100 * FWD_WARN_FRACTION:g} % of samples, else fail"
    )
    bad = np.zeros(out.trajectory["time_s"].size, bool)
    worst_col, worst_ratio, worst_t = "", 1.0, 0.0
    # Euler-angle sigmas are the attitude covariance seen through each solution's own
    # attitude; where the two attitudes differ, or near pitch +-90 deg, they are not
    # comparable (the covariance itself still obeys smoothed <= forward).
    tr, fw = out.trajectory, out.forward
    same_att = np.ones(tr["time_s"].size, bool)
    for a in ("roll_deg", "pitch_deg", "yaw_deg"):
        if a in tr and a in fw:
            same_att &= np.abs((tr[a] - fw[a] + 180.0) % 360.0 - 180.0) <= ATT_COMPARABLE_DEG
    if "pitch_deg" in tr:
        same_att &= np.abs(tr["pitch_deg"]) <= PITCH_COMPARABLE_DEG
    for c in SD_COLUMNS:
        s, f = out.trajectory[c], out.forward[c]
        ok = np.isfinite(s) & np.isfinite(f)
        if c in ("sd_roll_deg", "sd_pitch_deg", "sd_yaw_deg"):
            ok &= same_att
        b = ok & (s > f * (1 + FWD_REL_TOL) + FWD_ABS_TOL)
        bad |= b
        if b.any():
            r = np.where(b, s / np.maximum(f, 1e-12), 0.0)
            i = int(np.argmax(r))
            if r[i] > worst_ratio:
                worst_col, worst_ratio, worst_t = c, float(r[i]), float(out.trajectory["time_s"][i])
    frac = float(bad.mean()) if bad.size else 0.0
    status = PASS if frac == 0 else WARN if frac <= FWD_WARN_FRACTION else FAIL
    if status == PASS:
        value = "smoothed <= forward everywhere"
        detail = "the smoother only added information, as it must"
    else:
        value = (
            f"{int(bad.sum())} of {bad.size} samples ({100 * frac:.2g} %); worst "
            f"{worst_col} {worst_ratio:.2f}x forward at t={worst_t:.1f} s"
        )
        detail = (
            "a smoothed covariance larger than the filtered one is impossible for a "
            "correct RTS smoother: an estimator defect (report it with this log)"
        )
    return Check(
        "fwd_smo",
        "Forward vs smoothed consistency",
        status,
        value,
        detail,
        crit,
        {"fraction": frac},
        f"smoothed sd above forward at {100 * frac:.2g} % of samples > "
        f"{100 * FWD_WARN_FRACTION:g} %"
        if status == FAIL
        else "",
    )


def run_checks(
    out: FlightOutputs, obs: dict[str, Any] | None, health: ImuHealth | None, health_note: str = ""
) -> list[Check]:
    """All checks, in the order the report shows them. Every fail names its reason."""
    checks = [
        *innovation_consistency(out),
        rejected_fraction(out),
        resets(out),
        heading_uncertainty(out),
        unobservable_spans(obs, out.duration_s, out.innovations),
        recording_gaps(out),
        imu_health(health, health_note),
        forward_vs_smoothed(out),
    ]
    for c in checks:
        if c.status == FAIL and not c.reason:
            c.reason = c.value  # what was measured, at least
    return checks

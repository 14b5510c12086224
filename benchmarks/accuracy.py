"""Accuracy on seeded simulated flights with truth: smoothed and forward RMS against truth,
consistency (share of epochs with the true error inside 1 and 3 sd) and normalised-innovation
RMS. Run:  python benchmarks/accuracy.py paper:1 mems:1 gnss-correlated:1 ...
"""

from __future__ import annotations

import sys

import numpy as np

from sinsnav.config import resolve
from sinsnav.pipeline import process_stream
from sinsnav.sim import simulate_flight
from sinsnav.sim.evaluate import solution_errors as errors


def main(cases: list[str]) -> None:
    print(
        "| flight | solution | N m | E m | D m | vN m/s | vE m/s | vD m/s | roll deg | pitch deg "
        "| yaw arcmin | in 1 sd (pos/vel/att) | NIS rms pos / vel |"
    )
    print("|---" * 13 + "|")
    for case in cases:
        name, seed = case.split(":")
        res = simulate_flight(name, int(seed))
        r = process_stream(res.stream, resolve(res.config))
        nis = r.summary["nis_rms"]
        for label, sol in (("forward", r.forward), ("smoothed", r.smoothed)):
            e, ev, ea = errors(sol, res.truth)
            rms = [np.sqrt(np.mean(x**2, 0)) for x in (e, ev, ea)]
            w1 = [
                float(np.mean(np.abs(x) / s < 1))
                for x, s in ((e, sol.sd_pos), (ev, sol.sd_vel), (ea, sol.sd_rpy_deg))
            ]
            print(
                f"| {case} | {label} | "
                + " | ".join(f"{v:.3f}" for v in rms[0])
                + " | "
                + " | ".join(f"{v:.4f}" for v in rms[1])
                + f" | {rms[2][0]:.3f} | "
                f"{rms[2][1]:.3f} | {rms[2][2] * 60:.1f} | "
                + "/".join(f"{v:.2f}" for v in w1)
                + " | "
                + f"{max(nis[c] for c in ('pn', 'pe', 'pd')):.2f} / "
                f"{max(nis[c] for c in ('vn', 've', 'vd')):.2f} |"
            )


if __name__ == "__main__":
    main(sys.argv[1:] or ["paper:1", "mems:1", "gnss-correlated:1"])

"""RMS of the normalised GNSS position and velocity innovations per component on real logs
(issue 12: 0.7-1.3 when the noise is right), after the passes, with the figure on the
receiver's own accuracies and the learned scale beside it (``--passes 2``: the noise learned,
:mod:`sinsnav.nav.gnss_noise`; one pass uses the receiver's accuracies). Run:
    python benchmarks/innovations.py [--passes N] [LOG_OR_FOLDER ...]   (default ../shared/logs)
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

from sinsnav.errors import SinsnavError
from sinsnav.options import ProcessOptions
from sinsnav.pipeline import process_stream, resolve_config
from sinsnav.readers import read_log

COMPS = ("pn", "pe", "pd", "vn", "ve", "vd")
SUFFIXES = {".bin", ".ulg", ".bag", ".mcap"}


def logs(args: list[str]) -> list[Path]:
    roots = [Path(a) for a in args] or [Path(__file__).parents[1] / ".." / "shared" / "logs"]
    out = []
    for r in roots:
        out += (
            [r] if r.is_file() else sorted(p for p in r.rglob("*") if p.suffix.lower() in SUFFIXES)
        )
    return out


def fmt(d: dict, c: str) -> str:
    v = d.get(c)
    return "-" if v is None else f"{v:.2f}"


def main(args: list[str]) -> None:
    passes = 1
    if args[:1] == ["--passes"]:
        passes, args = int(args[1]), args[2:]
    print("| log | after passes: " + " / ".join(COMPS) + " | first pass | learned scale |")
    print("|---|---|---|---|")
    for p in logs(args):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                stream = read_log(p)
                r = process_stream(stream, resolve_config(stream), ProcessOptions(passes=passes))
        except SinsnavError as err:
            print(f"| {p.name} | no trajectory: {err} | | |")
            continue
        nis = r.summary["nis_rms"]
        g = r.summary.get("gnss_noise_scale", {})
        print(
            f"| {p.name} | "
            + " / ".join(fmt(nis, c) for c in COMPS)
            + " | "
            + " / ".join(fmt(g.get("raw_nis_rms", {}), c) for c in COMPS)
            + " | "
            + " / ".join(fmt(g.get("scale", {}), c) for c in COMPS)
            + " |",
            flush=True,
        )


if __name__ == "__main__":
    main(sys.argv[1:])

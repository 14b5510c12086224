"""Regenerate ``docs/report-example.png``, the README's picture of a report: the report of the
simulated flight the tests use (scenario ``short``, seed 1), rendered by headless Chromium.

    python tests/report/make_screenshot.py [OUT.png]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from click.testing import CliRunner

from sinsnav.cli.main import main

sys.path.insert(0, str(Path(__file__).resolve().parent))
from browser import chromium, screenshot

REPO = Path(__file__).resolve().parents[2]
MAX_BYTES = 500_000


def run(*args: str) -> None:
    res = CliRunner().invoke(main, list(args), catch_exceptions=False)
    if res.exit_code:
        raise SystemExit(f"sinsnav {' '.join(args)} failed:\n{res.output}")


def make(out: Path) -> Path:
    if chromium() is None:
        raise SystemExit("no chromium on PATH (apt-get install chromium)")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        run("simulate", str(d / "short.bin"), "--scenario", "short", "--seed", "1", "-q")
        run("process", str(d / "short.bin"), "-o", str(d), "--config", str(d / "short.toml"), "-q")
        run("report", str(d / "short"), "-q")
        out.parent.mkdir(parents=True, exist_ok=True)
        screenshot(d / "short.report.html", out, width=1060, height=1900)
    size = out.stat().st_size
    if size > MAX_BYTES:
        raise SystemExit(f"{out} is {size} bytes, more than {MAX_BYTES}")
    return out


if __name__ == "__main__":
    p = make(Path(sys.argv[1]) if len(sys.argv) > 1 else REPO / "docs" / "report-example.png")
    print(f"{p}: {p.stat().st_size} bytes")

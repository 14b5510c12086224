"""``sinsnav report``: the page of a simulated flight and of the GNSS-glitch log, rendered in
a real (headless) Chromium; verdicts; errors; the network hook; matplotlib kept out of
``process`` and ``info``.

The browser tests skip only where no ``chromium`` is installed (``.ci/run`` installs Debian's
``chromium``; the README names it as a test-only system package).
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from sinsnav.cli.main import main
from sinsnav.errors import SinsnavError
from sinsnav.report import make_report
from sinsnav.report.data import load_outputs
from sinsnav.report.figures import Skip, fig_network
from sinsnav.report.html import CSP

from .browser import chromium, render

GLITCH = "ardupilot/erle_pxf_copter33dev_2014-11-26_181_gpsglitch.BIN"  # of the corpus
MAIN_CHECKS = (
    "nis_gnss_pos",
    "nis_gnss_vel",
    "rejected",
    "resets",
    "heading_sd",
    "gaps",
    "fwd_smo",
)

needs_browser = pytest.mark.skipif(
    chromium() is None,
    reason="no chromium on PATH: the browser test needs Debian's `chromium` package "
    "(apt-get install chromium; .ci/run installs it)",
)


def _cli(*args: str) -> str:
    res = CliRunner().invoke(main, list(args), catch_exceptions=False)
    assert res.exit_code == 0, f"sinsnav {' '.join(args)} failed:\n{res.output}"
    return res.output


def _statuses(page: str) -> dict[str, str]:
    return dict(re.findall(r'<tr id="check-([\w]+)" data-status="([\w/]+)"', page))


@pytest.fixture(scope="module")
def sim(tmp_path_factory) -> dict:
    """A simulated flight: `sinsnav simulate`, `sinsnav process` with its sensor model, then
    `sinsnav report` on the output prefix."""
    d = tmp_path_factory.mktemp("sim")
    log = d / "short.bin"
    _cli("simulate", str(log), "--scenario", "short", "--seed", "1", "-q")
    _cli("process", str(log), "-o", str(d / "out"), "--config", str(d / "short.toml"), "-q")
    stdout = _cli("report", str(d / "out" / "short"), "-q")
    page = d / "out" / "short.report.html"
    return {"prefix": d / "out" / "short", "page": page, "html": page.read_text(), "stdout": stdout}


@pytest.fixture(scope="module")
def glitch(tmp_path_factory, real_log) -> dict:
    """The GNSS-glitch log, given to `sinsnav report` as a log: processed, then reported."""
    log = real_log(GLITCH)
    d = tmp_path_factory.mktemp("glitch")
    stdout = _cli("report", str(log), "-o", str(d), "-q")
    page = d / f"{log.stem}.report.html"
    return {"prefix": d / log.stem, "page": page, "html": page.read_text(), "stdout": stdout}


# -- in a real browser ------------------------------------------------------------------------


@needs_browser
@pytest.mark.parametrize("flight", ["sim", "glitch"])
def test_page_renders_in_chromium_with_every_image_and_no_error(flight, request) -> None:
    f = request.getfixturevalue(flight)
    n_fig = f["html"].count("<figure ")
    assert n_fig >= 10
    r = render(f["page"])
    assert r.state == "complete"
    assert r.images == n_fig, "every figure holds exactly one image"
    assert r.images_ok == r.images, f"images that did not load: {r.bad_images}"
    assert r.errors == [], r.errors
    assert r.console == [], r.console
    # what the reader sees: the verdict table rendered, one badge per check
    assert r.dom.count('class="badge ') == len(_statuses(f["html"])) + 1  # + overall


@needs_browser
def test_browser_probe_catches_broken_images_external_resources_and_scripts(tmp_path) -> None:
    """The test above can fail: a page with the report's CSP and a broken image, an external
    image and an inline script is caught on all three."""
    page = tmp_path / "bad.html"
    page.write_text(
        f'<!DOCTYPE html><html><head><meta http-equiv="Content-Security-Policy" '
        f'content="{html.escape(CSP)}"></head><body>'
        '<img alt="broken" src="data:image/png;base64,AAAA">'
        '<img alt="external" src="https://example.invalid/x.png"><script>nope()</script>'
        "</body></html>"
    )
    r = render(page)
    assert r.images == 2 and r.images_ok == 0
    assert sorted(r.bad_images) == ["broken", "external"]
    assert any("resource failed: <img> data:image/png" in e for e in r.errors)
    assert any("CSP violation: img-src https://example.invalid" in e for e in r.errors)
    assert any("CSP violation: script-src" in e for e in r.errors)
    assert r.console, "Chromium's console reports the blocked loads too"


# -- what the pages say -----------------------------------------------------------------------


def test_simulated_flight_passes_the_main_checks(sim) -> None:
    st = _statuses(sim["html"])
    assert set(MAIN_CHECKS) <= set(st)
    assert {k: st[k] for k in MAIN_CHECKS} == {k: "pass" for k in MAIN_CHECKS}
    assert st["imu_health"] in ("pass", "n/a")
    assert re.search(r'id="overall" data-status="pass"', sim["html"])
    for key in (
        "track",
        "altitude",
        "velocity",
        "attitude",
        "sigmas",
        "biases",
        "bias_temperature",
        "innovations",
        "normalised",
        "observability",
        "onboard",
    ):
        assert f'<figure id="fig-{key}">' in sim["html"], key
    # key numbers on stdout
    out = sim["stdout"]
    assert "GNSS position epochs: " in out and " 0 rejected" in out
    assert "NIS RMS" in out and "median sd, smoothed" in out
    assert "overall verdict: PASS" in out
    assert "sinsnav report:" not in out  # -q: no progress lines


def test_glitch_log_shows_rejections_and_a_warning(glitch) -> None:
    st = _statuses(glitch["html"])
    assert st["rejected"] in ("warn", "fail")
    assert re.search(r'id="overall" data-status="(warn|fail)"', glitch["html"])
    assert any(s in ("warn", "fail") for s in st.values())
    m = re.search(r"GNSS position epochs: (\d+) used, (\d+) rejected", glitch["stdout"])
    assert m and int(m.group(2)) > 0
    row = re.search(r'<tr id="check-rejected".*?</tr>', glitch["html"]).group(0)
    assert f"position {m.group(2)}/" in row  # the page shows the count
    # the log's own records, copied by process: the onboard comparison is there, the
    # missing VIBE is said
    assert '<figure id="fig-onboard">' in glitch["html"]
    assert st["imu_health"] == "n/a"


def test_page_is_self_contained(sim) -> None:
    page = sim["html"]
    assert f'content="{html.escape(CSP)}"' in page
    refs = re.findall(r'\b(?:src|href)="([^"]*)"', page)
    assert refs and all(r.startswith(("data:image/png;base64,", "#")) for r in refs), {
        r[:40] for r in refs if not r.startswith(("data:", "#"))
    }
    assert "<script" not in page and "url(" not in page


# -- library, errors, hooks -------------------------------------------------------------------


@pytest.fixture(scope="module")
def serial(sim, tmp_path_factory) -> dict:
    """``make_report`` of the simulated flight with every figure drawn in this process: the
    page the parallel runs must reproduce."""
    out = tmp_path_factory.mktemp("serial") / "r.html"
    stages: list[str] = []
    res = make_report(sim["prefix"], out, progress=stages.append, jobs=1)
    return {"res": res, "out": out, "stages": stages, "page": out.read_bytes()}


def test_make_report_result(serial) -> None:
    res, out, stages = serial["res"], serial["out"], serial["stages"]
    assert res.path == out and out.is_file()
    assert "figure: Track map" in stages and stages[-1] == f"writing {out}"
    assert res.overall == "pass"
    assert res.check("rejected").status == "pass"
    assert "track" in res.figures and "network" not in res.figures
    assert any(k == "The network's correction" for k, _ in res.skipped)


@pytest.mark.skipif(
    not hasattr(os, "fork") or sys.platform == "darwin",
    reason="figures are drawn in forked processes only where fork is safe",
)
def test_figures_drawn_in_child_processes_give_the_same_page(sim, serial, tmp_path) -> None:
    one = serial["res"]
    stages: list[str] = []
    two = make_report(sim["prefix"], tmp_path / "two.html", jobs=2, progress=stages.append)
    assert any(s.startswith("drawing 14 figures in 2 processes") for s in stages), stages
    assert serial["page"] == (tmp_path / "two.html").read_bytes()
    assert one.figures == two.figures and one.skipped == two.skipped


def test_a_failing_child_costs_only_time(sim, serial, tmp_path, monkeypatch) -> None:
    """A figure whose child process dies is drawn by the parent: same page."""
    from sinsnav.report import parallel

    one = serial["res"]
    real = parallel.draw
    parent = os.getpid()

    def dying(make, skip):
        if os.getpid() != parent:
            os._exit(3)  # the child dies before answering
        return real(make, skip)

    monkeypatch.setattr(parallel, "draw", dying)
    two = make_report(sim["prefix"], tmp_path / "two.html", jobs=2)
    assert serial["page"] == (tmp_path / "two.html").read_bytes()
    assert one.figures == two.figures


@pytest.mark.parametrize("missing", [".trajectory.csv", ".summary.json", ".innovations.csv"])
def test_missing_file_is_one_clear_error_naming_it(sim, tmp_path, missing) -> None:
    for f in sim["prefix"].parent.glob(sim["prefix"].name + ".*"):
        if not f.name.endswith((missing, ".report.html")):
            (tmp_path / f.name).write_bytes(f.read_bytes())
    prefix = tmp_path / sim["prefix"].name
    with pytest.raises(SinsnavError, match=re.escape(f"{prefix}{missing}: no such file")):
        make_report(prefix)
    res = CliRunner().invoke(main, ["report", str(prefix)])
    assert res.exit_code == 1
    lines = res.stderr.strip().splitlines()
    assert lines[0] == f"sinsnav report: reading {prefix}.*"  # progress: stderr, not stdout
    assert lines[-1].startswith(f"sinsnav: error: {prefix}{missing}: no such file")
    assert len(lines) == 2 and res.stdout == ""


def test_a_log_needs_an_output_folder_and_nonsense_is_refused(tmp_path) -> None:
    log = tmp_path / "x.bin"
    log.write_bytes(b"\x00" * 16)
    res = CliRunner().invoke(main, ["report", str(log)])
    assert res.exit_code == 2 and "give -o DIR" in res.output  # a usage error
    res = CliRunner().invoke(main, ["report", str(tmp_path / "nothing")])
    assert res.exit_code == 1 and "no such file" in res.output


def test_a_folder_of_one_run_is_its_prefix_and_of_several_is_refused(sim, tmp_path) -> None:
    for f in sim["prefix"].parent.glob(sim["prefix"].name + ".*"):
        if not f.name.endswith(".report.html"):
            (tmp_path / f.name).write_bytes(f.read_bytes())
    res = CliRunner().invoke(main, ["report", str(tmp_path), "-q"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "short.report.html").is_file()  # the folder's one run, reported
    (tmp_path / "other.summary.json").write_text("{}")
    res = CliRunner().invoke(main, ["report", str(tmp_path)])
    assert res.exit_code == 2  # a usage error that names the runs to choose from
    assert "holds the outputs of 2 processed logs (other, short)" in res.output


def test_network_figure_appears_when_its_columns_exist(sim) -> None:
    flight = load_outputs(sim["prefix"])
    with pytest.raises(Skip, match="yaw_nn_deg"):
        fig_network(flight)
    t = flight.trajectory["time_s"]
    flight.trajectory["yaw_nn_deg"] = flight.trajectory["yaw_deg"] + 0.5 * np.sin(t / 30.0)
    flight.trajectory["nn_applied"] = (t < t[0] + 60).astype(float)
    fig = fig_network(flight)
    assert fig.key == "network" and fig.png.startswith(b"\x89PNG")


def test_a_report_loads_no_numba_and_needs_no_log(sim, tmp_path) -> None:
    """The report of outputs that hold the log's own records (the onboard attitude, the IMU
    health) loads no numba (its start-up is 0.75 s of CPU) and does not read the log: the
    outputs are copied where the log is not, and the page still has its onboard comparison."""
    moved = tmp_path / "moved"
    moved.mkdir()
    for f in Path(sim["prefix"]).parent.glob(Path(sim["prefix"]).name + ".*"):
        if not f.name.endswith(".html"):
            shutil.copy(f, moved / f.name)
    prefix = moved / Path(sim["prefix"]).name
    summary = json.loads(Path(f"{prefix}.summary.json").read_text())
    summary["input"]["path"] = str(tmp_path / "no-such-log.bin")
    Path(f"{prefix}.summary.json").write_text(json.dumps(summary))
    code = (
        "import sys\n"
        "from sinsnav.report import make_report\n"
        f"res = make_report({str(prefix)!r}, jobs=1)\n"
        "assert 'onboard' in res.figures and 'track' in res.figures, res.figures\n"
        "assert not any('no longer there' in n for n in res.notes), res.notes\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('numba', 'scipy', 'torch')]\n"
        "assert not bad, bad[:3]\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_process_and_info_do_not_import_matplotlib() -> None:
    code = (
        "import sys, sinsnav.pipeline, sinsnav.outputs, sinsnav.analysis.info, "
        "sinsnav.cli.process, "
        "sinsnav.cli.info, sinsnav.cli.report, sinsnav.readers.dataflash\n"
        "from sinsnav.cli.main import main\n"
        "assert main.get_command(None, 'report') is not None\n"
        "bad = [m for m in sys.modules if m.split('.')[0] == 'matplotlib']\n"
        "assert not bad, bad[:3]\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_without_matplotlib_the_report_says_so_before_any_work(tmp_path, monkeypatch) -> None:
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda name, *a: None if name == "matplotlib" else real(name, *a),
    )
    said: list[str] = []
    with pytest.raises(SinsnavError, match=re.escape("pip install sinsnav[report]")):
        make_report(tmp_path / "nothing", progress=said.append)  # no outputs there either
    assert said == [] and not list(tmp_path.iterdir())  # nothing read, nothing written

"""The report's loading of matplotlib (sinsnav.report.build)."""

from __future__ import annotations

import subprocess
import sys

import pytest

pytest.importorskip("matplotlib")

PROBE = """
import sys
from sinsnav.report.build import _figures_module
_figures_module(artist_docs={docs})
import matplotlib.artist as artist
from matplotlib.lines import Line2D
print(artist.kwdoc.__module__, artist.kwdoc.__name__)
print("Properties:" in (Line2D.set.__doc__ or ""))
"""


@pytest.mark.parametrize("docs", [True, False])
def test_artist_docs_left_out_only_while_matplotlib_loads(docs):
    # a fresh interpreter: this one may have loaded matplotlib already
    out = subprocess.run(
        [sys.executable, "-c", PROBE.format(docs=docs)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split("\n")
    assert out[0] == "matplotlib.artist kwdoc"  # put back
    assert out[1] == str(docs)  # the generated set() docstring, or none

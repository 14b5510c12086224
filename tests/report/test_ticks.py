"""The report's own tick drawing (sinsnav.report.ticks) gives the very pixels matplotlib's
ticks give, on the kinds of axes the figures use: shared time axes with hidden labels, log
axes with minor ticks, a second y axis on the right, an equal-aspect map, an offset on y; an
x axis that needs an offset text keeps matplotlib's ticks."""

from __future__ import annotations

import io

import numpy as np
import pytest
from matplotlib.ticker import NullLocator
from PIL import Image

from sinsnav.report import figures as F
from sinsnav.report.ticks import draw_ticks

T = np.linspace(0.0, 400.0, 2000)


def _shared_log_twin():
    fig, ax = F._new(5.6, 3, 1, sharex=True, right=0.8)
    ax[0, 0].plot(T, 584.2 + 0.3 * np.sin(T / 20), label="altitude")  # y needs an offset
    ax[0, 0].legend(loc="best", fontsize=8)
    ax[1, 0].plot(T, 10 ** np.sin(T / 50), lw=0.8)
    F._logy(ax[1, 0])
    ax[2, 0].fill_between(T, -1 - T / 400, 1 + T / 400, alpha=0.2, lw=0)
    tw = ax[2, 0].twinx()
    tw.plot(T, 20 + T / 100, color="#d62728")
    tw.set_ylabel("temperature (°C)", color="#d62728")
    ax[2, 0].set_ylabel("gyro drift (deg/h)")
    F._tlabel(ax[-1, 0])
    F._grid(ax)
    return fig


def _map():
    fig, ax = F._new(6.0)
    a = ax[0, 0]
    a.plot(80 * np.sin(T / 60), 300 * np.cos(T / 90), "-")
    a.set_aspect("equal", adjustable="datalim")
    a.set_xlabel("east (m)")
    a.set_ylabel("north (m)")
    F._grid(ax)
    return fig


def _pixels(fig) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(F._png(fig)[0])).convert("RGBA"))


@pytest.mark.parametrize("build", [_shared_log_twin, _map], ids=["shared-log-twin", "map"])
def test_same_pixels_as_matplotlibs_ticks(build) -> None:
    theirs = _pixels(build())
    fig = build()
    draw_ticks(fig)
    assert all(
        isinstance(axis.get_major_locator(), NullLocator)
        for ax in fig.axes
        for axis in (ax.xaxis, ax.yaxis)
        if axis.get_visible()
    )  # matplotlib builds none of its tick objects
    ours = _pixels(fig)
    assert ours.shape == theirs.shape
    assert np.array_equal(ours, theirs), f"{int((ours != theirs).any(-1).sum())} pixels differ"


def test_an_x_axis_with_an_offset_keeps_matplotlibs_ticks() -> None:
    def build():
        fig, ax = F._new(3.0)
        ax[0, 0].plot(1e6 + T / 100, np.cos(T))  # x labels need "+1e6"
        F._grid(ax)
        return fig

    theirs = _pixels(build())
    fig = build()
    draw_ticks(fig)
    ax = fig.axes[0]
    assert not isinstance(ax.xaxis.get_major_locator(), NullLocator)
    assert isinstance(ax.yaxis.get_major_locator(), NullLocator)
    assert np.array_equal(_pixels(fig), theirs)

"""Axis ticks, tick labels and grid lines drawn with a few artists per axis.

matplotlib builds every tick as five artists (two tick marks, a grid line, two labels), each
with its own marker, transforms and font properties: in the report's figures that was 45 % of
the drawing time. :func:`draw_ticks` asks each axis's own locator and formatter for the same
ticks matplotlib would draw, draws the marks of an axis side as one marker line, its grid
lines as one collection and only the labels that are shown as text, then turns matplotlib's
ticks off (so none are built). The axis labels are moved out past the tick labels, as
matplotlib would. An x axis whose formatter needs an offset text (``1e3``, ``+5.8e2``) keeps
matplotlib's ticks: that text's position depends on them.
"""

from __future__ import annotations

from typing import Any, cast

import matplotlib as mpl
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.lines import Line2D
from matplotlib.markers import TICKDOWN, TICKLEFT, TICKRIGHT, TICKUP
from matplotlib.ticker import NullLocator
from matplotlib.transforms import ScaledTranslation

PT = 1 / 72.0  # inches per point
rcParams = cast("dict[str, Any]", mpl.rcParams)  # read only, by names built here
# side -> (position along the other axis, tick marker, label alignment, label direction)
_SIDES: dict[str, tuple[float, Any, dict[str, str], tuple[float, float]]] = {
    "bottom": (0.0, TICKDOWN, {"ha": "center", "va": "top"}, (0.0, -1.0)),
    "top": (1.0, TICKUP, {"ha": "center", "va": "bottom"}, (0.0, 1.0)),
    "left": (0.0, TICKLEFT, {"ha": "right", "va": "center_baseline"}, (-1.0, 0.0)),
    "right": (1.0, TICKRIGHT, {"ha": "left", "va": "center_baseline"}, (1.0, 0.0)),
}


def _inside(axis, locs: Any, lo: float, hi: float) -> np.ndarray:
    """The locations matplotlib keeps: within the view interval, compared after the scale
    transform (log axes), with its tolerance."""
    locs = np.asarray(locs, dtype=float)
    if not locs.size:
        return locs
    tr = axis.get_transform()
    a, b = sorted(tr.transform(np.array([lo, hi])))
    with np.errstate(invalid="ignore", divide="ignore"):
        t = tr.transform(locs)
    eps = 1e-10 * max(abs(b - a), 1e-300)
    return locs[np.isfinite(t) & (t >= a - eps) & (t <= b + eps)]


def _minor_without_major(axis, minor: np.ndarray, major: np.ndarray, lo: float, hi: float):
    """Minor locations that do not coincide with a major one (matplotlib drops those)."""
    if not minor.size or not major.size:
        return minor
    tr = axis.get_transform()
    a, b = sorted(tr.transform(np.array([lo, hi])))
    tmin, tmaj = tr.transform(minor), tr.transform(major)
    close = np.isclose(tmin[:, None], tmaj[None, :], atol=1e-5 * abs(b - a), rtol=0).any(axis=1)
    return minor[~close]


def _marks(ax, name: str, side: str, locs: np.ndarray, which: str) -> None:
    if not locs.size:
        return
    at, marker, _, _ = _SIDES[side]
    size = rcParams[f"{name}tick.{which}.size"]
    width = rcParams[f"{name}tick.{which}.width"]
    xy = (locs, np.full(locs.size, at)) if name == "x" else (np.full(locs.size, at), locs)
    tr = ax.get_xaxis_transform() if name == "x" else ax.get_yaxis_transform()
    line = Line2D(
        *xy,
        transform=tr,
        ls="none",
        marker=marker,
        ms=size,
        mew=width,
        color=rcParams[f"{name}tick.color"],
        clip_on=False,
        zorder=2.5,
    )
    ax.add_artist(line)


def _labels(ax, name: str, side: str, locs: np.ndarray, labels: list[str], renderer) -> float:
    """Add the tick labels of one side; returns how far (points) they reach from the spine."""
    at, _, align, (dx, dy) = _SIDES[side]
    fig = ax.get_figure(root=True)
    gap = (rcParams[f"{name}tick.major.size"] + rcParams[f"{name}tick.major.pad"]) * PT
    base = ax.get_xaxis_transform() if name == "x" else ax.get_yaxis_transform()
    tr = base + ScaledTranslation(dx * gap, dy * gap, fig.dpi_scale_trans)
    size = rcParams[f"{name}tick.labelsize"]
    color = rcParams[f"{name}tick.labelcolor"]
    color = rcParams[f"{name}tick.color"] if color == "inherit" else color
    reach = 0.0
    for v, s in zip(locs, labels, strict=True):
        if not s:
            continue
        xy = (v, at) if name == "x" else (at, v)
        text = ax.text(*xy, s, transform=tr, fontsize=size, color=color, clip_on=False, **align)
        bb = text.get_window_extent(renderer)
        reach = max(reach, (bb.height if name == "x" else bb.width) * 72.0 / fig.dpi)
    return gap / PT + reach if reach else 0.0


def _grid(ax, name: str, locs: np.ndarray, params: dict[str, Any]) -> None:
    if not params.get("gridOn") or not locs.size:
        return
    segs = [((v, 0.0), (v, 1.0)) if name == "x" else ((0.0, v), (1.0, v)) for v in locs]
    lines = LineCollection(
        segs,
        transform=ax.get_xaxis_transform() if name == "x" else ax.get_yaxis_transform(),
        colors=params.get("grid_color", rcParams["grid.color"]),
        linewidths=params.get("grid_lw", params.get("grid_linewidth", rcParams["grid.linewidth"])),
        alpha=params.get("grid_alpha", rcParams["grid.alpha"]),
        zorder=1.5,  # where matplotlib draws its grid (below lines, above the bands)
    )
    ax.add_collection(lines, autolim=False)


def _axis(ax, axis, renderer) -> bool:
    """Draw the ticks of one axis; False where matplotlib's are kept."""
    name = axis.axis_name
    lo, hi = sorted(axis.get_view_interval())
    major = _inside(axis, axis.get_major_locator()(), lo, hi)
    fmt = axis.get_major_formatter()
    labels = list(fmt.format_ticks(major)) if major.size else []
    if name == "x" and fmt.get_offset():
        return False  # matplotlib places the offset text from its own tick labels
    minor = _inside(axis, axis.get_minor_locator()(), lo, hi)
    minor = _minor_without_major(axis, minor, major, lo, hi)
    params = axis.get_tick_params(which="major")
    sides = ("bottom", "top") if name == "x" else ("left", "right")
    pad = 0.0
    for side in sides:
        if params.get(side):
            _marks(ax, name, side, major, "major")
            _marks(ax, name, side, minor, "minor")
        if params.get(f"label{side}") and labels:
            reach = _labels(ax, name, side, major, labels, renderer)
            if side == axis.get_label_position():
                pad = reach
    _grid(ax, name, major, params)
    axis.labelpad = rcParams["axes.labelpad"] + pad
    return True


def draw_ticks(fig) -> None:
    """Replace matplotlib's ticks of every axes of ``fig`` (limits final: call last)."""
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        ax.apply_aspect()  # the limits an equal aspect gives, before the ticks are chosen
        ax.set_xlim(ax.get_xlim())
        ax.set_ylim(ax.get_ylim())
    done = [
        axis
        for ax in fig.axes
        for axis in (ax.xaxis, ax.yaxis)
        if axis.get_visible() and _axis(ax, axis, renderer)
    ]
    for axis in done:  # after all: axes that share an axis share its locators
        axis.set_major_locator(NullLocator())
        axis.set_minor_locator(NullLocator())

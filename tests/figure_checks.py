"""What a reader of a figure needs that can be checked without eyes.

:func:`capture` records every :class:`~matplotlib.figure.Figure` saved while it is on;
:func:`problems` lists what a reader would stumble on in one of them: an axes with neither
a title nor the figure's suptitle, an axis without a label, a label without its unit (in
brackets or parentheses) where the quantity has one, several labelled series and no legend,
a legend drawn over data, or no text at all on an axes that shows nothing.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest
from matplotlib.collections import PathCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle

#: Quantities that are counts or categories and have no unit.
UNITLESS = re.compile(r"^(picks|iteration.*|grasp outcome)$")


@contextmanager
def capture(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[Figure]]:
    """Every figure saved inside the block, in order."""
    saved: list[Figure] = []
    original = Figure.savefig

    def savefig(self: Figure, *args: Any, **kwargs: Any) -> None:
        saved.append(self)
        original(self, *args, **kwargs)

    with monkeypatch.context() as m:
        m.setattr(Figure, "savefig", savefig)
        yield saved


def _shares(ax, axis: str) -> list:
    group = ax.get_shared_x_axes() if axis == "x" else ax.get_shared_y_axes()
    return [other for other in ax.figure.axes if other is not ax and group.joined(ax, other)]


def _label_problem(ax, axis: str) -> str | None:
    label = ax.get_xlabel() if axis == "x" else ax.get_ylabel()
    if not label:
        if any((o.get_xlabel() if axis == "x" else o.get_ylabel()) for o in _shares(ax, axis)):
            return None  # a twin or a shared axis carries it
        return f"{axis} axis has no label"
    if not UNITLESS.match(label) and not re.search(r"\[[^\]]+\]|\([^)]+\)", label):
        return f"{axis} label {label!r} carries no unit"
    return None


def _data_points(ax) -> np.ndarray:
    """Display coordinates of every marker and bar top drawn on `ax`, inside its frame."""
    pts = []
    for line in ax.get_lines():
        if line.get_visible() and line.get_marker() not in (None, "", "None", " "):
            pts.append(line.get_transform().transform(line.get_xydata()))
    for coll in ax.collections:
        offsets = np.asarray(coll.get_offsets())
        if isinstance(coll, PathCollection) and coll.get_visible() and offsets.size:
            pts.append(coll.get_offset_transform().transform(offsets))
    for patch in ax.patches:  # a bar's top: what a histogram shows
        if isinstance(patch, Rectangle) and patch.get_visible() and patch.get_height() > 0:
            x, y, w, h = patch.get_x(), patch.get_y(), patch.get_width(), patch.get_height()
            pts.append(patch.get_data_transform().transform([[x + w / 2, y + h]]))
    if not pts:
        return np.zeros((0, 2))
    p = np.vstack(pts)
    p = p[np.isfinite(p).all(axis=1)]
    box = ax.get_window_extent()
    inside = ((p[:, 0] > box.x0) & (p[:, 0] < box.x1) & (p[:, 1] > box.y0) & (p[:, 1] < box.y1))
    return p[inside]


def _drawn(handle: object) -> bool:
    """Whether a legend handle shows anything (an empty or all-NaN series needs no entry)."""
    if isinstance(handle, PathCollection):
        return bool(np.isfinite(np.asarray(handle.get_offsets(), float)).all(axis=1).any())
    if isinstance(handle, Line2D):
        return bool(np.isfinite(np.asarray(handle.get_xydata(), float)).all(axis=1).any())
    return True


def _legend_texts(fig: Figure) -> set[str]:
    """Every entry of every legend in `fig` (one legend may serve panels of one kind)."""
    legends = list(fig.legends) + [lg for ax in fig.axes if (lg := ax.get_legend()) is not None]
    return {t.get_text() for lg in legends for t in lg.get_texts()}


def problems(fig: Figure) -> list[str]:
    """What a reader of `fig` would stumble on (empty when nothing)."""
    fig.canvas.draw()
    suptitle = fig.get_suptitle()
    found = []
    legends = [lg for lg in fig.legends]
    for k, ax in enumerate(fig.axes):
        name = f"axes {k} ({ax.get_title() or suptitle!r})"
        if not (ax.get_title() or suptitle or any(o.get_title() for o in _shares(ax, "x"))):
            found.append(f"{name}: no title")
        for axis in "xy":
            problem = _label_problem(ax, axis)
            if problem:
                found.append(f"{name}: {problem}")
        labelled = [lab for h, lab in zip(*ax.get_legend_handles_labels(), strict=True)
                    if not lab.startswith("_") and _drawn(h)]
        if (legend := ax.get_legend()) is not None:
            legends.append(legend)
        elif len(labelled) > 1 and not set(labelled) <= _legend_texts(fig):
            found.append(f"{name}: {len(labelled)} labelled series and no legend")
        if not ax.has_data() and not ax.texts and not _shares(ax, "x"):
            found.append(f"{name}: shows nothing and says nothing")
    for legend in legends:
        box = legend.get_window_extent()
        for k, ax in enumerate(fig.axes):
            p = _data_points(ax)
            hidden = int(np.count_nonzero((p[:, 0] > box.x0) & (p[:, 0] < box.x1)
                                          & (p[:, 1] > box.y0) & (p[:, 1] < box.y1)))
            if hidden:
                found.append(f"axes {k}: the legend hides {hidden} data point(s)")
    return found

"""A figure's layout, checked: nothing leaves the figure, no legend or note covers the data.

:func:`problems` is what the tests assert on every map (rendered at its default size): each
visible legend, figure text, title, axis label, tick label and note must lie inside the
figure's bounding box, and legends and notes (texts with gid ``"note"``) must not overlap any
axes' data area (a panel turned into a note, gid ``"empty"``, has none). :func:`fit_legend`
places the figure's legend below the panels with as many columns as fit in its width.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = ["fit_legend", "problems"]

#: pixels of slack: antialiasing and rounding of text extents
TOL_PX = 1.0


def _inside(bb: Any, fb: Any) -> bool:
    return (bb.x0 >= fb.x0 - TOL_PX and bb.y0 >= fb.y0 - TOL_PX and bb.x1 <= fb.x1 + TOL_PX
            and bb.y1 <= fb.y1 + TOL_PX)


def _overlaps(a: Any, b: Any) -> bool:
    return (min(a.x1, b.x1) - max(a.x0, b.x0) > TOL_PX
            and min(a.y1, b.y1) - max(a.y0, b.y0) > TOL_PX)


def _name(a: Any) -> str:
    text = getattr(a, "get_text", None)
    what = type(a).__name__
    if text is not None and text():
        return f"{what} {text()[:40]!r}"
    if what == "Legend":
        return "legend " + repr(", ".join(t.get_text() for t in a.get_texts())[:40])
    return what


def _texts_of(ax: Any) -> list[Any]:
    titles = [getattr(ax, n, None) for n in ("title", "_left_title", "_right_title")]
    out = [t for t in titles if t is not None] + [ax.xaxis.label, ax.yaxis.label, *ax.texts]
    for axis in (ax.xaxis, ax.yaxis):
        lo, hi = sorted(axis.get_view_interval())
        for tick in (*axis.get_major_ticks(), *axis.get_minor_ticks()):
            loc = tick.get_loc()
            if loc is not None and lo - 1e-9 * abs(hi - lo) <= loc <= hi + 1e-9 * abs(hi - lo):
                out += [tick.label1, tick.label2]
    return [t for t in out if t.get_visible() and t.get_text()]


def problems(fig: Any) -> list[str]:
    """What is wrong with the figure's layout (empty: nothing), after drawing it."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    fb = fig.bbox
    out: list[str] = []
    data = [ax for ax in fig.axes if ax.get_visible() and ax.get_gid() != "empty"]
    cover: list[Any] = [lg for lg in fig.legends if lg.get_visible()]
    checked = [*cover, *(t for t in fig.texts if t.get_visible() and t.get_text())]
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        texts = _texts_of(ax)
        checked += texts
        cover += [t for t in texts if t.get_gid() == "note"]
        if ax.get_legend() is not None:
            cover.append(ax.get_legend())
            checked.append(ax.get_legend())
    for a in checked:
        if not _inside(a.get_window_extent(r), fb):
            out.append(f"{_name(a)} leaves the figure")
    for a in cover:
        bb = a.get_window_extent(r)
        for ax in data:
            if _overlaps(bb, ax.bbox):
                out.append(f"{_name(a)} covers the data of a panel")
                break
    return out


def fit_legend(fig: Any, handles: Sequence[Any], fontsize: float = 8) -> Any:
    """The figure's legend below the panels, in as many columns as fit its width."""
    ncols = len(handles)
    while True:
        leg = fig.legend(handles=handles, loc="outside lower center", ncols=ncols,
                         fontsize=fontsize, frameon=False)
        if ncols == 1:
            return leg
        # its width does not depend on where the layout puts it: no figure draw needed
        width = leg.get_window_extent(fig.canvas.get_renderer()).width
        if width <= fig.bbox.width - 8:
            return leg
        leg.remove()
        ncols = max(1, min(ncols - 1, int(ncols * (fig.bbox.width - 8) / width)))

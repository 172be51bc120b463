"""A figure's title and a label on every axis that shows numbers (:func:`check_labels`), also written into the PNG
(:func:`png_metadata`) for tests; duck-typed (the core layer imports no matplotlib)."""

from __future__ import annotations

import json

#: the PNG text chunk that holds the axes' titles and labels (JSON, one entry per axes)
AXES_KEY = "visrl:axes"


def _ticks_shown(axis) -> bool:
    # hidden tick labels of shared panels do not count
    return any(t.get_visible() and t.get_text().strip() for t in axis.get_ticklabels())


def _labelled(ax, which: str, shared) -> bool:
    if getattr(ax, f"get_{which}label")().strip():
        return True
    return any(getattr(a, f"get_{which}label")().strip() for a in shared.get_siblings(ax))


def title_of(fig) -> str:
    """The figure's suptitle, else its axes' titles joined by " | " ("" when there is none)."""
    sup = getattr(fig, "_suptitle", None)
    if sup is not None and sup.get_text().strip():
        return sup.get_text().strip()
    titles = [ax.get_title(loc).strip() for ax in fig.axes for loc in ("center", "left", "right")]
    return " | ".join(t for t in titles if t)


def missing_labels(fig) -> list[str]:
    """What a reader would miss: "title", and "axes k: x label" for every axis showing tick labels without a label of
    its own, of a panel sharing it or of the figure."""
    fig.draw_without_rendering()  # tick labels (and which shared panels hide theirs) exist only once drawn; no pixels
    missing = [] if title_of(fig) else ["title"]
    sup = {w: getattr(fig, f"_sup{w}label", None) for w in "xy"}
    for k, ax in enumerate(fig.axes):
        if not ax.get_visible() or not ax.axison:
            continue
        for which, axis, shared in (("x", ax.xaxis, ax.get_shared_x_axes()), ("y", ax.yaxis, ax.get_shared_y_axes())):
            has_sup = sup[which] is not None and sup[which].get_text().strip()
            if _ticks_shown(axis) and not has_sup and not _labelled(ax, which, shared):
                missing.append(f"axes {k} ({ax.get_title() or 'untitled'}): {which} label")
    return missing


def check_labels(fig, name: str) -> None:
    missing = missing_labels(fig)
    if missing:
        raise ValueError(f"figure {name!r} lacks what a reader needs: {'; '.join(missing)}")


def png_metadata(fig) -> dict[str, str]:
    axes = [{"title": ax.get_title().strip(), "xlabel": ax.get_xlabel(), "ylabel": ax.get_ylabel()} for ax in fig.axes]
    return {"Title": title_of(fig), AXES_KEY: json.dumps(axes)}

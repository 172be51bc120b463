"""Markdown tables and numbers as docs/results.md and the notebooks print them: no line wider than
:data:`MAX_WIDTH` characters (long text shortened with "…")."""

from __future__ import annotations

import math
import textwrap

from visrl.analysis.claims import p_shown

MAX_WIDTH = 100


def fmt_number(x, digits: int = 3) -> str:
    """Short, rounded: 5.5M, 163k, 15.6k, 842, 12.3, 0.456; '–' for missing."""
    if x is None or isinstance(x, str):
        return "–" if x in (None, "") else x
    if isinstance(x, (list, tuple)):  # a band or an interval
        return "[" + ", ".join(fmt_number(v, digits) for v in x) + "]"
    if isinstance(x, bool):
        return "yes" if x else "no"
    x = float(x)
    if math.isnan(x):
        return "–"
    if math.isinf(x):
        return "∞" if x > 0 else "-∞"
    a = abs(x)
    for above, scale, suffix in ((1e9, 1e9, "G"), (1e6, 1e6, "M"), (1e4, 1e3, "k")):
        if a >= above:
            return f"{x / scale:.{digits}g}{suffix}"
    if a >= 100:
        return f"{x:.0f}"
    if a == 0:
        return "0"
    return f"{x:.{digits}g}"


def fmt_p(p) -> str:
    return p_shown(p) or "–"


def fmt_seconds(s) -> str:
    if s is None or (isinstance(s, float) and math.isnan(s)):
        return "–"
    s = float(s)
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.1f} h"


def md_table(headers, rows, align=None, shrink=(), max_width: int = MAX_WIDTH) -> str:
    """A padded markdown table; the ``shrink`` columns are shortened with "…" (widest first) until
    every line fits in ``max_width``."""
    headers = [str(h) for h in headers]
    rows = [["" if v is None else str(v).replace("|", "\\|").replace("\n", " ") for v in r] for r in rows]
    align = align or ["l"] * len(headers)
    widths = [max([len(h), 3] + [len(r[i]) for r in rows]) for i, h in enumerate(headers)]
    shrinkable = [i for i, h in enumerate(headers) if h in shrink]
    floor = {i: max(len(headers[i]), 8) for i in shrinkable}
    while sum(widths) + 3 * len(widths) + 1 > max_width:
        candidates = [i for i in shrinkable if widths[i] > floor[i]]
        if not candidates:
            break
        i = max(candidates, key=lambda j: widths[j])
        widths[i] -= 1
    rows = [[v[: widths[i] - 1].rstrip() + "…" if len(v) > widths[i] else v for i, v in enumerate(r)] for r in rows]

    def line(cells):
        return "| " + " | ".join(c.rjust(w) if a == "r" else c.ljust(w) for c, w, a in zip(cells, widths, align)) + " |"

    rule = "|" + "|".join(("-" * (w + 1) + ":") if a == "r" else ("-" * (w + 2)) for w, a in zip(widths, align)) + "|"
    return "\n".join([line(headers), rule] + [line(r) for r in rows])


def wrap(text: str, indent: str = "") -> str:
    return textwrap.fill(text, width=MAX_WIDTH, subsequent_indent=indent, break_on_hyphens=False)


def short_condition(condition) -> str:
    """``start=fixed;actions=primitive`` -> ``fixed, primitive`` (the caption names the columns)."""
    parts = [p.partition("=") for p in str(condition).split(";") if p]
    return ", ".join(v if sep else k for k, sep, v in parts)

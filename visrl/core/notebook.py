"""Small helpers every notebook uses: quick/full mode, figure saving, findings.

Each notebook has one cell tagged ``parameters`` (papermill) with ``quick = None``; the next
cell calls :func:`resolve_quick`. ``quick=None`` means "quick if the environment variable
``CI`` or ``VISRL_QUICK`` is set", which is how the test suite (nbval) and CI get small
runs without editing the notebook, while a researcher opening it in JupyterLab gets the
thesis' scale. ``python -m visrl.batch --quick`` passes ``quick=True`` explicitly.

The judged claims, checks and hypotheses of a notebook and their tests live in
:mod:`visrl.analysis.claims` and :mod:`visrl.analysis.verdicts`.
"""

from __future__ import annotations

import json
import os
import textwrap
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from visrl.core.io import atomic_path
from visrl.core.validation import check_bool

PROJECT_ROOT = Path(__file__).resolve().parents[2]
FIGURES_DIR = PROJECT_ROOT / "figures"

_FALSE = {"", "0", "false", "no", "off"}
_mode: dict[str, bool] = {}

#: width of everything a notebook prints (tables and verdict lines fit the page)
PRINT_WIDTH = 100
#: the files a notebook writes to figures/
FIGURE_SUFFIXES = (".png", ".gif", ".mp4")


def env_wants_quick() -> bool:
    """True when ``CI`` or ``VISRL_QUICK`` is set to something other than 0/false/no/off."""
    return any(os.environ.get(v, "").strip().lower() not in _FALSE for v in ("CI", "VISRL_QUICK"))


def resolve_quick(quick: bool | None) -> bool:
    """Resolve the notebook's ``quick`` parameter (True, False, or None = from the environment).

    The result is also remembered for :func:`save_figure`.
    """
    check_bool("quick", quick, allow_none=True)
    resolved = env_wants_quick() if quick is None else bool(quick)
    _mode["quick"] = resolved
    use_page_width()
    print(f"mode: {'quick' if resolved else 'full'}")
    return resolved


def fit_width(df: pd.DataFrame, max_width: int = PRINT_WIDTH, columns: Sequence[str] | None = None) -> pd.DataFrame:
    """Shorten the text cells of ``columns`` (default: every column whose values present are all
    strings), four characters at a time, until ``df`` prints within ``max_width`` characters
    (or the cells are down to 8); the one fitting rule of every narrowed table."""
    out = df.copy()
    if columns is None:
        columns = [c for c in out.columns if out[c].notna().any() and out[c].dropna().map(type).eq(str).all()]
    limit = 60
    while columns and not fits(out, max_width) and limit > 8:
        limit -= 4
        for c in columns:
            out[c] = out[c].map(lambda v, n=limit: _short(v, n) if isinstance(v, str) else v)
    return out


def _short(text: str, width: int) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= width else text[: width - 1] + "\u2026"


def printed_width(df: pd.DataFrame) -> int:
    """Characters of the longest line ``df`` prints as."""
    return max((len(line) for line in df.to_string().splitlines()), default=0)


def fits(df: pd.DataFrame, max_width: int = PRINT_WIDTH) -> bool:
    """True when ``df`` prints within ``max_width`` characters without pandas wrapping its
    columns (pandas wraps a few characters before the line is full)."""
    return printed_width(df) <= max_width and " \\\n" not in df.to_string(line_width=max_width)


def use_page_width() -> None:
    """Print tables at :data:`PRINT_WIDTH` characters (pandas' default of 80 would wrap the
    tables the notebooks narrow to that width); every notebook calls it when it resolves its mode."""
    pd.set_option("display.width", PRINT_WIDTH)


def print_rules(rules: pd.DataFrame, width: int = 100) -> None:
    """Print a notebook's declared rules (first column: the rule, second: what decides it) as
    wrapped bullet lines, since a table of them would be too wide."""
    for r in rules.itertuples(index=False):
        print(textwrap.fill(f"- {r[0]}: {r[1]}", width=width, subsequent_indent="    "))


def _wrapped(text: str, indent: str = "") -> str:
    """``text`` wrapped to :data:`PRINT_WIDTH` characters, continuation lines indented."""
    return textwrap.fill(
        text,
        width=PRINT_WIDTH,
        initial_indent=indent,
        subsequent_indent=indent + "  ",
        break_long_words=False,
        break_on_hyphens=False,
    )


def say(*parts) -> None:
    """Print a sentence or a short report wrapped to the page width (what ``print`` does, but it fits)."""
    print(_wrapped(" ".join(str(p) for p in parts)))


CONCLUSION_MARK = "**Conclusion.**"


def notebook_conclusions(path: str | os.PathLike) -> dict[str, str]:
    """The conclusion paragraphs of a notebook: each markdown cell that starts with
    ``**Conclusion.**``, keyed by the last heading above it (the study it concludes); a
    ValueError if one heading has two."""
    cells = json.loads(Path(path).read_text()).get("cells", [])
    out: dict[str, str] = {}
    study = Path(path).stem
    for cell in cells:
        if cell.get("cell_type") != "markdown":
            continue
        text = "".join(cell.get("source", "")).strip()
        if text.startswith(CONCLUSION_MARK):
            paragraph, _, text = text[len(CONCLUSION_MARK) :].partition("\n#")  # a heading may follow in the cell
            if study in out:  # the report keys conclusions by study: a second one would hide the first
                raise ValueError(
                    f"{Path(path).name}: two conclusions under the heading {study!r}; give each study its own"
                )
            out[study] = " ".join(paragraph.split())
            text = "#" + text if text else ""
        headings = [line.lstrip("#").strip() for line in text.splitlines() if line.startswith("#")]
        if headings:
            study = headings[-1]
    return out


def current_quick() -> bool:
    """The notebook's resolved mode (:func:`resolve_quick`), or the environment's when none was resolved."""
    return _mode.get("quick", env_wants_quick())


def pick(quick: bool, quick_value, full_value, given=None):
    """``given`` if the user set it, else the mode's default."""
    if given is not None:
        return given
    return quick_value if quick else full_value


def save_figure(
    fig, name: str, figures_dir: str | os.PathLike | None = None, *, quick: bool | None = None, dpi: int = 120
):
    """Save ``fig`` as ``<figures_dir>/<name>.png`` (atomically) and return the path.

    With ``figures_dir=None`` the figure goes to the project's ``figures/`` folder in full
    mode and is not saved in quick mode (quick runs must not overwrite the full-run figures).
    """
    if quick is None:
        quick = current_quick()
    if figures_dir is None:
        if quick:
            return None
        figures_dir = FIGURES_DIR
    path = Path(figures_dir) / f"{name}.png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight")
    return path

"""Quick/full mode, printing to the page, figure saving. ``quick=None`` (every parameters cell) means quick if ``CI`` or
``VISRL_QUICK`` is set: the test suite and CI get small runs without editing the notebook, JupyterLab the thesis'
scale. A saved figure needs a title and a label on every axis that shows numbers (also written into the PNG for
tests); duck-typed, as the core layer imports no matplotlib."""

from __future__ import annotations

import json
import os
import textwrap
from pathlib import Path

import pandas as pd

from visrl.core.io import atomic_path
from visrl.core.validation import check_bool, env_flag

PROJECT_ROOT = Path(__file__).resolve().parents[2]
FIGURES_DIR = PROJECT_ROOT / "figures"  # written only by the batch's reference run
INTERACTIVE_DIR = PROJECT_ROOT / "build" / "notebooks" / "interactive"

_mode: dict[str, bool] = {}

#: width of everything a notebook prints (tables and verdict lines fit the page)
PRINT_WIDTH = 100
#: the files a notebook writes to figures/
FIGURE_SUFFIXES = (".png", ".gif", ".mp4")


def env_wants_quick() -> bool:
    return any(env_flag(v) for v in ("CI", "VISRL_QUICK"))


def resolve_quick(quick: bool | None) -> bool:
    """The notebook's mode (None: from the environment), remembered for :func:`current_quick`."""
    check_bool("quick", quick, allow_none=True)
    resolved = env_wants_quick() if quick is None else bool(quick)
    _mode["quick"] = resolved
    use_page_width()
    print(f"mode: {'quick' if resolved else 'full'}")
    return resolved


def use_page_width() -> None:
    """Print tables at :data:`PRINT_WIDTH` with every text cell whole (pandas would cut those over 50 characters)."""
    pd.set_option("display.width", PRINT_WIDTH)
    pd.set_option("display.max_colwidth", None)
    pd.set_option("display.max_rows", 200)  # pandas' default of 60 hides the middle rows of longer tables


def print_rules(rules: pd.DataFrame) -> None:
    """Print a notebook's declared rules as wrapped bullet lines (a table of them would be too wide)."""
    for r in rules.itertuples(index=False):
        print(textwrap.fill(f"- {r[0]}: {r[1]}", width=PRINT_WIDTH, subsequent_indent="    "))


def say(*parts) -> None:
    text = " ".join(str(p) for p in parts)
    print(textwrap.fill(text, PRINT_WIDTH, subsequent_indent="  ", break_long_words=False, break_on_hyphens=False))


CONCLUSION_MARK = "**Conclusion.**"


def notebook_conclusions(path: str | os.PathLike) -> dict[str, str]:
    """The ``**Conclusion.**`` markdown cells keyed by the heading above each (a ValueError if one heading has two)."""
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


def resolve_outputs(notebook: str, quick: bool, figures_dir=None, findings_path=None) -> tuple[str, str]:
    """Figures folder and findings path: as given (the batch), else ``build/notebooks/interactive/<name>-<mode>/``."""
    folder = INTERACTIVE_DIR / f"{notebook}-{'quick' if quick else 'full'}"
    figures = Path(figures_dir) if figures_dir is not None else folder / "figures"
    findings = Path(findings_path) if findings_path is not None else folder / f"{notebook}.findings.json"
    _mode["figures_dir"] = figures
    say(f"this run writes its figures to {figures}/ and its findings ({findings.name}) to {findings.parent}/")
    return str(figures), str(findings)


def figures_folder(figures_dir: str | os.PathLike | None = None) -> Path:
    if figures_dir is not None:
        return Path(figures_dir)
    if "figures_dir" not in _mode:
        raise ValueError("figures_dir must be given: no notebook run has resolved its output folder")
    return _mode["figures_dir"]


def save_figure(fig, name: str, figures_dir: str | os.PathLike | None = None, *, dpi: int = 120) -> Path:
    """Save ``fig`` as ``<figures_dir>/<name>.png`` atomically, labels as PNG text; refused without title or labels
    (checked on the figure as saved, whose drawing made its tick labels: one layout less than drawing it for the check)."""
    path = figures_folder(figures_dir) / f"{name}.png"
    axes = [{"title": ax.get_title().strip(), "xlabel": ax.get_xlabel(), "ylabel": ax.get_ylabel()} for ax in fig.axes]
    with atomic_path(path) as tmp:  # a refused figure's file is removed
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight", metadata={"Title": title_of(fig), AXES_KEY: json.dumps(axes)})
        if missing := missing_labels(fig, drawn=True):  # refused in every mode: a figure a referee would send back
            raise ValueError(f"figure {name!r} lacks what a reader needs: {'; '.join(missing)}")
    return path


#: the PNG text chunk that holds the axes' titles and labels (JSON, one entry per axes)
AXES_KEY = "visrl:axes"


def title_of(fig) -> str:
    """The figure's suptitle, else its axes' titles joined by " | " ("" when there is none)."""
    sup = getattr(fig, "_suptitle", None)
    if sup is not None and sup.get_text().strip():
        return sup.get_text().strip()
    titles = [ax.get_title(loc).strip() for ax in fig.axes for loc in ("center", "left", "right")]
    return " | ".join(t for t in titles if t)


def missing_labels(fig, drawn: bool = False) -> list[str]:
    """What a reader would miss: the title, and the label of each axis showing ticks unlabelled by itself, a sharing
    panel or the figure. ``drawn``: the figure was just drawn (saved), so its tick labels are current."""
    if not drawn:  # tick labels (and which shared panels hide theirs) exist only once drawn; no pixels
        fig.draw_without_rendering()
    missing = [] if title_of(fig) else ["title"]
    sup = {w: getattr(fig, f"_sup{w}label", None) for w in "xy"}
    for k, ax in enumerate(fig.axes):
        if not ax.get_visible() or not ax.axison:
            continue
        for which, axis, shared in (("x", ax.xaxis, ax.get_shared_x_axes()), ("y", ax.yaxis, ax.get_shared_y_axes())):
            has_sup = sup[which] is not None and sup[which].get_text().strip()
            # hidden tick labels of shared panels do not count; a label may sit on any panel sharing the axis (or ax)
            ticks = any(t.get_visible() and t.get_text().strip() for t in axis.get_ticklabels())
            labelled = any(getattr(a, f"get_{which}label")().strip() for a in shared.get_siblings(ax))
            if ticks and not has_sup and not labelled:
                missing.append(f"axes {k} ({ax.get_title() or 'untitled'}): {which} label")
    return missing

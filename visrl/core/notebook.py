"""Small helpers every notebook uses: quick/full mode, figure saving, findings.

Each notebook has one cell tagged ``parameters`` (papermill) with ``quick = None``; the next
cell calls :func:`resolve_quick`. ``quick=None`` means "quick if the environment variable
``CI`` or ``VISRL_QUICK`` is set", which is how the test suite (nbval) and CI get small
runs without editing the notebook, while a researcher opening it in JupyterLab gets the
thesis' scale. ``python -m visrl.batch --quick`` passes ``quick=True`` explicitly.

Findings: each notebook judges the thesis' claims for its chapter with :class:`Findings`
(verdicts "reproduced", "not reproduced", "not shown", "not tested"; tests :class:`Difference`,
:class:`Equivalence`, :class:`Ratio`, :class:`RankOrder`) and writes them, with its
side-by-side tables, figures, result hashes and conclusions, as JSON (version 2) for the
batch and docs/results.md.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import textwrap
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats as scipy_stats

from visrl.core.figure_text import check_labels, png_metadata
from visrl.core.io import atomic_path, atomic_write
from visrl.core.seeding import make_rng
from visrl.core.stats import holm, mean_ci, runs_needed_for_effect, t_quantile, t_sf, tost_from_summary
from visrl.core.validation import check_bool, check_choice, check_int, check_range

PROJECT_ROOT = Path(__file__).resolve().parents[2]
FIGURES_DIR = PROJECT_ROOT / "figures"
"""the reference figures: written only by the batch's reference run (all notebooks, full mode, defaults)"""
INTERACTIVE_DIR = PROJECT_ROOT / "build" / "notebooks" / "interactive"

_FALSE = {"", "0", "false", "no", "off"}
_mode: dict[str, bool] = {}

#: width of everything a notebook prints (tables and verdict lines fit the page)
PRINT_WIDTH = 100


def env_wants_quick() -> bool:
    """True when ``CI`` or ``VISRL_QUICK`` is set to something other than 0/false/no/off."""
    return any(os.environ.get(v, "").strip().lower() not in _FALSE for v in ("CI", "VISRL_QUICK"))


def resolve_quick(quick: bool | None) -> bool:
    """Resolve the notebook's ``quick`` parameter (True, False, or None = from the environment).

    The result is remembered for :func:`current_quick`.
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


def printed_width(df: pd.DataFrame) -> int:
    """Characters of the longest line ``df`` prints as."""
    return max((len(line) for line in df.to_string().splitlines()), default=0)


def fits(df: pd.DataFrame, max_width: int = PRINT_WIDTH) -> bool:
    """True when ``df`` prints within ``max_width`` characters without pandas wrapping its
    columns (pandas wraps a few characters before the line is full)."""
    return printed_width(df) <= max_width and " \\\n" not in df.to_string(line_width=max_width)


#: the longest table a notebook prints whole (pandas' default of 60 hides the middle rows)
MAX_PRINTED_ROWS = 200


def use_page_width() -> None:
    """Print tables at :data:`PRINT_WIDTH` characters (pandas wraps wider ones in blocks of
    columns), with every text cell whole (pandas would cut those over 50 characters) and up to
    :data:`MAX_PRINTED_ROWS` rows; every notebook calls it when it resolves its mode."""
    pd.set_option("display.width", PRINT_WIDTH)
    pd.set_option("display.max_colwidth", None)
    pd.set_option("display.max_rows", MAX_PRINTED_ROWS)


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


def run_folder(notebook: str, quick: bool) -> Path:
    """The folder of a run that was not told where to write (JupyterLab, papermill by hand, nbval):
    ``build/notebooks/interactive/<notebook>-<mode>/``, never ``figures/`` (only the batch's
    reference run publishes there)."""
    return INTERACTIVE_DIR / f"{notebook}-{'quick' if quick else 'full'}"


def resolve_outputs(notebook: str, quick: bool, figures_dir=None, findings_path=None) -> tuple[str, str]:
    """The run's figures folder and findings JSON path: as given (the batch gives both), else under
    :func:`run_folder`. Prints where they go (one line) and remembers the folder for
    :func:`save_figure`."""
    folder = run_folder(notebook, quick)
    figures = Path(figures_dir) if figures_dir is not None else folder / "figures"
    findings = Path(findings_path) if findings_path is not None else folder / f"{notebook}.findings.json"
    _mode["figures_dir"] = figures
    say(f"this run writes its figures to {figures}/ and its findings ({findings.name}) to {findings.parent}/")
    return str(figures), str(findings)


def figures_folder(figures_dir: str | os.PathLike | None = None) -> Path:
    """``figures_dir``, else the folder the notebook's run resolved (:func:`resolve_outputs`)."""
    if figures_dir is not None:
        return Path(figures_dir)
    if "figures_dir" not in _mode:
        raise ValueError("figures_dir must be given: no notebook run has resolved its output folder")
    return _mode["figures_dir"]


def save_figure(fig, name: str, figures_dir: str | os.PathLike | None = None, *, dpi: int = 120) -> Path:
    """Save ``fig`` as ``<figures_dir>/<name>.png`` (atomically) and return the path; ``None``: the
    run's folder (:func:`figures_folder`).

    A figure without a title or with an unlabelled axis is refused
    (:func:`visrl.core.figure_text.check_labels`); the PNG carries its title and labels as text.
    """
    check_labels(fig, name)  # refused in every mode: a figure a referee would send back
    path = figures_folder(figures_dir) / f"{name}.png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight", metadata=png_metadata(fig))
    return path


# ============================================================================ findings
#
# Every claim of a notebook's chapter gets one of four verdicts (see :class:`Findings`):
#
# - "reproduced": the evidence supports the claim at the notebook's (Holm-corrected) level;
# - "not reproduced": the evidence goes the other way;
# - "not shown": the interval allows both (``runs_needed`` estimates how many runs per group
#   would decide it), also when there are too few runs for an interval (n < 2);
# - "not tested": the notebook does not measure it (the reason is the evidence).
#
# All tests take ONE VALUE PER RUN (resampling and intervals are by run: episodes of one run
# are not independent). Which test a claim gets:
#
# - :class:`Difference`: "A is larger / smaller than B" (Welch t or permutation p-value);
# - :class:`Equivalence`: "A and B do not differ" -- reproduced only by TOST against a margin
#   declared before the numbers, otherwise at most "not shown";
# - :class:`Ratio`: "A is about k times B" -- the factor's interval against a declared band;
# - :class:`RankOrder`: "A < B < C" -- every adjacent pair in the claimed direction;
# - :class:`Verdict` (a judgement argued in the evidence text) and :class:`NotTested`.

VERDICTS = ("reproduced", "not reproduced", "not shown", "not tested")
ALPHA = 0.05
#: the power a notebook must declare for a ``robust=True`` claim to be asserted
POWER_REQUIRED = 0.8
#: fewest runs per group for a bootstrap interval of a ratio (fewer: the claim is "not shown")
MIN_RUNS_BOOTSTRAP = 5
#: the files a notebook writes to figures/
FIGURE_SUFFIXES = (".png", ".gif", ".mp4")


def _fmt(x: float) -> str:
    """A number as a reader wants it: 15,839 / 14.9 / 0.352."""
    if x is None or not np.isfinite(x):
        return "nan"
    a = abs(x)
    if a >= 1000:
        return f"{x:,.0f}"
    if a >= 10:
        return f"{x:.1f}"
    return f"{x:.3g}"


def _ci_text(m: float, lo: float, hi: float) -> str:
    return f"{_fmt(m)} [{_fmt(lo)}, {_fmt(hi)}]" if np.isfinite(lo) else f"{_fmt(m)} (no interval)"


def _values(name: str, v) -> np.ndarray:
    a = np.asarray(v, dtype=float).ravel()
    return a[np.isfinite(a)]


def _p_text(p: float | None, floor: int | None = None) -> str:
    if p is None or not np.isfinite(p):
        return ""
    if floor is not None and p <= 1.0 / floor + 1e-15:
        return f"< 1/{floor}"
    return f"{p:.2g}" if p >= 1e-4 else f"{p:.1e}"


@dataclass
class Outcome:
    """What a test found; ``decide(p)`` gives the verdict for the (Holm-corrected) p-value."""

    test: str
    evidence: str
    decide: Callable[[float | None], str]
    p_value: float | None = None
    p_floor: int | None = None
    """N + 1 for a permutation test of N permutations (its smallest possible p-value is 1/(N+1))"""
    margin: Any = None
    runs_needed: int | None = None


def _too_few(test: str, ns: Sequence[int], margin=None) -> Outcome:
    return Outcome(
        test, f"too few runs for an interval (n = {', '.join(map(str, ns))})", lambda p: "not shown", margin=margin
    )


def _diff_stats(a: np.ndarray, b: np.ndarray | float, paired: bool) -> tuple[float, float, float, float]:
    """(difference of means, its standard error, degrees of freedom, sd for the power estimate)."""
    if np.ndim(b) == 0 or paired:
        x = a - b
        n = x.size
        sd = float(x.std(ddof=1))
        return float(x.mean()), sd / math.sqrt(n), n - 1.0, sd
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    se = math.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1)) if se > 0 else a.size + b.size - 2.0
    sd = math.sqrt((a.var(ddof=1) + b.var(ddof=1)) / 2)
    return float(a.mean() - b.mean()), se, float(df), sd


def _t_p_two_sided(d: float, se: float, df: float) -> float:
    if se == 0:
        return 1.0 if d == 0 else 0.0
    return min(1.0, 2.0 * t_sf(abs(d) / se, df))


def _permutation_p(a: np.ndarray, b: np.ndarray | float, paired: bool, n_permutations: int, seed) -> float:
    """Two-sided permutation p-value of the difference of means: (1 + #|d*| >= |d|) / (1 + N).

    Unpaired: the group labels are permuted over runs; paired (or ``b`` a number): the signs
    of the per-run differences are flipped."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(int(seed))
    rng = make_rng(ss)
    one_sample = paired or np.ndim(b) == 0
    x = a - b if one_sample else np.concatenate([a, b])
    obs = abs(x.mean()) if one_sample else abs(a.mean() - b.mean())
    tol = 1e-12 * max(obs, 1e-300)
    hits, done = 0, 0
    while done < n_permutations:
        k = min(2000, n_permutations - done)
        if one_sample:
            stat = np.abs((x[None] * rng.choice([-1.0, 1.0], size=(k, x.size))).mean(axis=1))
        else:
            perm = rng.permuted(np.broadcast_to(x, (k, x.size)), axis=1)
            stat = np.abs(perm[:, : a.size].mean(axis=1) - perm[:, a.size :].mean(axis=1))
        hits += int(np.sum(stat >= obs - tol))
        done += k
    return (1 + hits) / (1 + n_permutations)


@dataclass
class Difference:
    """Claim: mean(a) > mean(b) (``direction="greater"``) or < (``"less"``), one value per run.

    ``b`` may be a number (a fixed reference, e.g. a deterministic controller). The p-value is
    two-sided (Welch t, or a seeded permutation test with ``test="permutation"``); with the
    Holm-corrected p below alpha the verdict follows the sign of the difference.
    """

    a: Any
    b: Any
    direction: str = "greater"
    test: str = "welch"
    paired: bool = False
    labels: tuple[str, str] = ("a", "b")
    n_permutations: int = 9999
    seed: Any = 0

    def evaluate(self, alpha: float) -> Outcome:
        check_choice("direction", self.direction, ("greater", "less"))
        check_choice("test", self.test, ("welch", "permutation"))
        a = _values("a", self.a)
        b = float(self.b) if np.ndim(self.b) == 0 else _values("b", self.b)
        if self.paired and (np.ndim(b) == 0 or a.size != b.size):
            raise ValueError("paired=True needs a and b of the same length (one value per run, same seeds)")
        name = f"{self.test} ({'paired' if self.paired else 'one-sample' if np.ndim(b) == 0 else 'two-sample'})"
        ns = [a.size] + ([] if np.ndim(b) == 0 else [b.size])
        if min(ns) < 2:
            return _too_few(name, ns)
        d, se, df, sd = _diff_stats(a, b, self.paired)
        h = float(t_quantile(1 - alpha / 2, df) * se) if se > 0 else 0.0
        la, lb = self.labels
        mb = b if np.ndim(b) == 0 else mean_ci(b)
        text = (
            f"{la} {_ci_text(*mean_ci(a))} vs {lb} {_fmt(mb) if np.ndim(b) == 0 else _ci_text(*mb)}; "
            f"difference {_ci_text(d, d - h, d + h)} (n = {', '.join(map(str, ns))})"
        )
        floor = None
        if self.test == "permutation":
            check_int("n_permutations", self.n_permutations, min_value=1)
            p = _permutation_p(a, b, self.paired, self.n_permutations, self.seed)
            floor = self.n_permutations + 1
        else:
            p = _t_p_two_sided(d, se, df)
        want = 1 if self.direction == "greater" else -1
        sign = int(np.sign(d))

        def decide(p_adj, sign=sign, want=want):
            if p_adj is not None and p_adj < alpha and sign != 0:
                return "reproduced" if sign == want else "not reproduced"
            return "not shown"

        return Outcome(
            name,
            text,
            decide,
            p_value=p,
            p_floor=floor,
            runs_needed=runs_needed_for_effect(d, sd, alpha, paired=self.paired or np.ndim(b) == 0),
        )


@dataclass
class Equivalence:
    """Claim: mean(a) and mean(b) do not differ by more than ``margin`` (absolute, in the
    values' unit, DECLARED BEFORE THE NUMBERS, e.g. in the notebook's parameters).

    TOST (two one-sided t tests): reproduced when the Holm-corrected TOST p is below alpha;
    not reproduced when the 95% interval of the difference lies wholly outside +-margin;
    otherwise not shown. ``b`` may be a number.
    """

    a: Any
    b: Any
    margin: float = float("nan")
    paired: bool = False
    labels: tuple[str, str] = ("a", "b")

    def evaluate(self, alpha: float) -> Outcome:
        margin = check_range("margin", self.margin, 0.0, math.inf, lo_open=True)
        a = _values("a", self.a)
        b = float(self.b) if np.ndim(self.b) == 0 else _values("b", self.b)
        ns = [a.size] + ([] if np.ndim(b) == 0 else [b.size])
        if min(ns) < 2:
            return _too_few("TOST", ns, margin)
        d, se, df, sd = _diff_stats(a, b, self.paired)
        h = float(t_quantile(1 - alpha / 2, df) * se) if se > 0 else 0.0
        p = tost_from_summary(d, se, df, margin)
        lo, hi = d - h, d + h
        la, lb = self.labels
        text = f"{la} - {lb} = {_ci_text(d, lo, hi)}, margin +-{_fmt(margin)} (n = {', '.join(map(str, ns))})"
        outside = lo > margin or hi < -margin

        def decide(p_adj):
            if p_adj is not None and p_adj < alpha:
                return "reproduced"
            return "not reproduced" if outside else "not shown"

        return Outcome(
            "TOST",
            text,
            decide,
            p_value=p,
            margin=margin,
            runs_needed=runs_needed_for_effect(d, sd, alpha, paired=self.paired or np.ndim(b) == 0, margin=margin),
        )


@dataclass
class Ratio:
    """Claim: mean(a) / mean(b) lies in ``band`` (e.g. "about twice as fast": (1.6, 2.5),
    declared before the numbers). One value per run; ``b`` may be a number.

    Interval: with ``b`` a number, the t interval of mean(a) divided by b; otherwise a seeded
    percentile bootstrap over runs (both groups resampled by run, jointly when ``paired``).
    Reproduced when the interval lies inside the band, not reproduced when it misses the band,
    otherwise not shown.
    """

    a: Any
    b: Any
    band: tuple[float, float] = (float("nan"), float("nan"))
    paired: bool = False
    labels: tuple[str, str] = ("a", "b")
    n_boot: int = 4999
    seed: Any = 0

    def evaluate(self, alpha: float) -> Outcome:
        lo_b, hi_b = (float(x) for x in self.band)
        if not (np.isfinite(lo_b) and np.isfinite(hi_b) and 0 < lo_b < hi_b):
            raise ValueError(f"band must be (low, high) with 0 < low < high; got {self.band!r}")
        a = _values("a", self.a)
        b = float(self.b) if np.ndim(self.b) == 0 else _values("b", self.b)
        ns = [a.size] + ([] if np.ndim(b) == 0 else [b.size])
        band_text = f"band [{_fmt(lo_b)}, {_fmt(hi_b)}]"
        if min(ns) < 2:
            return _too_few(f"ratio vs {band_text}", ns, margin=[lo_b, hi_b])
        if np.ndim(b) == 0:
            m, lo, hi = (x / b for x in mean_ci(a, 1 - alpha))
            if b < 0:
                lo, hi = hi, lo
            how = "t interval / reference"
        else:
            if min(ns) < MIN_RUNS_BOOTSTRAP:
                return _too_few(
                    f"ratio vs {band_text} (a bootstrap interval needs {MIN_RUNS_BOOTSTRAP} runs per group)",
                    ns,
                    margin=[lo_b, hi_b],
                )
            m = float(a.mean() / b.mean())
            ss = self.seed if isinstance(self.seed, np.random.SeedSequence) else np.random.SeedSequence(int(self.seed))
            with np.errstate(divide="ignore", invalid="ignore"):
                ci = scipy_stats.bootstrap(
                    (a, b),
                    lambda x, y, axis=-1: x.mean(axis=axis) / y.mean(axis=axis),
                    paired=self.paired,
                    vectorized=True,
                    n_resamples=self.n_boot,
                    confidence_level=1 - alpha,
                    method="percentile",
                    rng=make_rng(ss),
                )
            lo, hi = float(ci.confidence_interval.low), float(ci.confidence_interval.high)
            how = "bootstrap over runs"
        la, lb = self.labels
        text = f"{la} / {lb} = {_ci_text(m, lo, hi)} ({how}), {band_text} (n = {', '.join(map(str, ns))})"
        if lo >= lo_b and hi <= hi_b:
            verdict = "reproduced"
        elif hi < lo_b or lo > hi_b:
            verdict = "not reproduced"
        else:
            verdict = "not shown"
        needed = None
        if verdict == "not shown":
            n = min(ns)
            if lo_b <= m <= hi_b:  # the interval must shrink inside the band
                h, dist = max(m - lo, hi - m), min(m - lo_b, hi_b - m)
            else:  # it must shrink off the band
                h, dist = (m - lo, m - hi_b) if m > hi_b else (hi - m, lo_b - m)
            needed = max(2, int(math.ceil(n * (h / dist) ** 2))) if dist > 0 else None
        return Outcome(f"ratio vs {band_text}", text, lambda p: verdict, margin=[lo_b, hi_b], runs_needed=needed)


@dataclass
class RankOrder:
    """Claim: the groups' means rank as ``order`` (lowest first; ``descending=True``: highest
    first). One value per run per group.

    Every adjacent pair is tested (:class:`Difference`). If all pairs point the claimed way,
    the claim's p-value is the largest pair p (intersection-union test): reproduced when its
    Holm-corrected value is below alpha. If some pair points the other way, the p-value is the
    smallest such pair's p times their number (Bonferroni): below alpha means not reproduced.
    """

    groups: Mapping[str, Any]
    order: Sequence[str] = ()
    descending: bool = False
    test: str = "welch"
    n_permutations: int = 9999
    seed: Any = 0

    def evaluate(self, alpha: float) -> Outcome:
        order = list(self.order) or list(self.groups)
        missing = [g for g in order if g not in self.groups]
        if len(order) < 2 or missing:
            raise ValueError(f"order must name at least two of the groups {list(self.groups)}; missing {missing}")
        vals = {g: _values(g, self.groups[g]) for g in order}
        ns = [v.size for v in vals.values()]
        name = f"rank order ({self.test}, adjacent pairs)"
        if min(ns) < 2:
            return _too_few(name, ns)
        pairs = []
        for k, (g1, g2) in enumerate(itertools.pairwise(order)):
            o = Difference(
                vals[g1],
                vals[g2],
                "greater" if self.descending else "less",
                self.test,
                labels=(g1, g2),
                n_permutations=self.n_permutations,
                seed=_child_seed(self.seed, k),
            ).evaluate(alpha)
            right = o.decide(0.0) == "reproduced"
            pairs.append((g1, g2, o, right))
        sep = " > " if self.descending else " < "
        means = ", ".join(f"{g} {_ci_text(*mean_ci(v))}" for g, v in vals.items())
        wrong = [x for x in pairs if not x[3]]
        floor = self.n_permutations + 1 if self.test == "permutation" else None
        if not wrong:
            p = max(x[2].p_value for x in pairs)

            def decide(p_adj):
                return "reproduced" if p_adj is not None and p_adj < alpha else "not shown"

            needed = max((x[2].runs_needed or 0) for x in pairs) or None
        else:
            p = min(1.0, min(x[2].p_value for x in wrong) * len(wrong))

            def decide(p_adj):
                return "not reproduced" if p_adj is not None and p_adj < alpha else "not shown"

            needed = None
        pair_text = "; ".join(f"{g1}{sep}{g2}: p {_p_text(o.p_value, floor)}" for g1, g2, o, _ in pairs)
        text = f"claimed {sep.join(order)}; means {means}; pairs {pair_text}"
        return Outcome(name, text, decide, p_value=p, p_floor=floor, runs_needed=needed)


def _child_seed(seed, k: int) -> np.random.SeedSequence:
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(int(seed))
    return np.random.SeedSequence(ss.entropy, spawn_key=tuple(ss.spawn_key) + (k,))


@dataclass
class Verdict:
    """A verdict argued in words (for claims no test above fits), e.g. a qualitative pattern."""

    verdict: str
    evidence: str
    test: str = "judgement"

    def evaluate(self, alpha: float) -> Outcome:
        v = check_choice("verdict", self.verdict, VERDICTS)
        return Outcome(self.test, self.evidence, lambda p: v)


@dataclass
class NotTested:
    """The notebook does not test the claim; ``reason`` says why."""

    reason: str

    def evaluate(self, alpha: float) -> Outcome:
        if not str(self.reason).strip():
            raise ValueError("reason must say why the claim is not tested")
        return Outcome("none", str(self.reason), lambda p: "not tested")


@dataclass
class Claim:
    """One judged claim; the fields are those of the findings JSON (version 2)."""

    claim_id: str
    claim: str
    verdict: str
    evidence: str
    test: str = ""
    p_value: float | str | None = None
    p_holm: float | str | None = None
    margin: Any = None
    runs_needed: int | None = None
    robust: bool = False
    power: float | None = None
    """the power the notebook declared for this test at this size (None: not declared)"""
    outcome: Outcome | None = field(default=None, repr=False, compare=False)
    p_raw: float | None = field(default=None, repr=False)
    p_adj: float | None = field(default=None, repr=False)

    @property
    def name(self) -> str:  # the legacy Finding's name
        return self.claim

    @property
    def held(self) -> bool:  # the legacy Finding's held
        return self.verdict == "reproduced"

    def to_dict(self) -> dict:
        return {
            "claim_id": self.claim_id,
            "claim": self.claim,
            "verdict": self.verdict,
            "evidence": self.evidence,
            "test": self.test,
            "p_value": self.p_value,
            "p_holm": self.p_holm,
            "margin": self.margin,
            "runs_needed": self.runs_needed,
            "robust": self.robust,
        }


Finding = Claim  # the name earlier notebooks imported


def _json_number(x):
    if x is None or isinstance(x, str):
        return x
    if isinstance(x, (list, tuple)):
        return [_json_number(v) for v in x]
    if isinstance(x, (np.integer,)):
        return int(x)
    x = float(x)
    return x if np.isfinite(x) else None


def frame_hash(df: pd.DataFrame) -> str:
    """SHA-256 of a frame's values and index (``pd.util.hash_pandas_object``): same numbers, same hash."""
    if not isinstance(df, pd.DataFrame | pd.Series):
        raise ValueError(f"df must be a pandas DataFrame or Series; got {type(df).__name__}")
    return hashlib.sha256(pd.util.hash_pandas_object(df, index=True).values.tobytes()).hexdigest()


def _short(text: str, width: int) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= width else text[: width - 1] + "\u2026"


def _shown_p(p) -> str:
    """A p-value as printed under a verdict: two significant digits (the JSON keeps the full value)."""
    return _p_text(p) if isinstance(p, float) else str(p)


@dataclass
class Findings:
    """The thesis' claims for one notebook, each judged against what the notebook computed.

    ``judge(claim_id, claim, test)`` records a claim with a test (:class:`Difference`,
    :class:`Equivalence`, :class:`Ratio`, :class:`RankOrder`, :class:`Verdict`,
    :class:`NotTested`) and prints its verdict so far. p-values are Holm-corrected over every
    claim of the notebook that has one (``p_holm``); verdicts that depend on a p-value use the
    corrected one, so a later claim can turn an earlier "reproduced" into "not shown".
    :meth:`finalize` (called by :meth:`save`) fixes the verdicts and then asserts the claims
    judged with ``robust=True`` -- only that the verdict is not "not reproduced", and only where
    the notebook declared ``power`` >= 0.8 at the size it runs (say next to the claim where the
    power estimate comes from). A failed assert names the claim, the seed and the evidence.

    ``report(name, held, evidence, robust)`` is the earlier interface: held -> "reproduced",
    else "not reproduced"; with ``robust`` it asserts ``held`` at once.

    Besides claims: :meth:`compare` (side-by-side tables with the thesis, see
    :func:`visrl.analysis.tables.side_by_side`), :meth:`record_frame` (SHA-256 of a key result
    frame), :meth:`add_figure`, :meth:`conclude` (a study's closing paragraph). :meth:`save`
    writes the findings JSON version 2 (see the team contract); its ``findings`` list is kept
    for readers of version 1.
    """

    notebook: str
    seed: int | None = None
    params: dict = field(default_factory=dict)
    quick: bool | None = None
    alpha: float = ALPHA
    claims: list[Claim] = field(default_factory=list)
    comparisons: list[dict] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)
    result_hashes: dict = field(default_factory=dict)
    conclusions: dict = field(default_factory=dict)

    # ------------------------------------------------------------------ claims
    def _add(self, claim: Claim) -> Claim:
        self.claims = [c for c in self.claims if c.claim_id != claim.claim_id] + [claim]  # rerunning a cell replaces
        return claim

    def judge(
        self, claim_id: str, claim: str, test, *, robust: bool = False, power: float | None = None, evidence: str = ""
    ) -> Claim:
        """Judge one claim with ``test`` and record it (see the class docstring).

        ``evidence``: extra words put before the test's own evidence (e.g. which frame).
        ``power``: the notebook's estimate of the test's power at the size it runs; a
        ``robust`` claim is asserted (in :meth:`finalize`) only when it is >= 0.8.
        """
        if not str(claim_id).strip() or not str(claim).strip():
            raise ValueError("claim_id and claim must be non-empty strings")
        check_bool("robust", robust)
        if power is not None:
            power = check_range("power", power, 0.0, 1.0)
        if not hasattr(test, "evaluate"):
            raise ValueError(
                f"test must be Difference, Equivalence, Ratio, RankOrder, Verdict or NotTested; got {test!r}"
            )
        out = test.evaluate(self.alpha)
        text = f"{evidence.strip()}; {out.evidence}" if evidence.strip() else out.evidence
        c = Claim(
            str(claim_id),
            str(claim),
            out.decide(None),
            text,
            out.test,
            margin=out.margin,
            robust=robust,
            power=power,
            outcome=out,
            p_raw=out.p_value,
        )
        self._add(c)
        self._update()
        ptxt = f"; p = {_shown_p(c.p_value)}, Holm {_shown_p(c.p_holm)}" if c.p_value is not None else ""
        need = (
            f"; about {c.runs_needed} runs per group would decide it"
            if c.verdict == "not shown" and c.runs_needed
            else ""
        )
        print(_wrapped(f"[{c.verdict.upper()}] {claim_id}: {claim}"))
        print(_wrapped(f"evidence: {c.evidence}{ptxt}{need}", indent="    "))
        if robust and (power is None or power < POWER_REQUIRED):
            print(f"    (robust claim not asserted: declared power {power} < {POWER_REQUIRED} at this size)")
        return c

    def not_tested(self, claim_id: str, claim: str, reason: str) -> Claim:
        """Shorthand for ``judge(claim_id, claim, NotTested(reason))``."""
        return self.judge(claim_id, claim, NotTested(reason))

    def report(self, name: str, held: bool, evidence: str, robust: bool = False) -> Claim:
        """The earlier interface: a plain held / not held statement (see the class docstring)."""
        held = bool(held)
        c = Claim(name, name, "reproduced" if held else "not reproduced", evidence, "reported", robust=robust)
        self._add(c)
        verdict = "HOLDS here" if held else "DOES NOT HOLD here"
        print(_wrapped(f"[{verdict}] {name}"))
        print(_wrapped(f"evidence: {evidence}", indent="    "))
        if robust:
            assert held, f"robust finding failed: {name} ({evidence})"
        return c

    def _update(self) -> None:
        """Holm-correct every claim's p-value and re-derive the verdicts that depend on it."""
        with_p = [c for c in self.claims if c.p_raw is not None and np.isfinite(c.p_raw)]
        adj = holm([c.p_raw for c in with_p]) if with_p else []
        for c, pa in zip(with_p, adj):
            c.p_adj = float(pa)
            floor = c.outcome.p_floor if c.outcome else None
            c.p_value = _p_text(c.p_raw, floor) if floor and c.p_raw <= 1.0 / floor + 1e-15 else float(c.p_raw)
            k = round(pa * floor) if floor else 0
            c.p_holm = f"< {k}/{floor}" if floor and c.p_raw <= 1.0 / floor + 1e-15 and pa < 1 else float(pa)
        for c in self.claims:
            if c.outcome is not None:
                c.verdict = c.outcome.decide(c.p_adj)
                c.runs_needed = c.outcome.runs_needed if c.verdict == "not shown" else None

    def finalize(self) -> list[Claim]:
        """Fix the verdicts (Holm over all claims) and assert the powered robust claims."""
        self._update()
        for c in self.claims:
            if c.robust and c.outcome is not None and c.power is not None and c.power >= POWER_REQUIRED:
                assert c.verdict != "not reproduced", (
                    f"robust claim failed: {c.claim_id} ({c.claim}) at seed {self.seed}: verdict {c.verdict!r}; "
                    f"evidence: {c.evidence}; p = {c.p_value}, Holm {c.p_holm}"
                )
        return self.claims

    @property
    def items(self) -> list[Claim]:
        return self.claims

    @property
    def n_held(self) -> int:
        return sum(c.verdict == "reproduced" for c in self.claims)

    def verdict_counts(self) -> dict[str, int]:
        self._update()
        return {v: sum(c.verdict == v for c in self.claims) for v in VERDICTS}

    # ------------------------------------------------------------------ other results
    def compare(self, table: dict) -> dict:
        """Record a side-by-side table (the dict :func:`visrl.analysis.tables.side_by_side` returns)."""
        need = {"table_id", "title", "rule", "rows"}
        if not isinstance(table, dict) or not need <= set(table):
            raise ValueError(f"table must be a dict with the keys {sorted(need)}")
        self.comparisons = [t for t in self.comparisons if t["table_id"] != table["table_id"]] + [table]
        return table

    def record_frame(self, name: str, df: pd.DataFrame) -> str:
        """Store the SHA-256 of a key result frame under ``name`` (for the reproducibility manifest)."""
        self.result_hashes[str(name)] = h = frame_hash(df)
        return h

    def add_figure(self, name) -> str:
        """Record a figure or animation of ``figures/`` (its name, or the path :func:`save_figure` or
        :func:`visrl.plots.animation.save_animation` returned); a bare name means a ``.png``."""
        if name is None:
            raise ValueError("name must be a figure name or path; got None")
        fname = Path(name).name
        if Path(fname).suffix not in FIGURE_SUFFIXES:
            fname += ".png"
        if fname not in self.figures:
            self.figures.append(fname)
        return fname

    def conclude(self, study: str, paragraph: str) -> str:
        """Record the closing paragraph (2 to 4 sentences) of ``study``."""
        text = " ".join(str(paragraph).split())
        if not text:
            raise ValueError("paragraph must not be empty")
        self.conclusions[str(study)] = text
        return text

    # ------------------------------------------------------------------ display and JSON
    def table(self, width: int = 100) -> pd.DataFrame:
        """The claims as a narrow frame (printed lines at most ``width`` characters): claim_id,
        verdict, p_holm, runs_needed, and the claim and evidence shortened (full text:
        :meth:`styled` or the JSON). The legacy columns ``name``, ``held`` are kept."""
        self._update()
        rows = []
        for c in self.claims:
            ph = c.p_holm if isinstance(c.p_holm, str) else ("" if c.p_holm is None else f"{c.p_holm:.2g}")
            rows.append(
                {
                    "claim_id": c.claim_id,
                    "verdict": c.verdict,
                    "p_holm": ph,
                    "runs": "" if c.runs_needed is None else str(c.runs_needed),
                    "name": c.claim,
                    "evidence": c.evidence,
                    "held": c.held,
                }
            )
        df = pd.DataFrame(rows, columns=["claim_id", "verdict", "p_holm", "runs", "name", "evidence", "held"])
        if df.empty:
            return df
        df["claim_id"] = [_short(x, 24) for x in df["claim_id"]]
        fixed = sum(
            max(df[c].astype(str).str.len().max(), len(c)) + 2
            for c in ("claim_id", "verdict", "p_holm", "runs", "held")
        )
        fixed += len(str(len(df))) + 1
        room = max(width - fixed, 20)
        df["name"] = [_short(x, room // 2 - 2) for x in df["name"]]
        df["evidence"] = [_short(x, room - room // 2 - 2) for x in df["evidence"]]
        return fit_width(df, width, ["name", "evidence"])

    def styled(self):
        """The claims with their full text as a styled HTML table (wrapping, verdict colours)."""
        self._update()
        df = pd.DataFrame(
            [
                {
                    "claim": f"{c.claim_id}: {c.claim}",
                    "verdict": c.verdict,
                    "evidence": c.evidence,
                    "p (Holm)": "" if c.p_holm is None else str(c.p_holm),
                    "runs needed": "" if c.runs_needed is None else c.runs_needed,
                }
                for c in self.claims
            ]
        )
        colours = {
            "reproduced": "#cfe8d8",
            "not reproduced": "#f6d0c4",
            "not shown": "#f2e6b8",
            "not tested": "#e0e0e0",
        }
        st = df.style.hide(axis="index").set_properties(**{"text-align": "left", "white-space": "normal"})
        if len(df):
            st = st.map(lambda v: f"background-color: {colours.get(v, '')}", subset=["verdict"])
            st = st.set_properties(subset=["evidence"], **{"max-width": "32em"})
        return st

    def to_dict(self) -> dict:
        self._update()
        quick = self.quick if self.quick is not None else _mode.get("quick")
        claims = []
        for c in self.claims:
            d = c.to_dict()
            for k in ("p_value", "p_holm", "margin"):
                d[k] = _json_number(d[k])
            claims.append(d)
        return {
            "version": 2,
            "notebook": self.notebook,
            "quick": quick,
            "seed": self.seed,
            "params": json.loads(json.dumps(self.params, default=str)),
            "claims": claims,
            "comparisons": json.loads(json.dumps(self.comparisons, default=_json_default)),
            "figures": list(self.figures),
            "result_hashes": dict(self.result_hashes),
            "conclusions": dict(self.conclusions),
            # version-1 view, read by the batch summary until it reads "claims"
            "findings": [
                {"name": c.claim, "held": c.held, "evidence": c.evidence, "robust": c.robust} for c in self.claims
            ],
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, allow_nan=False)

    def save(self, path: str | os.PathLike | None) -> Path | None:
        """Finalize (see :meth:`finalize`) and write the findings JSON to ``path`` (atomically);
        ``None`` writes nothing (but still finalizes)."""
        self.finalize()
        if path is None:
            return None
        return atomic_write(path, self.to_json())


def _json_default(x):
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return _json_number(float(x))
    if isinstance(x, np.bool_):
        return bool(x)
    return str(x)


def load_findings(path: str | os.PathLike) -> dict:
    return json.loads(Path(path).read_text())

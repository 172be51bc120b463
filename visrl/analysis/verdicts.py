"""The tests a judged claim gets (one per claim form, declared before the numbers) and their :data:`VERDICTS`:
"reproduced" (supported at the notebook's Holm-corrected level), "not reproduced" (the evidence goes the other way),
"not shown" (the interval allows both, or n < 2), "not tested" (the reason is the evidence). Every test takes ONE
VALUE PER RUN: episodes of one run are not independent."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats as scipy_stats

from visrl.core.seeding import make_rng
from visrl.core.stats import (
    bootstrap_ci,
    bootstrap_interval,
    finite_values,
    mean_ci,
    runs_needed_for_effect,
    t_half_width,
    t_p_two_sided,
    tost_p,
)
from visrl.core.validation import check_choice, check_int, check_range

VERDICTS = ("reproduced", "not reproduced", "not shown", "not tested")
ALPHA = 0.05
#: the power a notebook must declare for a ``robust=True`` claim to be asserted
POWER_REQUIRED = 0.8
#: fewest runs per group for a bootstrap interval of a ratio (fewer: the claim is "not shown")
MIN_RUNS_BOOTSTRAP = 5
#: bootstrap resamples of the ratio and median-difference intervals
N_BOOT = 4999


def as_seed_seq(seed) -> np.random.SeedSequence:
    return seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(int(seed))


def fmt_value(x: float) -> str:
    """15,839 / 14.9 / 0.352."""
    if x is None or not np.isfinite(x):
        return "nan"
    return f"{x:,.0f}" if abs(x) >= 1000 else f"{x:.1f}" if abs(x) >= 10 else f"{x:.3g}"


def _ci_text(m: float, lo: float, hi: float) -> str:
    return f"{fmt_value(m)} [{fmt_value(lo)}, {fmt_value(hi)}]" if np.isfinite(lo) else f"{fmt_value(m)} (no interval)"


def _samples(a, b, paired: bool = False) -> tuple[np.ndarray, np.ndarray | float, list[int]]:
    a = finite_values(a)
    b = float(b) if np.ndim(b) == 0 else finite_values(b)
    if paired and (np.ndim(b) == 0 or a.size != b.size):
        raise ValueError("paired=True needs a and b of the same length (one value per run, same seeds)")
    return a, b, [a.size] + ([] if np.ndim(b) == 0 else [b.size])


def _n_text(ns: Sequence[int]) -> str:
    return f"(n = {', '.join(map(str, ns))})"


def by_sign(alpha: float, sign: int, want: int, tie: bool = False) -> Callable[[float | None], str]:
    """The verdict of a signed test: with the corrected p below alpha, the sign decides (a tie refutes)."""

    def decide(p_adj):
        if tie:
            return "not reproduced"
        if p_adj is not None and p_adj < alpha and sign != 0:
            return "reproduced" if sign == want else "not reproduced"
        return "not shown"

    return decide


def positive_mean_ci(values, alpha: float = ALPHA) -> tuple[float, float, float]:
    """(mean, low, high): the t interval, or a bootstrap for non-negative values whose t interval reaches below 0."""
    v = finite_values(values)
    m, lo, hi = mean_ci(v, 1 - alpha)
    if v.size >= 2 and v.min() >= 0 and lo < 0 and v.std() > 0:  # seeded: bootstrap_ci's SeedSequence(0)
        _, lo, hi = bootstrap_ci(v, np.mean, 1 - alpha, n_resamples=1999, method="percentile")
    return m, lo, hi


#: the smallest p-value a float test reports as a number (below it: "< 1e-300")
P_FLOOR_FLOAT = 1e-300


def _p_text(p: float | None, floor: int | None = None) -> str:
    """ "< 1/(N+1)" at a permutation test's resolution, "< 1e-300" below a float's, else 2 digits."""
    if p is None or not np.isfinite(p):
        return ""
    if floor is not None and p <= 1.0 / floor + 1e-15:
        return f"< 1/{floor}"
    if p < P_FLOOR_FLOAT:
        return "< 1e-300"
    return f"{p:.2g}" if p >= 1e-4 else f"{p:.1e}"


def runs_text(n: int | None) -> str:
    if not n:
        return ""
    r = int(float(f"{n:.2g}"))  # two significant digits: below 100, n itself
    tail = " (beyond any feasible study: the effect is negligible at this size)" if n > 10_000 else ""
    return f"about {r:,} runs per group would decide it{tail}"


def band_verdict(lo: float, hi: float, band: tuple[float, float]) -> str:
    """Inside the band "reproduced", wholly outside "not reproduced", else (or undefined) "not shown"."""
    blo, bhi = band
    if np.isfinite(lo) and blo <= lo and hi <= bhi:
        return "reproduced"
    return "not reproduced" if np.isfinite(lo) and (hi < blo or lo > bhi) else "not shown"


@dataclass
class Outcome:
    """What a test found; ``decide(p)`` gives the verdict for the (Holm-corrected) p-value."""

    test: str
    evidence: str
    decide: Callable[[float | None], str]
    p_value: float | None = None
    p_floor: int | None = None  # N + 1 for a permutation test of N permutations (its smallest p: 1/(N+1))
    margin: Any = None
    runs_needed: int | None = None


def _too_few(test: str, ns: Sequence[int], margin=None) -> Outcome:
    return Outcome(test, f"too few runs for an interval {_n_text(ns)}", lambda p: "not shown", margin=margin)


def _diff_stats(a: np.ndarray, b: np.ndarray | float, paired: bool) -> tuple[float, float, float, float]:
    """(difference of means, its standard error, degrees of freedom (Welch), sd for the power estimate)."""
    if np.ndim(b) == 0 or paired:
        x = a - b
        sd = float(x.std(ddof=1))
        return float(x.mean()), sd / math.sqrt(x.size), x.size - 1.0, sd
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    se = math.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1)) if se > 0 else a.size + b.size - 2.0
    sd = math.sqrt((a.var(ddof=1) + b.var(ddof=1)) / 2)
    return float(a.mean() - b.mean()), se, float(df), sd


def _permutation_p(a: np.ndarray, b: np.ndarray, n_permutations: int, seed) -> float:
    """Two-sided permutation p-value of the difference of means, (1 + #|d*| >= |d|) / (1 + N)."""
    rng = make_rng(as_seed_seq(seed))
    x = np.concatenate([a, b])
    obs = abs(a.mean() - b.mean())
    tol = 1e-12 * max(obs, 1e-300)
    hits = 0
    for done in range(0, n_permutations, 2000):  # in blocks of 2000 permutations
        perm = rng.permuted(np.broadcast_to(x, (min(2000, n_permutations - done), x.size)), axis=1)
        stat = np.abs(perm[:, : a.size].mean(axis=1) - perm[:, a.size :].mean(axis=1))
        hits += int(np.sum(stat >= obs - tol))
    return (1 + hits) / (1 + n_permutations)


@dataclass
class Difference:
    """Claim: mean(a) > mean(b) (``direction="greater"``) or <; ``b`` may be a number. Two-sided Welch t or a seeded
    permutation test; below alpha the sign of the difference decides."""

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
        a, b, ns = _samples(self.a, self.b, self.paired)
        if self.test == "permutation" and (self.paired or np.ndim(b) == 0):
            raise ValueError("test='permutation' permutes the runs of two groups: b must be values, paired=False")
        name = f"{self.test} ({'paired' if self.paired else 'one-sample' if np.ndim(b) == 0 else 'two-sample'})"
        if min(ns) < 2:
            return _too_few(name, ns)
        d, se, df, sd = _diff_stats(a, b, self.paired)
        h = t_half_width(se, df, alpha)
        la, lb = self.labels
        text = (
            f"{la} {_ci_text(*positive_mean_ci(a, alpha))} vs {lb} "
            f"{fmt_value(b) if np.ndim(b) == 0 else _ci_text(*positive_mean_ci(b, alpha))}; "
            f"difference {_ci_text(d, d - h, d + h)} {_n_text(ns)}"
        )
        if self.test == "permutation":
            check_int("n_permutations", self.n_permutations, min_value=1)
            p, floor = _permutation_p(a, b, self.n_permutations, self.seed), self.n_permutations + 1
        else:
            p, floor = t_p_two_sided(d, se, df), None
        decide = by_sign(alpha, int(np.sign(d)), 1 if self.direction == "greater" else -1)
        needed = runs_needed_for_effect(d, sd, alpha, paired=self.paired or np.ndim(b) == 0)
        return Outcome(name, text, decide, p_value=p, p_floor=floor, runs_needed=needed)


@dataclass
class Equivalence:
    """Claim: |mean(a) - mean(b)| < ``margin`` (DECLARED BEFORE THE NUMBERS). TOST below alpha: reproduced; the 95%
    interval wholly outside +-margin: not reproduced."""

    a: Any
    b: Any
    margin: float = float("nan")
    paired: bool = False
    labels: tuple[str, str] = ("a", "b")
    why: str = ""  # where the margin comes from (e.g. "the thesis reports steps to 0.1"), printed next to it

    def evaluate(self, alpha: float) -> Outcome:
        margin = check_range("margin", self.margin, 0.0, math.inf, lo_open=True)
        if not str(self.why).strip():
            raise ValueError("why must say where the equivalence margin comes from (e.g. the thesis' precision)")
        a, b, ns = _samples(self.a, self.b)
        if min(ns) < 2:
            return _too_few("TOST", ns, margin)
        d, se, df, sd = _diff_stats(a, b, self.paired)
        h = t_half_width(se, df, alpha)
        p = tost_p(d, se, df, margin)
        lo, hi = d - h, d + h
        la, lb = self.labels
        text = f"{la} - {lb} = {_ci_text(d, lo, hi)}, margin +-{fmt_value(margin)} ({self.why.strip()}) {_n_text(ns)}"
        outside = lo > margin or hi < -margin

        def decide(p_adj):
            if p_adj is not None and p_adj < alpha:
                return "reproduced"
            return "not reproduced" if outside else "not shown"

        needed = runs_needed_for_effect(d, sd, alpha, paired=self.paired or np.ndim(b) == 0, margin=margin)
        return Outcome("TOST", text, decide, p_value=p, margin=margin, runs_needed=needed)


def ratio_interval(a, b, n_boot: int = N_BOOT, seed=0, level: float = 0.95) -> tuple[float, float, float]:
    """mean(a) / mean(b) with a seeded percentile bootstrap interval over runs (NaN below 2 runs a group)."""
    a, b = finite_values(a), finite_values(b)
    if a.size < 2 or b.size < 2:
        return (float(a.mean() / b.mean()) if a.size and b.size else float("nan")), float("nan"), float("nan")
    ratio = lambda x, y, axis=-1: x.mean(axis=axis) / y.mean(axis=axis)  # noqa: E731
    lo, hi = bootstrap_interval((a, b), ratio, level=level, n_resamples=n_boot, seed_seq=as_seed_seq(seed))
    return float(a.mean() / b.mean()), lo, hi


@dataclass
class Ratio:
    """Claim: mean(a) / mean(b) lies in ``band`` (declared before the numbers): :func:`band_verdict` of the t interval
    over ``b`` a number, else of a seeded bootstrap over runs."""

    a: Any
    b: Any
    band: tuple[float, float] = (float("nan"), float("nan"))
    labels: tuple[str, str] = ("a", "b")
    seed: Any = 0

    def evaluate(self, alpha: float) -> Outcome:
        lo_b, hi_b = (float(x) for x in self.band)
        if not (np.isfinite(lo_b) and np.isfinite(hi_b) and 0 < lo_b < hi_b):
            raise ValueError(f"band must be (low, high) with 0 < low < high; got {self.band!r}")
        a, b, ns = _samples(self.a, self.b)
        band_text = f"band [{fmt_value(lo_b)}, {fmt_value(hi_b)}]"
        if min(ns) < 2:
            return _too_few(f"ratio vs {band_text}", ns, margin=[lo_b, hi_b])
        if np.ndim(b) == 0:
            m, lo, hi = (x / b for x in mean_ci(a, 1 - alpha))
            if b < 0:
                lo, hi = hi, lo
            how = "t interval / reference"
        else:
            if min(ns) < MIN_RUNS_BOOTSTRAP:
                needs = f"(a bootstrap interval needs {MIN_RUNS_BOOTSTRAP} runs per group)"
                return _too_few(f"ratio vs {band_text} {needs}", ns, margin=[lo_b, hi_b])
            m, lo, hi = ratio_interval(a, b, seed=self.seed, level=1 - alpha)
            how = "bootstrap over runs"
        la, lb = self.labels
        text = f"{la} / {lb} = {_ci_text(m, lo, hi)} ({how}), {band_text} {_n_text(ns)}"
        verdict = band_verdict(lo, hi, (lo_b, hi_b))
        needed = None
        if verdict == "not shown":
            if lo_b <= m <= hi_b:  # the interval must shrink inside the band
                h, dist = max(m - lo, hi - m), min(m - lo_b, hi_b - m)
            else:  # it must shrink off the band
                h, dist = (m - lo, m - hi_b) if m > hi_b else (hi - m, lo_b - m)
            needed = max(2, int(math.ceil(min(ns) * (h / dist) ** 2))) if dist > 0 else None
        return Outcome(f"ratio vs {band_text}", text, lambda p: verdict, margin=[lo_b, hi_b], runs_needed=needed)


@dataclass
class RankOrder:
    """Claim: the groups' means rank as ``order`` (lowest first; ``descending``: highest): :class:`AllOf` adjacent
    pairs."""

    groups: Mapping[str, Any]
    order: Sequence[str] = ()
    descending: bool = False

    def evaluate(self, alpha: float) -> Outcome:
        order = list(self.order) or list(self.groups)
        missing = [g for g in order if g not in self.groups]
        if len(order) < 2 or missing:
            raise ValueError(f"order must name at least two of the groups {list(self.groups)}; missing {missing}")
        sep, way = (" > ", "greater") if self.descending else (" < ", "less")
        pairs = {
            f"{g1}{sep}{g2}": Difference(self.groups[g1], self.groups[g2], way, labels=(g1, g2))
            for g1, g2 in itertools.pairwise(order)
        }
        out = AllOf(pairs).evaluate(alpha)
        out.test = "rank order (welch, adjacent pairs)"
        out.evidence = f"claimed {sep.join(order)}; {out.evidence}"
        return out


@dataclass
class AllOf:
    """A claim whose ``parts`` (label -> test) must all hold, e.g. "in all four conditions". Parts with a
    p-value form an intersection-union test: all pointing the claimed way, the claim's p is their
    largest; some pointing the other way, the smallest of those times their number (Bonferroni: not
    reproduced below alpha). A part without a p-value that is "not reproduced" refutes the claim."""

    parts: Mapping[str, Any]

    def evaluate(self, alpha: float) -> Outcome:
        if not self.parts:
            raise ValueError("parts must name at least one test")
        outs = {k: t.evaluate(alpha) for k, t in self.parts.items()}
        with_p = {k: o for k, o in outs.items() if o.p_value is not None and np.isfinite(o.p_value)}
        free = {k: o.decide(None) for k, o in outs.items() if k not in with_p}
        # a part refuted by its interval (a tie against "better") is not reproduced whatever its p-value
        free |= {k: "not reproduced" for k, o in with_p.items() if o.decide(1.0) == "not reproduced"}
        right = [k for k, o in with_p.items() if o.decide(0.0) == "reproduced"]
        wrong = [k for k, o in with_p.items() if o.decide(0.0) == "not reproduced"]
        undecided = len(right) + len(wrong) < len(with_p)
        if wrong:
            p = min(1.0, min(with_p[k].p_value for k in wrong) * len(wrong))
        elif with_p:
            p = max(with_p[k].p_value for k in right) if right else 1.0
        else:
            p = None
        free_wrong = any(v == "not reproduced" for v in free.values())
        free_all = all(v == "reproduced" for v in free.values())

        def decide(p_adj):
            if free_wrong or (wrong and p_adj is not None and p_adj < alpha):
                return "not reproduced"
            if wrong or undecided or not free_all or (with_p and not (p_adj is not None and p_adj < alpha)):
                return "not shown"
            return "reproduced"

        def part_text(k, o):
            ptxt = f", p {_p_text(o.p_value, o.p_floor)}" if o.p_value is not None and np.isfinite(o.p_value) else ""
            return f"{k}: {o.evidence}{ptxt}"

        names = ", ".join(sorted({o.test for o in outs.values()}))
        evidence = "; ".join(part_text(k, o) for k, o in outs.items())
        needed = max((o.runs_needed for o in outs.values() if o.runs_needed), default=None)
        return Outcome(f"all of ({names})", evidence, decide, p_value=p, runs_needed=needed)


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
    reason: str

    def evaluate(self, alpha: float) -> Outcome:
        if not str(self.reason).strip():
            raise ValueError("reason must say why the claim is not tested")
        return Outcome("none", str(self.reason), lambda p: "not tested")


@dataclass
class MedianDifference:
    """Claim: a's values are larger (``"greater"``) or smaller (``"less"``) than b's, for skewed values
    (step counts where one stuck run would decide a mean): two-sided Mann-Whitney U, or Wilcoxon on the
    per-run differences (``paired`` or ``b`` a number). Below alpha the sign of the median difference
    (the Hodges-Lehmann shift when the medians are equal) decides; a bootstrap interval of the median
    difference inside +-``tie_margin`` (justified by ``why``) is a tie: not reproduced, whatever p."""

    a: Any
    b: Any
    direction: str = "greater"
    paired: bool = False
    labels: tuple[str, str] = ("a", "b")
    seed: Any = 0
    tie_margin: float | None = None
    why: str = ""

    def evaluate(self, alpha: float) -> Outcome:
        check_choice("direction", self.direction, ("greater", "less"))
        a, b, ns = _samples(self.a, self.b, self.paired)
        one = self.paired or np.ndim(b) == 0
        name = "Wilcoxon signed-rank" if one else "Mann-Whitney U"
        if min(ns) < 2:
            return _too_few(name, ns)
        if one:
            x = a - b
            p = 1.0 if np.all(x == 0) else float(scipy_stats.wilcoxon(x, zero_method="zsplit").pvalue)
            shift = float(np.median(x))
            data, stat = (x,), lambda v, axis=-1: np.median(v, axis=axis)
            hl = float(np.median((x[:, None] + x[None, :])[np.triu_indices(x.size)] / 2))
        else:
            p = float(scipy_stats.mannwhitneyu(a, b, alternative="two-sided").pvalue)
            shift = float(np.median(a) - np.median(b))
            data, stat = (a, b), lambda u, v, axis=-1: np.median(u, axis=axis) - np.median(v, axis=axis)
            hl = float(np.median(a[:, None] - b[None, :]))
        spread = np.ptp(data[0]) > 0 or (len(data) > 1 and np.ptp(data[1]) > 0)
        lo, hi = shift, shift
        if spread:
            kw = dict(level=1 - alpha, n_resamples=N_BOOT, seed_seq=as_seed_seq(self.seed), paired=self.paired)
            lo, hi = bootstrap_interval(data, stat, **kw)
        la, lb = self.labels
        med_b = fmt_value(b) if np.ndim(b) == 0 else f"median {fmt_value(float(np.median(b)))}"
        text = (
            f"{la} median {fmt_value(float(np.median(a)))} vs {lb} {med_b}; median difference "
            f"{_ci_text(shift, lo, hi)} (bootstrap over runs); "
            f"{int(np.sum(a < (np.median(b) if np.ndim(b) else b)))} of {a.size} {la} runs below "
            f"{lb if np.ndim(b) == 0 else lb + ' median'} {_n_text(ns)}"
        )
        tie = False
        if self.tie_margin is not None:
            m = check_range("tie_margin", self.tie_margin, 0.0, math.inf, lo_open=True)
            if not str(self.why).strip():
                raise ValueError("why must say where the tie margin comes from (e.g. the thesis' precision)")
            tie = -m <= lo and hi <= m
            text += f"; tie if the interval lies within +-{fmt_value(m)} ({self.why.strip()}){': a tie' if tie else ''}"
        sign = int(np.sign(shift if shift != 0 else hl))
        decide = by_sign(alpha, sign, 1 if self.direction == "greater" else -1, tie)
        return Outcome(name, text, decide, p_value=p, margin=self.tie_margin)

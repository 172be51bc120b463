"""The ledgers before and after: verdict counts before issue 19, every verdict before and after issues
18 and 20, and every published value on the old defaults and the new ones, each against frozen rows of
``data/ledger/`` (its README says where each file comes from)."""

from __future__ import annotations

import csv
import math
import os
import re
from collections import Counter
from pathlib import Path

from visrl.analysis.claims import KINDS
from visrl.analysis.mdtable import fmt_number, md_table, short_condition, wrap
from visrl.analysis.thesis import published_value
from visrl.analysis.verdicts import VERDICTS, band_verdict
from visrl.core.notebook import PROJECT_ROOT
from visrl.core.validation import check_choice

#: the ledger's counts before issue 19 (all kinds mixed), with the commit they come from
BEFORE_CSV = PROJECT_ROOT / "data" / "ledger" / "before.csv"


def verdict_counts(findings: dict | None, kind: str = "thesis") -> dict[str, int]:
    """Items of ``kind`` per verdict, as the findings JSON counted them (all 0 without findings)."""
    check_choice("kind", kind, KINDS)
    counts = (findings or {}).get("counts", {}).get(kind, {})
    return {v: counts.get(v, 0) for v in VERDICTS}


def read_before(path: str | os.PathLike = BEFORE_CSV) -> dict[str, dict]:
    """The counts before issue 19 by notebook: the verdicts and ``source`` (file and commit)."""
    rows = read_csv_rows(path)
    need = {"notebook", "source", *VERDICTS}
    if not rows or not need <= set(rows[0]):
        raise ValueError(f"{Path(path).name} must have the columns {sorted(need)}")
    return {r["notebook"]: {**{v: int(r[v]) for v in VERDICTS}, "source": r["source"]} for r in rows}


def before_after(entries: list[dict], before: dict[str, dict]) -> str:
    """Thesis-claim counts of this run beside the ledger's before issue 19 (which mixed the kinds)."""
    rows = []
    total_a = dict.fromkeys(VERDICTS, 0)
    for e in entries:
        b, a = before.get(e["notebook"]), verdict_counts(e.get("findings"))
        for v in VERDICTS:
            total_a[v] += a[v]
        rows.append([e["notebook"], *("/".join(("–" if b is None else str(b[v]), str(a[v]))) for v in VERDICTS)])
    total_b = {v: sum(b[v] for b in before.values()) for v in VERDICTS}  # every notebook of the old ledger
    rows.append(["all", *(f"{total_b[v]}/{total_a[v]}" for v in VERDICTS)])
    sources = sorted({b["source"] for b in before.values()})
    caption = (
        "Before / after issue 19 (thesis claims only after; before, every judged item counted as a "
        f"claim; before: {', '.join(sources)})."
    )
    table = md_table(["notebook", *VERDICTS], rows, align=["l", "r", "r", "r", "r"], shrink=("notebook",))
    return wrap(caption) + "\n\n" + table


#: every verdict before and after the engines drew their random numbers in-kernel (issue 18), both frozen
#: (the defaults changed after that batch), and why a verdict flipped
STREAMS_BEFORE_CSV = PROJECT_ROOT / "data" / "ledger" / "before_streams.csv"
STREAMS_AFTER_CSV = PROJECT_ROOT / "data" / "ledger" / "after_streams.csv"
STREAM_FLIPS_CSV = PROJECT_ROOT / "data" / "ledger" / "stream_flips.csv"
#: why a verdict changed when the defaults followed the thesis' text (issue 20)
DEFAULT_FLIPS_CSV = PROJECT_ROOT / "data" / "ledger" / "default_flips.csv"

STREAMS_INTRO = (
    "Issue 18 moved the engines' random numbers into compiled code (counter-based SplitMix64 streams keyed by "
    "each run's SeedSequence instead of PCG64 generators buffered from Python), so every run drew new numbers. "
    "Both columns are frozen records of the two reference batches around that change, nothing else changed "
    "between them"
)
DEFAULTS_INTRO = (
    "Issue 20 made defaults follow the thesis' text (docs/method.md quotes each sentence; its §13 lists the "
    "changes), e.g. the gridworld's vision cells as regions of 3 x 3 grid cells (§4.1) and §6.1.1's fixed "
    "start for notebook 02's episodes-needed study. *Before* is the reference batch on the old defaults (the "
    "same streams), *after* is this run"
)


def read_csv_rows(path: str | os.PathLike) -> list[dict]:
    if not Path(path).exists():
        return []
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def run_claims(entries: list[dict]) -> dict[str, dict]:
    """This run's judged items by id."""
    return {c["claim_id"]: c for e in entries for c in (e.get("findings") or {}).get("claims", [])}


def verdicts_before_after(before: list[dict], after: dict[str, dict], reasons: dict[str, str], intro: str) -> str:
    """Every judged item's verdict in ``before`` beside ``after`` (by id), and for each flip both evidences
    and its written reason."""
    rows, flips = [], []
    for b in before:
        a = after.get(b["claim_id"])
        verdict = a["verdict"] if a else "not run"
        flip = verdict != b["verdict"]
        rows.append([b["notebook"][:2], b["claim_id"], b["kind"], b["verdict"], verdict, "flip" if flip else ""])
        if flip:
            flips.append((b, a))
    known = {b["claim_id"] for b in before}
    added = [c for cid, c in after.items() if cid not in known]
    source = before[0]["source"] if before else "?"
    out = [
        wrap(
            f"{intro}. {len(before) - len(flips)} of {len(before)} verdicts are unchanged, {len(flips)} "
            f"flipped (before: {source}).",
        ),
        "",
        md_table(["nb", "id", "kind", "before", "after", ""], rows, shrink=("id",)),
    ]
    if flips:
        out += ["", "Flips, with both evidences and the reason:", ""]
        for b, a in flips:
            reason = reasons.get(b["claim_id"], "no reason written yet")
            v, ev = (a["verdict"], a["evidence"]) if a else ("not run", "not run")
            text = (
                f"- **{b['claim_id']}**: before *{b['verdict']}*: {b['evidence']}; after *{v}*: {ev}. Reason: {reason}"
            )
            out.append(wrap(text, "  "))
    if added:
        out += [
            "",
            wrap(
                "Judged after but not before: " + ", ".join(f"{c['claim_id']} ({c['verdict']})" for c in added) + ".",
            ),
        ]
    return "\n".join(out)


#: every published value of the reference batch on the old defaults (docs/results.md at cc1a748), frozen by
#: tools/published_before.py: one row per table, task, condition and measure
PUBLISHED_BEFORE_CSV = PROJECT_ROOT / "data" / "ledger" / "published_before.csv"
PUBLISHED_TITLE = "Every published value on the old defaults and the new ones (issue 20)"
PUBLISHED_KEYS = ("table_id", "task", "condition", "measure")
#: the time ratio is judged as a claim (notebook 02), not a comparison table: its rows are read from the
#: claim's evidence, which verdicts.Ratio writes as "<part>: a / b = mean [low, high] (how), band [l, h] (n = N)"
TIME_RATIO = {"claim_id": "autopilot_twice_as_fast", "table_id": "§6.1: time ratio"}
TIME_RATIO_MEASURE = "time_ratio_agent_vs_autopilot"
_NUM = r"-?[\d,]*\.?\d+(?:e[-+]?\d+)?"
_RATIO_PART = re.compile(
    rf"(?:^|; )(?P<part>[^:;]+): [^;]*? = (?P<m>{_NUM}) \[(?P<lo>{_NUM}), (?P<hi>{_NUM})\] \([^)]*\), "
    rf"band \[(?P<blo>{_NUM}), (?P<bhi>{_NUM})\] \(n = (?P<n>\d+)\)"
)
MOVED = ("towards", "away", "within", "new", "not run")
#: the rule that says whether a published value moved, declared before any number is shown
MOVED_RULE = (
    "*moved*: the distance to the thesis is |ln(visrl / thesis)| (|visrl - thesis| / |thesis| for both the "
    "old and the new value where one of the three is not positive); a value moved *towards* the thesis when the new distance is smaller and the two 95% "
    "intervals do not overlap, *away* when it is larger and they do not overlap, and stayed *within* the "
    "intervals when they overlap (or a bound is missing)"
)


def time_ratio_rows(claim: dict | None) -> list[dict]:
    """The time ratio's rows (one per action set) from the claim's evidence, with the thesis' value
    (data/thesis/published.csv) and the verdict of its band rule per part."""
    if not claim:
        return []
    thesis = published_value("§6.1", "one_goal", "", TIME_RATIO_MEASURE)
    rows = []
    for m in _RATIO_PART.finditer(claim.get("evidence", "")):
        v = {k: float(m[k].replace(",", "")) for k in ("m", "lo", "hi", "blo", "bhi")}
        rows.append(
            {"table_id": TIME_RATIO["table_id"], "task": "one_goal", "condition": f"actions={m['part'].strip()}"}
            | {"measure": TIME_RATIO_MEASURE, "thesis": thesis, "visrl_mean": v["m"], "ci_low": v["lo"]}
            | {"ci_high": v["hi"], "n_runs": int(m["n"]), "ratio": v["m"] / thesis}
            | {"verdict": band_verdict(v["lo"], v["hi"], (v["blo"], v["bhi"]))}
        )
    return rows


def published_rows(entries: list[dict]) -> dict[tuple, dict]:
    """Every published value of a run by (table, task, condition, measure): the comparison tables'
    rows and the time ratio's."""
    rows = [r | {"table_id": t["table_id"]} for e in entries for t in (e.get("findings") or {}).get("comparisons", [])
            for r in t.get("rows", [])]  # fmt: skip
    rows += time_ratio_rows(run_claims(entries).get(TIME_RATIO["claim_id"]))
    return {tuple(str(r.get(k, "")) for k in PUBLISHED_KEYS): r for r in rows}


def _num(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


def moved(old: dict | None, new: dict | None) -> str:
    """Where a published value went from ``old`` to ``new`` under :data:`MOVED_RULE`."""
    if old is None or new is None:
        return "new" if old is None else "not run"
    thesis, (m0, lo0, hi0), (m1, lo1, hi1) = (
        _num(new["thesis"]),  # the old page rounded it
        *([_num(r[k]) for k in ("visrl_mean", "ci_low", "ci_high")] for r in (old, new)),
    )
    if not all(map(math.isfinite, (thesis, m0, lo0, hi0, m1, lo1, hi1))) or not (lo1 > hi0 or hi1 < lo0):
        return "within"
    if min(m0, m1, thesis) > 0:
        d0, d1 = abs(math.log(m0 / thesis)), abs(math.log(m1 / thesis))
    else:  # one scale for both: a sign change is a distance too
        d0, d1 = abs(m0 - thesis) / abs(thesis), abs(m1 - thesis) / abs(thesis)
    return "towards" if d1 < d0 else "away" if d1 > d0 else "within"


def _mean_ci(r: dict) -> str:
    return f"{fmt_number(_num(r['visrl_mean']))} [{fmt_number(_num(r['ci_low']))}, {fmt_number(_num(r['ci_high']))}]"


def published_before_after(before: list[dict], entries: list[dict]) -> str:
    """Every published value: the thesis, the old defaults' mean [95% CI] and verdict (``before``, the
    frozen rows of :data:`PUBLISHED_BEFORE_CSV`), this run's, and whether it moved towards or away from
    the thesis (:data:`MOVED_RULE`); first a line per table, so that a change that helps one table and
    hurts another shows."""
    old = {tuple(str(r.get(k, "")) for k in PUBLISHED_KEYS): r for r in before}
    new = published_rows(entries)
    tables: dict[str, list[tuple]] = {}
    for key in [*old, *(k for k in new if k not in old)]:
        tables.setdefault(key[0], []).append(key)
    summary, blocks = [], []
    for table_id, keys in tables.items():
        shared = [i for i in (1, 2, 3) if len({k[i] for k in keys}) == 1]
        rows, counts, flips = [], Counter(), 0
        for key in keys:
            o, n = old.get(key), new.get(key)
            counts[way := moved(o, n)] += 1
            flips += bool(o and n and o["verdict"] != n["verdict"])
            label = ", ".join(short_condition(key[i]) if i == 2 else key[i] for i in (1, 2, 3) if i not in shared)
            thesis = fmt_number(_num((n or o)["thesis"]))
            rows.append([label or short_condition(key[2]), thesis, "old", _mean_ci(o) if o else "–"])
            rows[-1] += [o["verdict"] if o else "not run", ""]
            rows.append(["", "", "new", _mean_ci(n) if n else "–", n["verdict"] if n else "not run", way])
        summary.append([table_id, *(counts[w] for w in MOVED), flips])
        caption = " ".join([f"**{table_id}**", "; ".join(f"{PUBLISHED_KEYS[i]}: {keys[0][i]}" for i in shared)])
        table = md_table(["value", "thesis", "defaults", "mean [95% CI]", "verdict", "moved"], rows,
                         align=["l", "r", "l", "r", "l", "l"], shrink=("value",))  # fmt: skip
        blocks += ["", wrap(caption.strip() + "."), "", table]
    source = before[0]["source"] if before else "?"
    intro = (
        f"Every published value, *old* from the reference batch on the defaults before issue 20 ({source}), "
        f"*new* from this run. {MOVED_RULE}. *flips*: rows whose verdict differs."
    )
    head = md_table(["table", *MOVED, "flips"], summary, align=["l"] + ["r"] * 6, shrink=("table",))
    return "\n".join([wrap(intro), "", head, *blocks])


def ledger_sections(entries: list[dict]) -> str:
    """The ledgers' sections of docs/results.md for the run ``entries``: every published value, the counts
    before issue 19, every verdict around issue 18 (both frozen) and issue 20 (frozen old defaults, this run)."""

    def reasons(path):
        return {r["claim_id"]: r["reason"] for r in read_csv_rows(path)}

    old_defaults = read_csv_rows(STREAMS_AFTER_CSV)
    out = []
    if published := read_csv_rows(PUBLISHED_BEFORE_CSV):  # first: what issue 20 moved, table by table
        out += [f"## {PUBLISHED_TITLE}", "", published_before_after(published, entries), ""]
    out += ["## The ledger before and after issue 19", "", before_after(entries, read_before()), ""]
    for title, rows, after, why, intro in (
        ("the counter-based streams (issue 18)", read_csv_rows(STREAMS_BEFORE_CSV),
         {r["claim_id"]: r for r in old_defaults}, STREAM_FLIPS_CSV, STREAMS_INTRO),
        ("the defaults that follow the thesis' text (issue 20)", old_defaults, run_claims(entries),
         DEFAULT_FLIPS_CSV, DEFAULTS_INTRO),
    ):  # fmt: skip
        if rows:
            out += [
                f"## Verdicts before and after {title}",
                "",
                verdicts_before_after(rows, after, reasons(why), intro),
                "",
            ]
    return "\n".join(out)

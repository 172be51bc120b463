"""``docs/results.md`` from the full batch's findings: a "results at a glance" table (copied into ``README.md``),
the ledgers before and after against frozen rows of ``data/ledger/`` (its README says where each comes from),
per notebook its side-by-side tables, verdicts by kind, conclusions, figures and reproducibility. No line is
wider than :data:`MAX_WIDTH`: long table cells are shortened with "…" (the full text follows the table)."""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import textwrap
from collections import Counter
from pathlib import Path

import pandas as pd

from visrl.analysis.claims import FINDINGS_VERSION, KIND_TITLES, KINDS, by_kind, p_shown
from visrl.analysis.environment import git_state
from visrl.analysis.tables import comparison_row
from visrl.analysis.thesis import published_value
from visrl.analysis.verdicts import VERDICTS, band_verdict, runs_text
from visrl.core.io import atomic_write
from visrl.core.notebook import FIGURE_SUFFIXES, FIGURES_DIR, PROJECT_ROOT, notebook_conclusions
from visrl.core.validation import check_choice

MAX_WIDTH = 100
START = "<!-- results-at-a-glance:start -->"
END = "<!-- results-at-a-glance:end -->"
LEDGER = PROJECT_ROOT / "data" / "ledger"
PINNED_JSON = LEDGER / "pinned.json"  #: the claims tests/test_pinned.py re-judges, from the full run
BEFORE_CSV = LEDGER / "before.csv"  #: the ledger's counts before issue 19 (all kinds mixed), with their commit
#: every verdict before and after issue 18 (in-kernel random numbers; both frozen), and why one flipped
STREAMS_BEFORE_CSV = LEDGER / "before_streams.csv"
STREAMS_AFTER_CSV = LEDGER / "after_streams.csv"
STREAM_FLIPS_CSV = LEDGER / "stream_flips.csv"
DEFAULT_FLIPS_CSV = LEDGER / "default_flips.csv"  #: why a verdict changed when the defaults followed the thesis (20)
#: every published value on the old defaults (docs/results.md at cc1a748), frozen by tools/published_before.py
PUBLISHED_BEFORE_CSV = LEDGER / "published_before.csv"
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
    "old and the new value where one of the three is not positive); a value moved *towards* the thesis when "
    "the new distance is smaller and the two 95% intervals do not overlap, *away* when it is larger and they "
    "do not overlap, and stayed *within* the intervals when they overlap (or a bound is missing)"
)


def fmt_number(x) -> str:
    """Short, rounded: 5.5M, 163k, 15.6k, 842, 12.3, 0.456; '–' for missing; a band or interval as [a, b]."""
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(map(fmt_number, x)) + "]"
    if x is None or isinstance(x, str):
        return x or "–"
    x = float(x)
    if not math.isfinite(x):
        return "–" if math.isnan(x) else "∞" if x > 0 else "-∞"
    for above, scale, suffix in ((1e9, 1e9, "G"), (1e6, 1e6, "M"), (1e4, 1e3, "k")):
        if abs(x) >= above:
            return f"{x / scale:.3g}{suffix}"
    return f"{x:.0f}" if abs(x) >= 100 else f"{x:.3g}" if x else "0"


def page_number(text: str) -> float:
    """A :func:`fmt_number` text back to a float ("15.8k" -> 15800.0, "–" -> nan)."""
    text = text.strip()
    if text in ("–", ""):
        return float("nan")
    if text in ("∞", "-∞"):
        return float(text.replace("∞", "inf"))
    scale = {"k": 1e3, "M": 1e6, "G": 1e9}
    return float(text[:-1]) * scale[text[-1]] if text[-1] in scale else float(text)


def fmt_p(p) -> str:
    return p_shown(p) or "–"


def fmt_seconds(s) -> str:
    if s is None or (isinstance(s, float) and math.isnan(s)):
        return "–"
    s = float(s)
    return f"{s:.0f} s" if s < 120 else f"{s / 60:.1f} min" if s < 7200 else f"{s / 3600:.1f} h"


def md_table(headers, rows, align: str = "", shrink=()) -> str:
    """A padded markdown table (``align``: "l"/"r" per column), ``shrink`` columns cut with "…" to fit
    :data:`MAX_WIDTH`."""
    rows = [["" if v is None else str(v).replace("|", "\\|").replace("\n", " ") for v in r] for r in [headers, *rows]]
    align = align.ljust(len(headers), "l")
    widths = [max(3, *map(len, column)) for column in zip(*rows)]
    floor = {i: max(len(h), 8) for i, h in enumerate(rows[0]) if h in shrink}  # a header is never cut
    while sum(widths) + 3 * len(widths) + 1 > MAX_WIDTH and (wide := [i for i in floor if widths[i] > floor[i]]):
        widths[max(wide, key=lambda i: widths[i])] -= 1

    def cell(v: str, w: int, a: str) -> str:
        v = v if len(v) <= w else v[: w - 1].rstrip() + "…"
        return v.rjust(w) if a == "r" else v.ljust(w)

    lines = ["| " + " | ".join(map(cell, r, widths, align)) + " |" for r in rows]
    rule = "|" + "|".join("-" * (w + 1) + ":" if a == "r" else "-" * (w + 2) for w, a in zip(widths, align)) + "|"
    return "\n".join([lines[0], rule, *lines[1:]])


def wrap(text: str, indent: str = "") -> str:
    return textwrap.fill(text, width=MAX_WIDTH, subsequent_indent=indent, break_on_hyphens=False)


def short_condition(condition) -> str:
    """``start=fixed;actions=primitive`` -> ``fixed, primitive`` (the caption names the columns)."""
    return ", ".join(v if sep else k for k, sep, v in (p.partition("=") for p in str(condition).split(";") if p))


def split_shared(rows: list[dict], keys) -> tuple[str, list[str]]:
    """For a caption, "key: value; ..." of the ``keys`` equal on every row; and the others (a column each)."""
    shared = [k for k in keys if rows and len({str(r.get(k, "")) for r in rows}) == 1]
    return "; ".join(f"{k}: {rows[0].get(k, '')}" for k in shared), [k for k in keys if k not in shared]


def read_findings(path: str | os.PathLike) -> dict:
    data = json.loads(Path(path).read_text())
    if (version := data.get("version")) != FINDINGS_VERSION:
        raise ValueError(f"findings version must be {FINDINGS_VERSION}; got {version!r} (rerun the notebook)")
    return data


def read_csv_rows(path: str | os.PathLike) -> list[dict]:
    return pd.read_csv(path, dtype=str, keep_default_na=False).to_dict("records") if Path(path).exists() else []


def collect_entries(findings_dir: str | os.PathLike, summary_rows=None, manifest=None, figures_dir=None) -> list[dict]:
    """One entry per notebook of ``findings_dir``, the summary or the manifest, with its files in ``figures_dir``."""
    folder, figures_dir = Path(findings_dir), Path(FIGURES_DIR if figures_dir is None else figures_dir)
    rows = {r["notebook"]: r for r in (summary_rows or [])}
    books = (manifest or {}).get("notebooks", {})
    names = {p.name[: -len(".findings.json")] for p in folder.glob("*.findings.json")} | set(rows) | set(books)
    entries = []
    for name in sorted(names):
        path, executed, findings = folder / f"{name}.findings.json", folder / f"{name}.ipynb", None
        if path.exists():
            try:
                findings = read_findings(path)
            except (OSError, ValueError, KeyError, TypeError) as exc:
                print(f"docs/results.md: skipped unreadable {path.name} ({type(exc).__name__}: {exc})")
        if findings is not None and executed.exists():
            try:
                findings["conclusions"] = {**notebook_conclusions(executed), **(findings.get("conclusions") or {})}
            except (OSError, ValueError) as exc:
                print(f"docs/results.md: no conclusions from {executed.name} ({type(exc).__name__}: {exc})")
        row = rows.get(name, {})
        figure_files = sorted(p.name for p in figures_dir.glob(f"{name[:2]}_*") if p.suffix in FIGURE_SUFFIXES)
        entry = {"notebook": name, "findings": findings, "manifest": books.get(name), "figure_files": figure_files}
        entries.append(entry | {k: row.get(k) for k in ("result", "seconds")} | {"error": row.get("error") or ""})
    return entries


def verdict_counts(findings: dict | None, kind: str = "thesis") -> dict[str, int]:
    check_choice("kind", kind, KINDS)
    counts = (findings or {}).get("counts", {}).get(kind, {})
    return {v: counts.get(v, 0) for v in VERDICTS}


def run_claims(entries: list[dict]) -> dict[str, dict]:
    return {c["claim_id"]: c for e in entries for c in (e.get("findings") or {}).get("claims", [])}


def _sources(before: list[dict]) -> str:
    return ", ".join(sorted({r["source"] for r in before})) or "?"


def before_after(before: list[dict], entries: list[dict]) -> str:
    """Thesis-claim counts of this run beside :data:`BEFORE_CSV`'s rows (before issue 19, kinds mixed)."""
    old = {r["notebook"]: r for r in before}
    new = {e["notebook"]: verdict_counts(e.get("findings")) for e in entries}
    rows = [[name, *(f"{old[name][v] if name in old else '–'}/{n[v]}" for v in VERDICTS)] for name, n in new.items()]
    # "all" before: every notebook of the old ledger
    rows.append(["all", *(f"{sum(int(r[v]) for r in before)}/{sum(n[v] for n in new.values())}" for v in VERDICTS)])
    caption = (
        "Before / after issue 19 (thesis claims only after; before, every judged item counted as a "
        f"claim; before: {_sources(before)})."
    )
    return wrap(caption) + "\n\n" + md_table(["notebook", *VERDICTS], rows, "lrrrr", ("notebook",))


def verdicts_before_after(before: list[dict], after: dict[str, dict], reasons: dict[str, str], intro: str) -> str:
    """Every judged item's verdict in ``before`` beside ``after`` (by id); each flip with both evidences and why."""
    pairs = [(b, after.get(b["claim_id"], {"verdict": "not run", "evidence": "not run"})) for b in before]
    flips = [(b, a) for b, a in pairs if a["verdict"] != b["verdict"]]
    rows = [[b["notebook"][:2], b["claim_id"], b["kind"], b["verdict"], a["verdict"]] for b, a in pairs]
    rows = [[*r, "flip" if r[3] != r[4] else ""] for r in rows]
    head = f"{intro}. {len(pairs) - len(flips)} of {len(pairs)} verdicts are unchanged, {len(flips)} flipped"
    table = md_table(["nb", "id", "kind", "before", "after", ""], rows, shrink=("id",))
    out = [wrap(f"{head} (before: {_sources(before)})."), table]
    lines = []
    for b, a in flips:
        why = reasons.get(b["claim_id"], "no reason written yet")
        text = f"before *{b['verdict']}*: {b['evidence']}; after *{a['verdict']}*: {a['evidence']}. Reason: {why}"
        lines.append(wrap(f"- **{b['claim_id']}**: {text}", "  "))
    out += ["Flips, with both evidences and the reason:", "\n".join(lines)] if flips else []
    known = {b["claim_id"] for b in before}
    if added := [f"{cid} ({c['verdict']})" for cid, c in after.items() if cid not in known]:
        out.append(wrap(f"Judged after but not before: {', '.join(added)}."))
    return "\n\n".join(out)


def time_ratio_rows(claim: dict | None) -> list[dict]:
    """The time ratio's rows (one per action set) from the claim's evidence, with the verdict of its band."""
    thesis = published_value("§6.1", "one_goal", "", TIME_RATIO_MEASURE)
    rows = []
    for m in _RATIO_PART.finditer((claim or {}).get("evidence", "")):
        *ci, blo, bhi = (float(m[k].replace(",", "")) for k in ("m", "lo", "hi", "blo", "bhi"))
        condition, verdict = f"actions={m['part'].strip()}", band_verdict(ci[1], ci[2], (blo, bhi))
        row = comparison_row("one_goal", condition, TIME_RATIO_MEASURE, thesis, ci, int(m["n"]), verdict=verdict)
        rows.append({"table_id": TIME_RATIO["table_id"]} | row)
    return rows


def _by_key(rows) -> dict[tuple, dict]:
    return {tuple(str(r.get(k, "")) for k in PUBLISHED_KEYS): r for r in rows}


def published_rows(entries: list[dict]) -> dict[tuple, dict]:
    """Every published value of a run by :data:`PUBLISHED_KEYS`: the comparison tables' rows, the time ratio's."""
    rows = [r | {"table_id": t["table_id"]} for e in entries for t in (e.get("findings") or {}).get("comparisons", [])
            for r in t.get("rows", [])]  # fmt: skip
    return _by_key(rows + time_ratio_rows(run_claims(entries).get(TIME_RATIO["claim_id"])))


def _values(r: dict) -> list[float]:
    """Mean, low and high of a findings row (None where not finite) or of a CSV row (text)."""
    return [float("nan") if r[k] in (None, "") else float(r[k]) for k in ("visrl_mean", "ci_low", "ci_high")]


def moved(old: dict | None, new: dict | None) -> str:
    """Where a published value went from ``old`` to ``new`` under :data:`MOVED_RULE`."""
    if old is None or new is None:
        return "new" if old is None else "not run"
    # the old values are the old page's rounded numbers: compare the new ones at the same rounding
    t, (m0, lo0, hi0) = float(new["thesis"]), _values(old)
    m1, lo1, hi1 = (page_number(fmt_number(v)) for v in _values(new))
    if not all(map(math.isfinite, (t, m0, lo0, hi0, m1, lo1, hi1))) or not (lo1 > hi0 or hi1 < lo0):
        return "within"
    log = min(m0, m1, t) > 0  # else one scale for both: a sign change is a distance too
    d0, d1 = (abs(math.log(m / t)) if log else abs(m - t) / abs(t) for m in (m0, m1))
    return "towards" if d1 < d0 else "away" if d1 > d0 else "within"


def published_before_after(before: list[dict], entries: list[dict]) -> str:
    """Every published value: the thesis, the old defaults' mean [95% CI] and verdict (``before``: rows of
    :data:`PUBLISHED_BEFORE_CSV`), this run's, and how it :func:`moved`; first a line per table, so that a
    change that helps one table and hurts another shows."""
    old, new = _by_key(before), published_rows(entries)
    tables: dict[str, list[tuple]] = {}
    for key in {**old, **new}:  # the old rows' order, then the new values
        tables.setdefault(key[0], []).append(key)

    def shown(r: dict | None) -> list[str]:
        if r is None:
            return ["–", "not run"]
        mean, *ci = _values(r)
        return [f"{fmt_number(mean)} {fmt_number(ci)}", r["verdict"]]

    summary, blocks = [], []
    for table_id, keys in tables.items():
        shared, varying = split_shared([dict(zip(PUBLISHED_KEYS, k)) for k in keys], PUBLISHED_KEYS[1:])
        rows, counts = [], Counter()
        for key in keys:
            o, n = old.get(key), new.get(key)
            counts[way := moved(o, n)] += 1
            counts["flips"] += bool(o and n and o["verdict"] != n["verdict"])
            label = [short_condition(v) if k == "condition" else v for k, v in zip(PUBLISHED_KEYS, key) if k in varying]
            thesis = fmt_number(float((n or o)["thesis"]))
            rows.append([", ".join(label) or short_condition(key[2]), thesis, "old", *shown(o), ""])
            rows.append(["", "", "new", *shown(n), way])
        summary.append([table_id, *(counts[w] for w in (*MOVED, "flips"))])
        headers = ["value", "thesis", "defaults", "mean [95% CI]", "verdict", "moved"]
        blocks += [wrap(f"**{table_id}** {shared}".strip() + "."), md_table(headers, rows, "lrlrll", ("value",))]
    intro = (
        f"Every published value, *old* from the reference batch on the defaults before issue 20 ({_sources(before)}), "
        f"*new* from this run. {MOVED_RULE}. *flips*: rows whose verdict differs."
    )
    return "\n\n".join([wrap(intro), md_table(["table", *MOVED, "flips"], summary, "lrrrrrr", ("table",)), *blocks])


def ledger_sections(entries: list[dict]) -> str:
    """The ledgers' sections of docs/results.md for the run ``entries``, each left out without its frozen rows."""

    def reasons(path):
        return {r["claim_id"]: r["reason"] for r in read_csv_rows(path)}

    old_defaults = read_csv_rows(STREAMS_AFTER_CSV)
    out = []
    if rows := read_csv_rows(PUBLISHED_BEFORE_CSV):  # first: what issue 20 moved, table by table
        out += [f"## {PUBLISHED_TITLE}", published_before_after(rows, entries)]
    if rows := read_csv_rows(BEFORE_CSV):
        out += ["## The ledger before and after issue 19", before_after(rows, entries)]
    if rows := read_csv_rows(STREAMS_BEFORE_CSV):  # both frozen
        after = {r["claim_id"]: r for r in old_defaults}
        text = verdicts_before_after(rows, after, reasons(STREAM_FLIPS_CSV), STREAMS_INTRO)
        out += ["## Verdicts before and after the counter-based streams (issue 18)", text]
    if old_defaults:  # the frozen old defaults beside this run
        text = verdicts_before_after(old_defaults, run_claims(entries), reasons(DEFAULT_FLIPS_CSV), DEFAULTS_INTRO)
        out += ["## Verdicts before and after the defaults that follow the thesis' text (issue 20)", text]
    return "\n\n".join(out)


def published_from_batch(findings_path: str | os.PathLike) -> str:
    """:func:`published_before_after` of ``findings_path``'s batch (or the reference run), with where each comes from."""
    folder, mine = Path(findings_path).parent, Path(findings_path).name
    if not any(p.name != mine for p in folder.glob("*.findings.json")):
        folder = PROJECT_ROOT / "build" / "notebooks" / "full"
    manifest, versions = (
        json.loads(p.read_text()) if p.exists() else {} for p in (folder / "manifest.json", folder / "versions.json")
    )
    with contextlib.redirect_stdout(io.StringIO()):  # an unreadable file is a note in the table below
        entries = collect_entries(folder, manifest=manifest, figures_dir=folder)
    entries = [e for e in entries if e["notebook"] + ".findings.json" != mine]
    here, started = git_state(), versions.get("written", "")
    rows = []
    for e in entries:
        m, f = e.get("manifest") or {}, e.get("findings")
        there = (folder / f"{e['notebook']}.findings.json").exists()
        notes = [
            ("unreadable" if there else "no findings") if f is None else "quick mode" if f.get("quick") else "",
            "other code" if m.get("commit") != here["commit"] or m.get("dirty") or here["dirty"] else "",
            "earlier batch" if m.get("finished", "") < started else "",
        ]
        notes = ", ".join(x for x in notes if x)
        rows.append([e["notebook"], m.get("finished", "–")[:16], (m.get("commit") or "–")[:10], notes])
    text = wrap(
        f"Findings read from {folder.relative_to(PROJECT_ROOT) if folder.is_relative_to(PROJECT_ROOT) else folder}/ "
        f"(its batch started {started[:16] or 'at an unknown time'}; this code: commit "
        f"{(here['commit'] or '?')[:10]}{', uncommitted changes' if here['dirty'] else ''}). *other code*: run at "
        "another commit or with uncommitted changes; *earlier batch*: finished before that batch started."
    )
    provenance = md_table(["notebook", "finished", "commit", "note"], rows, shrink=("notebook", "note"))
    return text + "\n\n" + provenance + "\n\n" + published_before_after(read_csv_rows(PUBLISHED_BEFORE_CSV), entries)


def comparison_table(table: dict) -> str:
    """One side-by-side table (thesis, visrl mean [95% CI], runs, ratio, verdict); equal columns in the caption."""
    rows = table.get("rows", [])
    shared, varying = split_shared(rows, ("task", "condition", "measure"))
    body = [
        [short_condition(r.get(k, "")) if k == "condition" else r.get(k, "") for k in varying]
        + [fmt_number(v) for v in (r.get("thesis"), r.get("visrl_mean"), (r.get("ci_low"), r.get("ci_high")))]
        + [fmt_number(r.get("n_runs")), fmt_number(r.get("ratio")), r.get("verdict", "")]
        for r in rows
    ]
    headers = [*varying, "thesis", "visrl", "95% CI", "runs", "ratio", "verdict"]
    rule = table.get("rule") and f"rule: {table['rule']}"
    caption = [f"**{table.get('table_id', '')}** {table.get('title', '')}".strip(), shared, rule]
    text = wrap(". ".join(c.rstrip(".") for c in caption if c) + ".")
    return text + "\n\n" + md_table(headers, body, "l" * len(varying) + "rrrrrl", (*varying, "verdict"))


def claims_table(claims: list[dict]) -> str:
    """Every item's verdict, grouped by kind (a table each), then each item in full with its evidence."""
    if not claims:
        return "_No claims recorded._"
    tables, notes = [], []
    for kind, items in by_kind(claims):
        rows = [[c["claim_id"], c["claim"], c["verdict"], fmt_p(c.get("p_holm"))] for c in items]
        headers = ["id", "claim", "verdict", "p (Holm)"]
        tables += [f"**{KIND_TITLES[kind]}**", md_table(headers, rows, "lllr", ("claim", "id"))]
        for c in items:
            extra = [
                c.get("test") and f"test: {c['test']}",
                c.get("margin") is not None and f"margin: {fmt_number(c['margin'])}",
                c.get("p_value") is not None and f"p = {fmt_p(c['p_value'])}",
                c.get("runs_needed") and runs_text(c["runs_needed"]),
            ]
            extra = "; ".join(x for x in extra if x)
            where = (c.get("thesis") or {}).get("where")
            text = f"- **{c['claim_id']}**{f' ({where})' if where else ''} {c['claim']} — *{c['verdict']}*."
            text += (f" {c['evidence']}" if c.get("evidence") else "") + (f" ({extra})" if extra else "")
            notes.append(wrap(text, "  "))
    return "\n\n".join([*tables, "\n".join(notes)])


def _versions_line(versions: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(versions.items(), key=lambda kv: kv[0].lower()) if v)


def reproducibility(entry: dict, common: dict) -> str:
    """Commit, seed, date and the versions (those that differ from the shared environment)."""
    m, f = entry.get("manifest") or {}, entry.get("findings") or {}
    seed, commit = f.get("seed", m.get("seed")), m.get("commit")
    when = f"on {m['finished'][:10]} " if m.get("finished") else ""
    dirty = " with uncommitted changes" if m.get("dirty") else ""
    parts = [f"Run {when}at commit `{commit[:12]}`{dirty}" if commit else "Commit unknown"]
    parts.append(f"seed {'unknown' if seed is None else seed}")
    if f.get("params"):
        parts.append("parameters " + ", ".join(f"{k}={v}" for k, v in f["params"].items()))
    text = "; ".join(parts) + "."
    versions = m.get("versions") or {}
    differ = {k: v for k, v in versions.items() if common.get("packages", {}).get(k) != v}
    if versions and not differ and m.get("python") in (None, common.get("python")):
        text += " Package versions: as under *Environment* above."
    elif versions:
        text += f" Python {m.get('python', '?')}; {_versions_line(differ)}."
    return wrap(text)


def notebook_section(entry: dict, common: dict) -> str:
    f, error = entry.get("findings"), entry.get("error")
    result = f"Result: **{entry.get('result') or 'not run'}**, run time {fmt_seconds(entry.get('seconds'))}."
    out = [f"## {entry['notebook']}", result + (f" Error: `{error}`" if error else "")]
    if f is None:
        hint = f"_No full-mode findings: run `python -m visrl.batch --only {entry['notebook'][:2]}`._"
        return "\n\n".join([*out, hint])
    out += [comparison_table(t) for t in f.get("comparisons", [])]
    out += [
        f"**{t['table_id']}** {t['title']}\n\n" + md_table(t["headers"], t["rows"], shrink=t["shrink"])
        for t in f.get("tables", [])
    ]
    out += ["### Claims", claims_table(f.get("claims", []))]
    out += ["### Conclusions"] if f.get("conclusions") else []
    for study, para in (f.get("conclusions") or {}).items():
        stop = "" if study.endswith((".", "?", "!")) else "."  # a heading asking a question keeps its mark
        out.append(wrap(f"**{study}{stop}** {para}"))
    made = entry.get("figure_files", [])  # what the figures folder holds: a figure not made is never linked
    if figures := [name for name in dict.fromkeys([*f.get("figures", []), *made]) if name in made]:
        out += ["### Figures", "\n".join(f"- [{name}](../figures/{name})" for name in figures)]
    return "\n\n".join([*out, "### Reproducibility", reproducibility(entry, common)])


def write_results_doc(findings_dir, path, summary_rows=None, manifest=None, environment=None, figures_dir=None) -> str:
    """Write ``path`` (docs/results.md) from the reference run's findings; returns the glance table for the README."""
    entries, environment = collect_entries(findings_dir, summary_rows, manifest, figures_dir), environment or {}
    rows = []  # the glance table: per notebook thesis claims per verdict, the checks and hypotheses that hold apart
    for e in entries:
        f, result = e.get("findings"), e.get("result")
        held = [(n["reproduced"], sum(n.values())) for n in (verdict_counts(f, k) for k in ("check", "hypothesis"))]
        time = fmt_seconds(e.get("seconds")) + ("" if result == "ok" else f", {result}")
        time = "not run" if result is None else time
        rows.append([e["notebook"], *verdict_counts(f).values(), *(f"{a}/{n}" if n else "–" for a, n in held), time])
    headers = ["notebook", "repr.", "not repr.", "not shown", "untested", "checks", "hypoth.", "time"]
    glance = md_table(headers, rows, "lrrrrrrr", ("notebook",))
    out = [
        "# Results",
        wrap(
            "What the full batch (`python -m visrl.batch`) found, notebook by notebook: the thesis' "
            "published values beside this reproduction's, the verdict on every claim, the key "
            "figures and how to reproduce each run. Written by the batch; do not edit by hand."
        ),
        "## Results at a glance",
        glance,
        wrap(
            "Verdict columns, thesis claims only (rows of data/thesis/claims.csv): *repr.* reproduced; "
            "*not repr.* not reproduced (the evidence goes the other way); *not shown* (the interval allows "
            "both); *untested* not tested (with the reason: not measured, or true by construction). "
            "*checks*: the project's own checks of what the thesis does not claim that hold / all; "
            "*hypoth.*: notebook 07's explanations of gaps that hold / all; *time*: run time."
        ),
    ]
    out += [ledgers] if (ledgers := ledger_sections(entries)) else []
    if environment:
        line = f"Python {environment.get('python', '?')} on {environment.get('platform', '?')}; "
        out += ["## Environment", wrap(line + _versions_line(environment.get("packages", {})) + ".")]
    out += [notebook_section(e, environment) for e in entries]
    atomic_write(path, "\n\n".join(out).rstrip() + "\n")
    return glance


def write_pinned(findings_dir, path=PINNED_JSON, manifest: dict | None = None) -> dict:
    """Update ``path`` with each claim of the full-mode findings that kept its inputs (other notebooks' kept)."""
    path, books = Path(path), (manifest or {}).get("notebooks", {})
    pinned = json.loads(path.read_text()) if path.exists() else {}
    for f in sorted(Path(findings_dir).glob("*.findings.json")):
        data = read_findings(f)
        if data.get("quick") is not False:
            raise ValueError(f"{f.name} is not a full-mode run (quick = {data.get('quick')!r}); nothing pinned")
        name, m, inputs = data["notebook"], books.get(data["notebook"], {}), data.get("inputs") or {}
        pinned = {k: v for k, v in pinned.items() if v.get("notebook") != name}
        source = {"seed": data.get("seed"), "commit": m.get("commit"), "dirty": m.get("dirty")}
        for c in (c for c in data.get("claims", []) if c["claim_id"] in inputs):
            kept = {k: c.get(k) for k in ("verdict", "p_value", "p_holm", "evidence")}
            pinned[c["claim_id"]] = {"notebook": name, **kept, "source": source, "inputs": inputs[c["claim_id"]]}
    lines = [f"{json.dumps(k)}: {json.dumps(v)}" for k, v in sorted(pinned.items())]  # one claim a line
    atomic_write(path, "{\n" + ",\n".join(lines) + "\n}\n")
    return pinned


def update_readme(readme: str | os.PathLike, glance: str, link: str = "docs/results.md") -> bool:
    """Replace the text between the README's glance markers with ``glance``; False (no change) without them."""
    text = Path(readme).read_text()
    if START not in text or END not in text or text.index(START) > text.index(END):
        print(f"{Path(readme).name}: no {START} ... {END} markers; glance table not copied")
        return False
    block = f"{START}\n{glance}\n\nCopied by `python -m visrl.batch` from [{link}]({link}).\n{END}"
    atomic_write(readme, text[: text.index(START)] + block + text.split(END, 1)[1])
    return True

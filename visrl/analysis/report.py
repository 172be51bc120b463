"""``docs/results.md`` from the full batch's findings: the evidence, readable without running.

:func:`write_results_doc` reads the findings JSONs of ``build/notebooks/full/`` with the batch's
summary and manifest, and writes a "results at a glance" table (copied into ``README.md`` by
:func:`update_readme`), the ledger before and after issues 19 and 18, and per notebook its
side-by-side tables, every item's verdict grouped by kind, its conclusions, figures and a
reproducibility statement. Tables are markdown no wider than :data:`MAX_WIDTH` characters (long
text shortened with "…"; the full text follows in the list under the table).
"""

from __future__ import annotations

import csv
import json
import math
import os
import textwrap
from pathlib import Path

from visrl.analysis.claims import FINDINGS_VERSION, KIND_TITLES, KINDS, by_kind, p_shown
from visrl.analysis.verdicts import VERDICTS, runs_text
from visrl.core.io import atomic_write
from visrl.core.notebook import FIGURE_SUFFIXES, FIGURES_DIR, PROJECT_ROOT, notebook_conclusions
from visrl.core.validation import check_choice

MAX_WIDTH = 100
#: the ledger's counts before issue 19 (all kinds mixed), with the commit they come from
BEFORE_CSV = PROJECT_ROOT / "data" / "ledger" / "before.csv"
#: the full run's inputs and verdicts of the claims whose tests keep their inputs (tests/test_pinned.py)
PINNED_JSON = PROJECT_ROOT / "data" / "ledger" / "pinned.json"
START = "<!-- results-at-a-glance:start -->"
END = "<!-- results-at-a-glance:end -->"


# -- reading


def read_findings(path: str | os.PathLike) -> dict:
    """A findings JSON (a ValueError for another version than :data:`FINDINGS_VERSION`)."""
    data = json.loads(Path(path).read_text())
    if data.get("version") != FINDINGS_VERSION:
        raise ValueError(
            f"findings version must be {FINDINGS_VERSION}; got {data.get('version')!r} (rerun the notebook)"
        )
    return data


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


# -- formatting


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


def _wrap(text: str, indent: str = "") -> str:
    return textwrap.fill(text, width=MAX_WIDTH, subsequent_indent=indent, break_on_hyphens=False)


# -- sections


def _held(findings: dict | None, kind: str) -> str:
    n = verdict_counts(findings, kind)
    return f"{n['reproduced']}/{sum(n.values())}" if sum(n.values()) else "–"


def glance_table(entries: list[dict]) -> str:
    """One row per notebook: thesis claims per verdict; the checks and hypotheses that hold apart."""
    rows = []
    for e in entries:
        n, f, result = verdict_counts(e.get("findings")), e.get("findings"), e.get("result")
        time = (
            "not run" if result is None else fmt_seconds(e.get("seconds")) + ("" if result == "ok" else f", {result}")
        )
        rows.append([e["notebook"], *(n[v] for v in VERDICTS), _held(f, "check"), _held(f, "hypothesis"), time])
    return md_table(
        ["notebook", "repr.", "not repr.", "not shown", "untested", "checks", "hypoth.", "time"],
        rows,
        align=["l", "r", "r", "r", "r", "r", "r", "r"],
        shrink=("notebook",),
    )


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
    return _wrap(caption) + "\n\n" + table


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
    "Issue 20 made defaults follow the thesis' text (docs/method.md quotes each sentence): the gridworld's "
    "vision cells are regions of 3 x 3 grid cells (§4.1), notebook 02's episodes-needed study trains "
    "§6.1.1's fixed start, notebook 07 splits the transfer offset into stuck and finished flights. "
    "*Before* is the reference batch on the old defaults (the same streams), *after* is this run"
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
        _wrap(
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
            out.append(_wrap(text, "  "))
    if added:
        out += [
            "",
            _wrap(
                "Judged after but not before: " + ", ".join(f"{c['claim_id']} ({c['verdict']})" for c in added) + ".",
            ),
        ]
    return "\n".join(out)


def short_condition(condition) -> str:
    """``start=fixed;actions=primitive`` -> ``fixed, primitive`` (the caption names the columns)."""
    parts = [p.partition("=") for p in str(condition).split(";") if p]
    return ", ".join(v if sep else k for k, sep, v in parts)


def comparison_table(table: dict) -> str:
    """One side-by-side table (thesis, visrl mean [95% CI], runs, ratio, verdict); columns equal on every
    row go into the caption."""
    rows = table.get("rows", [])
    keys = ["task", "condition", "measure"]
    shared = {k: rows[0].get(k) for k in keys if rows and len({str(r.get(k)) for r in rows}) == 1}
    varying = [k for k in keys if k not in shared]
    body = [
        [
            *(short_condition(r.get(k, "")) if k == "condition" else r.get(k, "") for k in varying),
            *(fmt_number(r.get(k)) for k in ("thesis", "visrl_mean")),
            f"[{fmt_number(r.get('ci_low'))}, {fmt_number(r.get('ci_high'))}]",
            *(fmt_number(r.get(k)) for k in ("n_runs", "ratio")),
            r.get("verdict", ""),
        ]
        for r in rows
    ]
    headers = [*varying, "thesis", "visrl", "95% CI", "runs", "ratio", "verdict"]
    align = ["l"] * len(varying) + ["r", "r", "r", "r", "r", "l"]
    caption = [f"**{table.get('table_id', '')}** {table.get('title', '')}".strip()]
    caption += ["; ".join(f"{k}: {v}" for k, v in shared.items())] if shared else []
    caption += [f"rule: {table['rule']}"] if table.get("rule") else []
    return (
        _wrap(". ".join(c.rstrip(".") for c in caption if c) + ".")
        + "\n\n"
        + md_table(headers, body, align=align, shrink=tuple(varying) + ("verdict",))
    )


def claims_table(claims: list[dict]) -> str:
    """Every item's verdict, grouped by kind (a table each), then each item in full with its evidence."""
    if not claims:
        return "_No claims recorded._"
    tables, notes = [], []
    for kind, items in by_kind(claims):
        rows = [[c["claim_id"], c["claim"], c["verdict"], fmt_p(c.get("p_holm"))] for c in items]
        table = md_table(["id", "claim", "verdict", "p (Holm)"], rows, ["l", "l", "l", "r"], ("claim", "id"))
        tables += [f"**{KIND_TITLES[kind]}**", "", table, ""]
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
            notes.append(
                _wrap(
                    text + (f" {c['evidence']}" if c.get("evidence") else "") + (f" ({extra})" if extra else ""), "  "
                )
            )
    return "\n".join(tables + notes)


def _versions_line(versions: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(versions.items(), key=lambda kv: kv[0].lower()) if v)


def reproducibility(entry: dict, common: dict) -> str:
    """Commit, seed, date and the versions (those that differ from the shared environment)."""
    m = entry.get("manifest") or {}
    f = entry.get("findings") or {}
    seed = f.get("seed", m.get("seed"))
    commit = m.get("commit")
    parts = [
        f"Run {'on ' + m['finished'][:10] + ' ' if m.get('finished') else ''}"
        f"at commit `{commit[:12]}`{' with uncommitted changes' if m.get('dirty') else ''}"
        if commit
        else "Commit unknown",
        f"seed {seed if seed is not None else 'unknown'}",
    ]
    if f.get("params"):
        parts.append("parameters " + ", ".join(f"{k}={v}" for k, v in f["params"].items()))
    text = "; ".join(parts) + "."
    versions = m.get("versions") or {}
    differ = {k: v for k, v in versions.items() if common.get("packages", {}).get(k) != v}
    if versions and not differ and m.get("python") in (None, common.get("python")):
        text += " Package versions: as under *Environment* above."
    elif versions:
        text += f" Python {m.get('python', '?')}; {_versions_line(differ)}."
    return _wrap(text)


def notebook_section(entry: dict, common: dict, figures_url: str = "../figures") -> str:
    f = entry.get("findings")
    out = [f"## {entry['notebook']}", ""]
    out.append(
        f"Result: **{entry.get('result') or 'not run'}**, run time {fmt_seconds(entry.get('seconds'))}."
        + (f" Error: `{entry['error']}`" if entry.get("error") else "")
    )
    if f is None:
        out += ["", f"_No full-mode findings: run `python -m visrl.batch --only {entry['notebook'][:2]}`._", ""]
        return "\n".join(out)
    for t in f.get("comparisons", []):
        out += ["", comparison_table(t)]
    out += ["", "### Claims", "", claims_table(f.get("claims", []))]
    if f.get("conclusions"):
        out += ["", "### Conclusions", ""]
        for study, para in f["conclusions"].items():
            stop = "" if study.endswith((".", "?", "!")) else "."  # a heading asking a question keeps its mark
            out += [_wrap(f"**{study}{stop}** {para}"), ""]
        out.pop()
    made = entry.get("figure_files", [])  # what the figures folder holds: a figure not made is never linked
    figures = [name for name in dict.fromkeys([*f.get("figures", []), *made]) if name in made]
    if figures:
        out += ["", "### Figures", ""]
        out += [f"- [{name}]({figures_url}/{name})" for name in figures]
    out += ["", "### Reproducibility", "", reproducibility(entry, common), ""]
    return "\n".join(out)


def render_results(
    entries: list[dict],
    environment: dict | None = None,
    before: dict | None = None,
    ledgers: dict[str, tuple[list[dict], dict[str, dict], dict[str, str], str]] | None = None,
) -> str:
    """The whole document (see :func:`write_results_doc`)."""
    environment = environment or {}
    out = [
        "# Results",
        "",
        _wrap(
            "What the full batch (`python -m visrl.batch`) found, notebook by notebook: the thesis' "
            "published values beside this reproduction's, the verdict on every claim, the key "
            "figures and how to reproduce each run. Written by the batch; do not edit by hand.",
        ),
        "",
        "## Results at a glance",
        "",
        glance_table(entries),
        "",
        _wrap(
            "Verdict columns, thesis claims only (rows of data/thesis/claims.csv): *repr.* reproduced; "
            "*not repr.* not reproduced (the evidence goes the other way); *not shown* (the interval allows "
            "both); *untested* not tested (with the reason: not measured, or true by construction). "
            "*checks*: the project's own checks of what the thesis does not claim that hold / all; "
            "*hypoth.*: notebook 07's explanations of gaps that hold / all; *time*: run time.",
        ),
        "",
    ]
    if before:
        out += ["## The ledger before and after issue 19", "", before_after(entries, before), ""]
    for title, (rows, after, reasons, intro) in (ledgers or {}).items():
        if rows:
            out += [f"## {title}", "", verdicts_before_after(rows, after, reasons, intro), ""]
    if environment:
        out += [
            "## Environment",
            "",
            _wrap(
                f"Python {environment.get('python', '?')} on {environment.get('platform', '?')}; "
                f"{_versions_line(environment.get('packages', {}))}.",
            ),
            "",
        ]
    for e in entries:
        out.append(notebook_section(e, environment))
    return "\n".join(out).rstrip() + "\n"


def collect_entries(findings_dir: str | os.PathLike, summary_rows=None, manifest=None, figures_dir=None) -> list[dict]:
    """One entry per notebook seen in ``findings_dir``, the summary or the manifest, with the files of
    ``figures_dir`` (default ``figures/``)."""
    figures_dir = Path(FIGURES_DIR if figures_dir is None else figures_dir)
    folder = Path(findings_dir)
    rows = {r["notebook"]: r for r in (summary_rows or [])}
    books = (manifest or {}).get("notebooks", {})
    names = {p.name[: -len(".findings.json")] for p in folder.glob("*.findings.json")} | set(rows) | set(books)
    entries = []
    for name in sorted(names):
        path = folder / f"{name}.findings.json"
        findings = None
        if path.exists():
            try:
                findings = read_findings(path)
            except (OSError, ValueError, KeyError, TypeError) as exc:
                print(f"docs/results.md: skipped unreadable {path.name} ({type(exc).__name__}: {exc})")
        executed = folder / f"{name}.ipynb"
        if findings is not None and executed.exists():
            try:
                findings["conclusions"] = {**notebook_conclusions(executed), **(findings.get("conclusions") or {})}
            except (OSError, ValueError) as exc:
                print(f"docs/results.md: no conclusions from {executed.name} ({type(exc).__name__}: {exc})")
        row = rows.get(name, {})
        figure_files = sorted(p.name for p in figures_dir.glob(f"{name[:2]}_*") if p.suffix in FIGURE_SUFFIXES)
        entries.append(
            {"notebook": name, "findings": findings, "result": row.get("result"), "seconds": row.get("seconds")}
            | {"figure_files": figure_files, "error": row.get("error") or "", "manifest": books.get(name)}
        )
    return entries


def write_results_doc(findings_dir, path, summary_rows=None, manifest=None, environment=None, figures_dir=None) -> str:
    """Write ``path`` (e.g. ``docs/results.md``) from the reference run's findings in ``findings_dir``;
    returns the "results at a glance" table (for :func:`update_readme`)."""
    entries = collect_entries(findings_dir, summary_rows, manifest, figures_dir)

    def reasons(path):
        return {r["claim_id"]: r["reason"] for r in read_csv_rows(path)}

    old_defaults = read_csv_rows(STREAMS_AFTER_CSV)
    ledgers = {
        "Verdicts before and after the counter-based streams (issue 18)": (
            read_csv_rows(STREAMS_BEFORE_CSV),
            {r["claim_id"]: r for r in old_defaults},
            reasons(STREAM_FLIPS_CSV),
            STREAMS_INTRO,
        ),
        "Verdicts before and after the defaults that follow the thesis' text (issue 20)": (
            old_defaults,
            run_claims(entries),
            reasons(DEFAULT_FLIPS_CSV),
            DEFAULTS_INTRO,
        ),
    }
    atomic_write(path, render_results(entries, environment, read_before(), ledgers))
    return glance_table(entries)


def write_pinned(findings_dir, path=PINNED_JSON, manifest: dict | None = None) -> dict:
    """Update ``path`` with each claim whose test kept its inputs in the full-mode findings of
    ``findings_dir``: notebook, verdict, p-values, inputs and provenance. Entries of other notebooks
    are kept; a quick-mode findings file is refused (it would pin quick numbers)."""
    path = Path(path)
    pinned = json.loads(path.read_text()) if path.exists() else {}
    path.parent.mkdir(parents=True, exist_ok=True)
    books = (manifest or {}).get("notebooks", {})
    for f in sorted(Path(findings_dir).glob("*.findings.json")):
        data = read_findings(f)
        if data.get("quick") is not False:
            raise ValueError(f"{f.name} is not a full-mode run (quick = {data.get('quick')!r}); nothing pinned")
        name, m = data["notebook"], books.get(data["notebook"], {})
        pinned = {k: v for k, v in pinned.items() if v.get("notebook") != name}
        source = {"seed": data.get("seed"), "commit": m.get("commit"), "dirty": m.get("dirty")}
        for c in data.get("claims", []):
            if c["claim_id"] in (data.get("inputs") or {}):
                pinned[c["claim_id"]] = (
                    {"notebook": name, "verdict": c["verdict"]}
                    | {k: c.get(k) for k in ("p_value", "p_holm", "evidence")}
                    | {"source": source, "inputs": data["inputs"][c["claim_id"]]}
                )
    lines = [f"{json.dumps(k)}: {json.dumps(v)}" for k, v in sorted(pinned.items())]  # one claim a line
    atomic_write(path, "{\n" + ",\n".join(lines) + "\n}\n")
    return pinned


def update_readme(readme: str | os.PathLike, glance: str, link: str = "docs/results.md") -> bool:
    """Replace the text between the README's glance markers with ``glance``; False, changing nothing,
    when the markers are missing."""
    readme = Path(readme)
    text = readme.read_text()
    if START not in text or END not in text or text.index(START) > text.index(END):
        print(f"{readme.name}: no {START} ... {END} markers; glance table not copied")
        return False
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    block = f"{START}\n{glance}\n\nCopied by `python -m visrl.batch` from [{link}]({link}).\n{END}"
    atomic_write(readme, head + block + tail)
    return True

"""Freeze every published value of an old reference batch into data/ledger/published_before.csv.

    python tools/published_before.py                  # docs/results.md at cc1a748, keys from build/notebooks/full
    python tools/published_before.py --commit cc1a748 --keys path/to/a/batch/folder

The old batch's findings JSONs are not in git; its docs/results.md is, with every comparison table
(thesis, visrl, 95% CI, runs, ratio, verdict) rounded to three digits as the page shows them, and the
time ratio in the evidence of the claim ``autopilot_twice_as_fast`` (``--claims``, parsed from the same
page). The page shortens a condition to its values ("fixed, primitive") and a long measure with "…";
each row's full keys are looked up among the rows of a batch's findings (``--keys``: any batch of the
same notebooks, findings of any version), which must match exactly one row, else the script stops and
names the row. Only keys come from there, never a number.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import subprocess
import sys
from pathlib import Path

from visrl.analysis import report
from visrl.analysis.verdicts import VERDICTS

ROOT = Path(__file__).resolve().parents[1]
COLUMNS = [*report.PUBLISHED_KEYS, "thesis", "visrl_mean", "ci_low", "ci_high", "n_runs", "ratio", "verdict", "source"]
SHARED = re.compile(r"\b(task|condition|measure): (\S+?)(?=;|\.(?:\s|$))")


def cells(line: str) -> list[str]:
    return [c.strip().replace("\\|", "|") for c in line.strip().strip("|").split(" | ")]


def page_tables(text: str):
    """(table_id, shared keys, rows as dicts of the page's columns) of each comparison table."""
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        m = re.match(r"\*\*(.+?)\*\* ", lines[i])
        if not m:
            i += 1
            continue
        caption = []
        while lines[i].strip():
            caption.append(lines[i])
            i += 1
        i += 1
        if i >= len(lines) or not lines[i].startswith("| ") or "95% CI" not in lines[i]:
            continue
        header = cells(lines[i])
        body = []
        i += 2
        while i < len(lines) and lines[i].startswith("|"):
            body.append(dict(zip(header, cells(lines[i]))))
            i += 1
        yield m[1], dict(SHARED.findall(" ".join(caption))), body


def resolve(table_id: str, page: dict, keys: list[tuple]) -> tuple:
    """The one full key of ``keys`` that the page's shortened (task, condition, measure) stands for."""

    def fits(shown: str, full: str, shorten=lambda s: s) -> bool:  # a caption shows the full form
        if shown.endswith("…"):
            return shorten(full).startswith(shown[:-1])
        return shown in (full, shorten(full))

    found = [
        k
        for k in keys
        if k[0] == table_id
        and fits(page["task"], k[1])
        and fits(page["condition"], k[2], report.short_condition)
        and fits(page["measure"], k[3])
    ]
    if len(found) != 1:
        raise SystemExit(f"{table_id} {page}: {len(found)} rows of --keys match, need exactly one ({found})")
    return found[0]


def old_rows(text: str, keys: list[tuple], source: str) -> list[dict]:
    rows = []
    for table_id, shared, body in page_tables(text):
        for r in body:
            page = {k: r.get(k, shared.get(k, "")) for k in ("task", "condition", "measure")}
            verdict = r["verdict"]
            if verdict.endswith("…"):
                (verdict,) = [v for v in VERDICTS if v.startswith(verdict[:-1])]
            low, high = r["95% CI"].strip("[]").split(", ")
            rows.append(
                dict(zip(report.PUBLISHED_KEYS, resolve(table_id, page, keys)))
                | {
                    "thesis": report.page_number(r["thesis"]),
                    "visrl_mean": report.page_number(r["visrl"]),
                    "ci_low": report.page_number(low),
                }
                | {
                    "ci_high": report.page_number(high),
                    "n_runs": int(report.page_number(r["runs"])),
                    "ratio": report.page_number(r["ratio"]),
                }
                | {"verdict": verdict, "source": source}
            )
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--commit", default="cc1a748", help="the commit whose docs/results.md is frozen")
    ap.add_argument("--keys", type=Path, default=ROOT / "build" / "notebooks" / "full", help="a batch's findings")
    ap.add_argument("--claims", type=Path, default=report.STREAMS_AFTER_CSV, help="the old batch's judged items")
    ap.add_argument("--out", type=Path, default=report.PUBLISHED_BEFORE_CSV)
    args = ap.parse_args(argv)
    text = subprocess.run(
        ["git", "show", f"{args.commit}:docs/results.md"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout
    # only the comparison rows' keys are read, so a findings file of any version serves
    keys = [
        (t["table_id"], *(str(r.get(k, "")) for k in report.PUBLISHED_KEYS[1:]))
        for f in sorted(args.keys.glob("*.findings.json"))
        for t in json.loads(f.read_text()).get("comparisons", [])
        for r in t["rows"]
    ]
    source = f"docs/results.md at {args.commit}"
    rows = old_rows(text, keys, source)
    claims = {r["claim_id"]: r for r in report.read_csv_rows(args.claims)}
    if not claims.get(report.TIME_RATIO["claim_id"], {}).get("source", "").startswith(source):
        raise SystemExit(f"{args.claims.name} does not hold the time ratio's claim from {source}")
    rows += [r | {"source": source} for r in report.time_ratio_rows(claims[report.TIME_RATIO["claim_id"]])]
    with open(args.out, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows({k: f"{v:g}" if isinstance(v, float) else v for k, v in r.items()} for r in rows)
    print(f"wrote {len(rows)} rows of {len({r['table_id'] for r in rows})} tables to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

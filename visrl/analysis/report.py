"""``docs/results.md`` from the full batch's findings: the evidence, readable without running.

:func:`write_results_doc` reads the findings JSONs of ``build/notebooks/full/`` with the batch's
summary and manifest, and writes a "results at a glance" table (copied into ``README.md`` by
:func:`update_readme`), the ledgers before and after (:mod:`visrl.analysis.ledger`), and per notebook
its side-by-side tables, every item's verdict grouped by kind, its conclusions, figures and a
reproducibility statement. Tables fit :data:`visrl.analysis.mdtable.MAX_WIDTH` characters (long
text shortened with "…"; the full text follows in the list under the table).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
from pathlib import Path

from visrl.analysis.claims import FINDINGS_VERSION, KIND_TITLES, by_kind
from visrl.analysis.environment import git_state
from visrl.analysis.ledger import (
    PUBLISHED_BEFORE_CSV,
    ledger_sections,
    published_before_after,
    read_csv_rows,
    verdict_counts,
)
from visrl.analysis.mdtable import fmt_number, fmt_p, fmt_seconds, md_table, short_condition, wrap
from visrl.analysis.verdicts import VERDICTS, runs_text
from visrl.core.io import atomic_write
from visrl.core.notebook import FIGURE_SUFFIXES, FIGURES_DIR, PROJECT_ROOT, notebook_conclusions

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


def published_from_batch(findings_path: str | os.PathLike) -> str:
    """:func:`published_before_after` for a notebook that runs inside a batch: from the findings beside
    ``findings_path`` (its batch's folder), or the reference run's (``build/notebooks/full``) when that
    folder holds no other notebook's; first, per notebook, which run its findings come from and whether
    they are absent, of other code than this one's or of an earlier batch."""
    folder = Path(findings_path).parent
    mine = Path(findings_path).name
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
        rows.append(
            [
                e["notebook"],
                m.get("finished", "–")[:16],
                (m.get("commit") or "–")[:10],
                ", ".join(x for x in notes if x),
            ]
        )
    text = wrap(
        f"Findings read from {folder.relative_to(PROJECT_ROOT) if folder.is_relative_to(PROJECT_ROOT) else folder}/ "
        f"(its batch started {started[:16] or 'at an unknown time'}; this code: commit "
        f"{(here['commit'] or '?')[:10]}{', uncommitted changes' if here['dirty'] else ''}). *other code*: run at "
        "another commit or with uncommitted changes; *earlier batch*: finished before that batch started."
    )
    provenance = md_table(["notebook", "finished", "commit", "note"], rows, shrink=("notebook", "note"))
    return text + "\n\n" + provenance + "\n\n" + published_before_after(read_csv_rows(PUBLISHED_BEFORE_CSV), entries)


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
        wrap(". ".join(c.rstrip(".") for c in caption if c) + ".")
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
                wrap(text + (f" {c['evidence']}" if c.get("evidence") else "") + (f" ({extra})" if extra else ""), "  ")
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
    return wrap(text)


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
            out += [wrap(f"**{study}{stop}** {para}"), ""]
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
    ledgers: str = "",
) -> str:
    """The whole document (see :func:`write_results_doc`)."""
    environment = environment or {}
    out = [
        "# Results",
        "",
        wrap(
            "What the full batch (`python -m visrl.batch`) found, notebook by notebook: the thesis' "
            "published values beside this reproduction's, the verdict on every claim, the key "
            "figures and how to reproduce each run. Written by the batch; do not edit by hand.",
        ),
        "",
        "## Results at a glance",
        "",
        glance_table(entries),
        "",
        wrap(
            "Verdict columns, thesis claims only (rows of data/thesis/claims.csv): *repr.* reproduced; "
            "*not repr.* not reproduced (the evidence goes the other way); *not shown* (the interval allows "
            "both); *untested* not tested (with the reason: not measured, or true by construction). "
            "*checks*: the project's own checks of what the thesis does not claim that hold / all; "
            "*hypoth.*: notebook 07's explanations of gaps that hold / all; *time*: run time.",
        ),
        "",
    ]
    out += [ledgers] if ledgers else []
    if environment:
        out += [
            "## Environment",
            "",
            wrap(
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
    atomic_write(path, render_results(entries, environment, ledger_sections(entries)))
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

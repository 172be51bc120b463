"""What a notebook judges, by **kind** (:data:`KINDS`): ``"thesis"``, a row of ``data/thesis/claims.csv`` (judged only
in the notebook its row names, worded as the row, so one claim gets one verdict); ``"check"``, the project's own test
of something the thesis does not claim; ``"hypothesis"``, an explanation of a gap (notebook 07). Only thesis claims
count in the ledger's verdict columns."""

from __future__ import annotations

import hashlib
import json
import os
import re
import textwrap
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from visrl.analysis.thesis import claims as thesis_claims
from visrl.analysis.verdicts import (  # noqa: F401  (re-exported: a judging cell imports from here)
    ALPHA,
    P_FLOOR_FLOAT,
    POWER_REQUIRED,
    VERDICTS,
    AllOf,
    Difference,
    Equivalence,
    MedianDifference,
    NotTested,
    Outcome,
    RankOrder,
    Ratio,
    Verdict,
    _p_text,
    runs_text,
)
from visrl.core.io import atomic_write
from visrl.core.notebook import FIGURE_SUFFIXES, PRINT_WIDTH, current_quick
from visrl.core.stats import holm
from visrl.core.validation import check_bool, check_choice, check_range

KINDS = ("thesis", "check", "hypothesis")
KIND_TITLES = {"thesis": "Thesis claims", "check": "Project checks", "hypothesis": "Hypotheses (explanations of gaps)"}
FINDINGS_VERSION = 3


@cache
def _thesis_rows() -> dict[str, dict]:
    return {r.pop("claim_id"): r for r in thesis_claims().to_dict("records")}  # the key is taken out first


@dataclass
class Claim:
    """One judged item; the fields are those of the findings JSON (version 3)."""

    claim_id: str
    claim: str
    kind: str
    verdict: str
    evidence: str
    test: str = ""
    p_value: float | str | None = None
    p_holm: float | str | None = None
    margin: Any = None
    runs_needed: int | None = None
    robust: bool = False
    power: float | None = None  # the power the notebook declared for this test at this size
    thesis: dict | None = None  # the claims.csv row of a thesis claim (section, wording, ...)
    outcome: Outcome | None = field(default=None, repr=False, compare=False)
    p_raw: float | None = field(default=None, repr=False)
    p_adj: float | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("claim_id", "kind", "claim", "verdict", "evidence", "test")}
        d |= {k: _json_number(getattr(self, k)) for k in ("p_value", "p_holm", "margin")}
        return d | {"runs_needed": self.runs_needed, "robust": self.robust, "thesis": self.thesis}


def _json_number(x):
    """A number as the findings JSON holds it (NaN and infinities as null); lists element-wise."""
    if x is None or isinstance(x, str | bool | np.bool_):
        return x if not isinstance(x, np.bool_) else bool(x)
    if isinstance(x, list | tuple | np.ndarray | pd.Series):
        return [_json_number(v) for v in x]
    if isinstance(x, np.integer):
        return int(x)
    x = float(x)
    return x if np.isfinite(x) else None


def frame_hash(df: pd.DataFrame) -> str:
    """SHA-256 of a frame's values and index (``pd.util.hash_pandas_object``): same numbers, same hash."""
    if not isinstance(df, pd.DataFrame | pd.Series):
        raise ValueError(f"df must be a pandas DataFrame or Series; got {type(df).__name__}")
    return hashlib.sha256(pd.util.hash_pandas_object(df, index=True).values.tobytes()).hexdigest()


def p_shown(p) -> str:
    return "" if p is None else _p_text(p) if isinstance(p, float) else str(p)


def _where(c: dict) -> str:
    where = (c.get("thesis") or {}).get("where")
    return f" (thesis, {where})" if where else ""


def by_kind(claims: list[dict]) -> list[tuple[str, list[dict]]]:
    """The items (findings JSON dicts) per kind, in the order of :data:`KINDS`, empty kinds left out."""
    return [(k, items) for k in KINDS if (items := [c for c in claims if c["kind"] == k])]


def evidence_lines(text: str, width: int = PRINT_WIDTH) -> list[str]:
    out = []
    for part in (p.strip() for p in str(text).split("; ")):
        if part:
            out += textwrap.wrap(part, width, initial_indent="    ", subsequent_indent="      ", break_long_words=False)
    return out


def _wrap_id(text: str, width: int) -> list[str]:
    """An id wrapped after its underscores (a part longer than ``width`` is split); nothing is cut."""
    lines = [""]
    for part in re.split(r"(?<=_)", text):
        if lines[-1] and len(lines[-1]) + len(part) > width:
            lines.append("")
        lines[-1] += part
        while len(lines[-1]) > width:
            lines[-1:] = [lines[-1][:width], lines[-1][width:]]
    return lines


def wrapped_table(headers: list[str], rows: list[list[str]], widths: list[int]) -> str:
    lines = [" ".join(h.ljust(w) for h, w in zip(headers, widths)).rstrip(), " ".join("-" * w for w in widths)]
    for r in rows:
        cs = [_wrap_id(str(r[0]), widths[0])]  # the id column, then the others wrapped at their spaces
        cs += [textwrap.wrap(str(v), w, break_on_hyphens=False) or [""] for v, w in zip(r[1:], widths[1:])]
        for k in range(max(len(c) for c in cs)):
            lines.append(" ".join((c[k] if k < len(c) else "").ljust(w) for c, w in zip(cs, widths)).rstrip())
    return "\n".join(lines)


@dataclass
class Findings:
    """One notebook's judged items (final verdicts: Holm over all its p-values), tables, figures and result hashes;
    :meth:`finalize` asserts ``robust=True`` claims only at a declared ``power`` >= :data:`POWER_REQUIRED`."""

    notebook: str
    seed: int | None = None
    params: dict = field(default_factory=dict)
    quick: bool | None = None
    alpha: float = ALPHA
    claims: list[Claim] = field(default_factory=list)
    comparisons: list[dict] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)
    result_hashes: dict = field(default_factory=dict)
    inputs: dict = field(default_factory=dict)  # per claim id, the values its test was given
    tables: list[dict] = field(default_factory=list)  # text tables docs/results.md shows as they are (add_table)

    def _add(self, claim: Claim) -> Claim:
        for c in self.claims:
            if c.claim_id == claim.claim_id and (c.claim, c.kind) != (claim.claim, claim.kind):
                raise ValueError(
                    f"claim_id {claim.claim_id!r} is already used for another item ({c.kind}: {c.claim!r}); "
                    "ids must be unique"
                )
        self.claims = [c for c in self.claims if c.claim_id != claim.claim_id] + [claim]  # a re-run cell replaces
        return claim

    def judge(
        self,
        claim_id: str,
        claim: str | None,
        test,
        *,
        kind: str = "thesis",
        robust: bool = False,
        power: float | None = None,
        evidence: str = "",
    ) -> Claim:
        """Judge one item with ``test`` and record it (a thesis claim's ``claim`` is None: claims.csv's wording)."""
        check_choice("kind", kind, KINDS)
        claim_id = str(claim_id).strip()
        if not claim_id:
            raise ValueError("claim_id must be a non-empty string")
        row = _thesis_rows().get(claim_id) if kind == "thesis" else None
        if kind == "thesis" and row is None:
            raise ValueError(
                f"claim_id {claim_id!r} of kind 'thesis' is not a row of data/thesis/claims.csv; add the thesis' "
                "words there, or judge it as kind='check' (the project's own test) or kind='hypothesis'"
            )
        if row is not None and row.get("notebook") and not self.notebook.startswith(row["notebook"]):
            # one judging place per thesis claim: the same claim cannot get two verdicts
            raise ValueError(
                f"thesis claim {claim_id!r} is judged in notebook {row['notebook']} (data/thesis/claims.csv), "
                f"not in {self.notebook!r}"
            )
        if row is not None and claim is not None and " ".join(str(claim).split()) != " ".join(row["claim"].split()):
            # a thesis claim is worded once, to its quote, in claims.csv: a notebook does not retype it
            raise ValueError(
                f"thesis claim {claim_id!r} takes its wording from data/thesis/claims.csv; pass claim=None "
                f"(got {claim!r})"
            )
        text = str(claim).strip() if claim is not None else (row or {}).get("claim", "")
        if not text:
            raise ValueError(
                f"claim must be a non-empty string for a {kind} (only a thesis claim takes it from claims.csv)"
            )
        check_bool("robust", robust)
        if power is not None:
            power = check_range("power", power, 0.0, 1.0)
        if not hasattr(test, "evaluate"):
            raise ValueError(f"test must be one of visrl.analysis.verdicts' tests; got {test!r}")
        out = test.evaluate(self.alpha)
        ev = f"{evidence.strip()}; {out.evidence}" if evidence.strip() else out.evidence
        c = Claim(claim_id, text, kind, out.decide(None), ev, out.test, margin=out.margin, robust=robust,
                  power=power, thesis=row, outcome=out, p_raw=out.p_value)  # fmt: skip
        self._add(c)
        self._update()
        print(textwrap.fill(f"{kind}: {claim_id}: {text}", PRINT_WIDTH, subsequent_indent="  "))
        print("\n".join(evidence_lines(c.evidence)))
        if c.p_raw is not None:
            line = f"p = {p_shown(c.p_value)} ({c.test}); verdict after Holm over the notebook: see the findings table"
            print(textwrap.fill(line, PRINT_WIDTH, initial_indent="    ", subsequent_indent="      "))
        else:
            print(f"    verdict: {c.verdict}")
        if robust and (power is None or power < POWER_REQUIRED):
            print(f"    (robust claim not asserted: declared power {power} < {POWER_REQUIRED} at this size)")
        return c

    def not_tested(self, claim_id: str, claim: str | None, reason: str, *, kind: str = "thesis") -> Claim:
        return self.judge(claim_id, claim, NotTested(reason), kind=kind)

    def _update(self) -> None:
        with_p = [c for c in self.claims if c.p_raw is not None and np.isfinite(c.p_raw)]
        adj = holm([c.p_raw for c in with_p]) if with_p else []
        for c, pa in zip(with_p, adj):
            c.p_adj = float(pa)
            floor = c.outcome.p_floor if c.outcome else None
            at_floor = bool(floor) and c.p_raw <= 1.0 / floor + 1e-15
            c.p_value = _p_text(c.p_raw, floor) if at_floor or c.p_raw < P_FLOOR_FLOAT else float(c.p_raw)
            k = round(pa * floor) if floor else 0
            c.p_holm = f"< {k}/{floor}" if at_floor and pa < 1 else _p_text(pa) if pa < P_FLOOR_FLOAT else float(pa)
        for c in self.claims:
            if c.outcome is not None:
                c.verdict = c.outcome.decide(c.p_adj)
                c.runs_needed = c.outcome.runs_needed if c.verdict == "not shown" else None

    def finalize(self) -> list[Claim]:
        self._update()
        for c in self.claims:
            if c.robust and c.outcome is not None and c.power is not None and c.power >= POWER_REQUIRED:
                assert c.verdict != "not reproduced", (
                    f"robust claim failed: {c.claim_id} ({c.claim}) at seed {self.seed}: verdict {c.verdict!r}; "
                    f"evidence: {c.evidence}; p = {c.p_value}, Holm {c.p_holm}"
                )
        return self.claims

    def keep_inputs(self, claim_id: str, **values) -> None:
        """Store the values a claim's test was given (tests/test_pinned.py re-judges the full run's)."""
        if claim_id not in {c.claim_id for c in self.claims}:
            raise ValueError(f"keep_inputs: {claim_id!r} is not judged (yet) in {self.notebook}")
        self.inputs[claim_id] = json.loads(json.dumps(values, default=_json_default))

    def compare(self, table: dict) -> dict:
        """Record a side-by-side table (as :func:`visrl.analysis.tables.side_by_side` returns it)."""
        need = {"table_id", "title", "rule", "rows"}
        if not isinstance(table, dict) or not need <= set(table):
            raise ValueError(f"table must be a dict with the keys {sorted(need)}")
        self.comparisons = [t for t in self.comparisons if t["table_id"] != table["table_id"]] + [table]
        return table

    def add_table(self, table_id: str, title: str, frame: pd.DataFrame, shrink=()) -> dict:
        """Record a table the notebook formatted (each cell as its text; the ``shrink`` columns may be
        shortened to fit the page), e.g. notebook 07's readings table."""
        headers, rows = list(map(str, frame.columns)), frame.astype(str).to_numpy().tolist()
        table = dict(table_id=str(table_id), title=str(title), headers=headers, rows=rows, shrink=list(shrink))
        self.tables = [t for t in self.tables if t["table_id"] != table["table_id"]] + [table]
        return table

    def record_frame(self, name: str, df: pd.DataFrame) -> str:
        self.result_hashes[str(name)] = h = frame_hash(df)
        return h

    def add_figure(self, name) -> str:
        """Record a figure or animation of ``figures/`` (a name or path; a bare name means a ``.png``)."""
        if name is None:
            raise ValueError("name must be a figure name or path; got None")
        fname = Path(name).name
        if Path(fname).suffix not in FIGURE_SUFFIXES:
            fname += ".png"
        if fname not in self.figures:
            self.figures.append(fname)
        return fname

    def render(self, width: int = PRINT_WIDTH) -> str:
        """Per kind a wrapped table (id, verdict, Holm p, claim; nothing cut), then every item's evidence."""
        self._update()
        groups, out = by_kind([c.to_dict() for c in self.claims]), []
        for kind, items in groups:
            n = {v: sum(c["verdict"] == v for c in items) for v in VERDICTS}
            out.append(f"{KIND_TITLES[kind]}: " + ", ".join(f"{k} {v}" for v, k in n.items() if k))
            rows = [[c["claim_id"], c["verdict"], p_shown(c["p_holm"]), c["claim"] + _where(c)] for c in items]
            out += [wrapped_table(["id", "verdict", "p (Holm)", "claim"], rows, [26, 14, 9, width - 52]), ""]
        out.append("Evidence:")
        for c in (c for _, items in groups for c in items):
            p = c["p_value"] is not None and f"; p = {p_shown(c['p_value'])}, Holm {p_shown(c['p_holm'])} ({c['test']})"
            out.append(f"- {c['claim_id']} [{c['verdict']}]")
            out += evidence_lines(
                c["evidence"] + (p or "") + ("; " + runs_text(c["runs_needed"]) if c["runs_needed"] else ""), width
            )
        return "\n".join(out)

    def show(self) -> None:
        print(self.render())

    def to_dict(self) -> dict:
        self._update()
        quick = self.quick if self.quick is not None else current_quick()
        return {
            "version": FINDINGS_VERSION,
            "notebook": self.notebook,
            "quick": quick,
            "seed": self.seed,
            "params": json.loads(json.dumps(self.params, default=str)),
            "claims": [c.to_dict() for c in self.claims],
            "counts": {
                k: {v: sum(c.kind == k and c.verdict == v for c in self.claims) for v in VERDICTS} for k in KINDS
            },
            "comparisons": json.loads(json.dumps(self.comparisons, default=_json_default)),
            "figures": list(self.figures),
            "result_hashes": dict(self.result_hashes),
            "inputs": dict(self.inputs),
            "tables": list(self.tables),
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, allow_nan=False)

    def save(self, path: str | os.PathLike | None) -> Path | None:
        """Finalize and write the findings JSON to ``path`` atomically (``None``: write nothing)."""
        self.finalize()
        return None if path is None else atomic_write(path, self.to_json())


def _json_default(x):
    if isinstance(x, np.ndarray | pd.Series):
        return _json_number(np.asarray(x, float))
    return _json_number(x) if isinstance(x, np.generic) else str(x)

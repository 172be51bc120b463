"""The thesis' numbers side by side with visrl's, and narrow frames to show.

:func:`side_by_side` joins each published value (:func:`visrl.analysis.thesis.published`) with visrl's mean over
runs, its 95% interval and their ratio, with a verdict by a rule declared before the numbers: ``"within 20%"`` (any
percentage) is reproduced when the whole interval lies within +-20% of the thesis value, not reproduced when wholly
outside, else not shown; ``"same rank order"`` ranks each task's conditions by the thesis value and by visrl's mean,
reproduced where a condition's ranks agree. Fewer than two runs give "not shown", no measurement "not tested"."""

from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from visrl.analysis.thesis import PUBLISHED_COLUMNS, published
from visrl.analysis.verdicts import band_verdict, fmt_value
from visrl.core.stats import finite_values, mean_ci

RULES = ("within N%", "same rank order")


def parse_rule(rule: str) -> tuple[str, float | None]:
    text = str(rule).strip().lower()
    m = re.fullmatch(r"within\s+(\d+(?:\.\d+)?)\s*%", text)
    if m:
        return "within", float(m.group(1)) / 100.0
    if text.startswith("same rank order"):
        return "rank", None
    raise ValueError(f"rule must be one of {list(RULES)} (e.g. 'within 20%'); got {rule!r}")


def side_by_side(
    measured_runs: pd.DataFrame,
    where: str,
    measure: str,
    rule: str,
    *,
    table_id: str | None = None,
    title: str | None = None,
    thesis: pd.DataFrame | None = None,
) -> tuple[pd.DataFrame, dict]:
    """The thesis' values of ``where`` / ``measure`` beside visrl's with a verdict per row: ``(frame, table)`` to show
    and for ``Findings.compare``. ``measured_runs``: one row per run with ``task``, the rows' condition columns and
    ``measure`` (else ``"value"``)."""
    kind, tol = parse_rule(rule)
    if not isinstance(measured_runs, pd.DataFrame):
        raise ValueError(f"measured_runs must be a DataFrame with one row per run; got {type(measured_runs).__name__}")
    value = measure if measure in measured_runs.columns else "value"
    if value not in measured_runs.columns or "task" not in measured_runs.columns:
        raise ValueError(f"measured_runs must have the columns 'task' and {value!r}; has {list(measured_runs.columns)}")
    thesis = published(where=where) if thesis is None else thesis
    pub = thesis[(thesis["where"] == where) & (thesis["measure"] == measure)].reset_index(drop=True)
    if pub.empty:
        raise ValueError(f"no published value for where={where!r}, measure={measure!r}")
    key_columns = [c for c in pub.columns if c not in PUBLISHED_COLUMNS]
    rows = []
    for _, r in pub.iterrows():
        keys = {k: str(r[k]) for k in key_columns if str(r[k]) != ""}
        if missing := [k for k in keys if k not in measured_runs.columns]:
            raise ValueError(f"measured_runs must have the condition columns {missing} used by {where!r}")
        sel = measured_runs["task"].astype(str) == str(r["task"])
        for k, v in keys.items():
            sel &= measured_runs[k].astype(str) == v
        vals = finite_values(measured_runs.loc[sel, value])
        row = comparison_row(str(r["task"]), str(r["condition"]), measure, float(r["value"]), mean_ci(vals), vals.size)
        rows.append(row | {"_short": " / ".join(keys.values()) if keys else "-", "verdict": _verdict(kind, tol, row)})
    if kind == "rank":
        _rank_verdicts(rows)
    table = comparison(table_id or f"{where}: {measure}", title or f"{where}, {measure}", rule, rows)
    return comparison_frame(rows), table


def comparison_row(task: str, condition: str, measure: str, thesis: float, interval, n_runs: int, **extra) -> dict:
    """One row of a side-by-side table: the thesis' value beside visrl's (mean, low, high) over ``n_runs``."""
    m, lo, hi = interval
    ratio = m / thesis if n_runs and thesis != 0 else np.nan
    row = {"task": task, "condition": condition, "measure": measure, "thesis": thesis, "visrl_mean": m}
    return row | {"ci_low": lo, "ci_high": hi, "n_runs": int(n_runs), "ratio": ratio, **extra}


def comparison_frame(rows: list[dict]) -> pd.DataFrame:

    def shown(r):
        ci = f" [{fmt_value(r['ci_low'])}, {fmt_value(r['ci_high'])}]" if np.isfinite(r["ci_low"]) else ""
        band = {"band": f"[{fmt_value(r['band'][0])}, {fmt_value(r['band'][1])}]"} if "band" in r else {}
        return {
            "task": r["task"],
            "condition": r.get("_short", r["condition"]),
            **band,
            "thesis": fmt_value(r["thesis"]),
            "visrl (95% CI)": fmt_value(r["visrl_mean"]) + ci,
            "n": r["n_runs"],
            "ratio": round(r["ratio"], 2) if np.isfinite(r["ratio"]) else np.nan,
            "verdict": r["verdict"],
        }

    return pd.DataFrame([shown(r) for r in rows])


def comparison(table_id: str, title: str, rule: str, rows: list[dict]) -> dict:
    """The dict ``Findings.compare`` records (non-finite numbers as None, display-only keys dropped)."""
    clean = [
        {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in r.items() if k != "_short"}
        for r in rows
    ]
    return {"table_id": table_id, "title": title, "rule": rule, "rows": clean}


def _verdict(kind: str, tol: float | None, row: dict) -> str:
    if row["n_runs"] == 0:
        return "not tested"
    if kind == "rank":
        return "not shown" if row["n_runs"] < 2 else ""
    t = row["thesis"]  # no interval: band_verdict's "not shown"
    return band_verdict(row["ci_low"], row["ci_high"], sorted((t * (1 - tol), t * (1 + tol))))


def _rank_verdicts(rows: list[dict]) -> None:
    """Per task: a condition is reproduced where its rank by visrl's mean equals its rank by the thesis'."""
    for task in dict.fromkeys(r["task"] for r in rows):
        group = [r for r in rows if r["task"] == task and r["verdict"] == ""]
        if len(group) < 2:
            for r in group:
                r["verdict"] = "not shown"
            continue
        thesis_rank = pd.Series([r["thesis"] for r in group]).rank(method="min").to_numpy()
        visrl_rank = pd.Series([r["visrl_mean"] for r in group]).rank(method="min").to_numpy()
        for r, a, b in zip(group, thesis_rank, visrl_rank):
            r["verdict"] = "reproduced" if a == b else "not reproduced"


def narrow(
    df: pd.DataFrame,
    columns: Sequence[str] | None = None,
    decimals: int | Mapping[str, int] = 2,
    rename: Mapping[str, str] | None = None,
) -> pd.DataFrame:
    """A copy of ``df`` to show: ``columns`` (``rename``d), floats rounded, paths as file names."""
    out = (df if columns is None else df[list(columns)]).rename(columns=dict(rename or {}))  # a copy
    for c in out.columns:
        if out[c].map(lambda v: isinstance(v, os.PathLike)).any():
            out[c] = out[c].map(lambda v: os.path.basename(os.fspath(v)) if isinstance(v, os.PathLike) else v)
    return out.round(decimals if isinstance(decimals, int) else dict(decimals))

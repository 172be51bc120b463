"""The thesis' published values (``published.csv``, one row per number) and claims (``claims.csv``, one row per
qualitative claim) of ``data/thesis/`` (its README): notebooks compare with these rows instead of retyping the thesis
(tests/thesis_quotes.py checks each quote against the thesis' text)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

DATA_DIR = Path(__file__).resolve().parents[2] / "data" / "thesis"
PUBLISHED_CSV = DATA_DIR / "published.csv"
CLAIMS_CSV = DATA_DIR / "claims.csv"
PUBLISHED_COLUMNS = ("chapter", "where", "task", "condition", "measure", "value", "unit", "note")
CLAIMS_COLUMNS = ("chapter", "where", "notebook", "claim_id", "claim", "quote", "narrower_form")


def parse_condition(condition: str) -> dict[str, str]:
    out: dict[str, str] = {}
    text = "" if condition is None or (isinstance(condition, float) and np.isnan(condition)) else str(condition)
    for part in filter(None, (p.strip() for p in text.split(";"))):
        key, sep, value = part.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"condition must be key=value pairs joined by ';'; got {condition!r}")
        out[key.strip()] = value.strip()
    return out


def _read(path: Path, columns: tuple[str, ...]) -> pd.DataFrame:
    if not path.is_file():
        raise FileNotFoundError(f"thesis data file not found: {path}")
    df = pd.read_csv(path, dtype=str, keep_default_na=False)
    if tuple(df.columns) != columns:
        raise ValueError(f"{path.name} must have the columns {list(columns)}; got {list(df.columns)}")
    return df


def published(where: str | None = None) -> pd.DataFrame:
    """The published values (all, or of ``where``), ``value`` a float, and a column per condition key."""
    df = _read(PUBLISHED_CSV, PUBLISHED_COLUMNS)
    df["value"] = df["value"].astype(float)
    parsed = [parse_condition(c) for c in df["condition"]]
    for k in dict.fromkeys(k for p in parsed for k in p):  # in order of first use
        if k in df.columns:
            raise ValueError(f"condition key {k!r} clashes with a column of {PUBLISHED_CSV.name}")
        df[k] = [p.get(k, "") for p in parsed]
    return df if where is None else df[df["where"] == where].reset_index(drop=True)


def published_value(where: str, task: str, condition: str, measure: str) -> float:
    """The one published value at (where, task, condition, measure); a KeyError unless exactly one row matches."""
    df = published()
    want = parse_condition(condition)
    same = [parse_condition(c) == want for c in df["condition"]]
    sel = df[(df["where"] == where) & (df["task"] == task) & (df["measure"] == measure) & np.asarray(same, dtype=bool)]
    if len(sel) != 1:
        raise KeyError(
            f"expected exactly one published value for where={where!r}, task={task!r}, "
            f"condition={condition!r}, measure={measure!r}; found {len(sel)}"
        )
    return float(sel["value"].iloc[0])


def declaration_rules(rows) -> pd.DataFrame:
    """A chapter's declared (claim id, form, data, test) rows as :func:`visrl.core.notebook.print_rules`' frame."""
    return pd.DataFrame(
        [(cid, f"{form}. Data: {data}. Test: {test}") for cid, form, data, test in rows], columns=["claim", "rule"]
    )


def claims() -> pd.DataFrame:
    return _read(CLAIMS_CSV, CLAIMS_COLUMNS)

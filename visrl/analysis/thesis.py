"""The thesis' published values and claims, as transcribed in ``data/thesis/``.

``published.csv`` holds one row per published number (chapter, place in the thesis, task,
condition, measure, value, unit, note) and ``claims.csv`` one row per qualitative claim
(chapter, place, notebook, claim id, claim, quote); see ``data/thesis/README.md``. Notebooks
compare their measurements with these rows instead of retyping the thesis' numbers; a claim's
quote is checked against the thesis' plain text (:data:`THESIS_TXT`, next to the project).
"""

from __future__ import annotations

import re
import unicodedata
from pathlib import Path

import numpy as np
import pandas as pd

DATA_DIR = Path(__file__).resolve().parents[2] / "data" / "thesis"
PUBLISHED_CSV = DATA_DIR / "published.csv"
CLAIMS_CSV = DATA_DIR / "claims.csv"
PUBLISHED_COLUMNS = ("chapter", "where", "task", "condition", "measure", "value", "unit", "note")
CLAIMS_COLUMNS = ("chapter", "where", "notebook", "claim_id", "claim", "quote", "narrower_form")
#: the thesis as plain text, shared next to the project (not part of the repository)
THESIS_TXT = Path(__file__).resolve().parents[3] / "shared" / "thesis" / "thesis.txt"
#: longest quote, in words (whitespace-separated tokens of the normalised quote)
QUOTE_MAX_WORDS = 30


def parse_condition(condition: str) -> dict[str, str]:
    """``"start=fixed;actions=primitive"`` -> ``{"start": "fixed", "actions": "primitive"}`` ("" -> {})."""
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


def published(chapter=None, where: str | None = None, task: str | None = None) -> pd.DataFrame:
    """The published values, optionally filtered by chapter, place and task.

    Columns: the file's columns (``value`` as float, the others as strings, ``condition``
    kept as written) followed by one column per condition key (in order of first use),
    holding that key's value or "" where the row does not set it.
    """
    df = _read(PUBLISHED_CSV, PUBLISHED_COLUMNS)
    df["value"] = df["value"].astype(float)
    parsed = [parse_condition(c) for c in df["condition"]]
    keys: list[str] = []
    for p in parsed:
        keys += [k for k in p if k not in keys]
    for k in keys:
        if k in df.columns:
            raise ValueError(f"condition key {k!r} clashes with a column of {PUBLISHED_CSV.name}")
        df[k] = [p.get(k, "") for p in parsed]
    if chapter is not None:
        df = df[df["chapter"] == str(chapter)]
    if where is not None:
        df = df[df["where"] == where]
    if task is not None:
        df = df[df["task"] == task]
    return df.reset_index(drop=True)


def published_value(where: str, task: str, condition: str, measure: str) -> float:
    """The one published value at (where, task, condition, measure).

    ``condition`` is compared as parsed key=value pairs, so their order does not matter.
    Raises ``KeyError`` naming the arguments unless exactly one row matches.
    """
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
    """A chapter's declared claims, ``rows`` of (claim id, form, data, test), as the two columns
    (claim, rule) that :func:`visrl.core.notebook.print_rules` prints as wrapped lines."""
    return pd.DataFrame(
        [(cid, f"{form}. Data: {data}. Test: {test}") for cid, form, data, test in rows], columns=["claim", "rule"]
    )


def claims(notebook: str | int | None = None) -> pd.DataFrame:
    """The thesis' qualitative claims (all columns strings), optionally of one notebook ("01" or 1)."""
    df = _read(CLAIMS_CSV, CLAIMS_COLUMNS)
    if notebook is not None:
        nb = f"{int(notebook):02d}" if str(notebook).isdigit() else str(notebook)
        df = df[df["notebook"] == nb]
    return df.reset_index(drop=True)


# the whole normalisation, in order (nothing else is changed, case included)
_NORMALISE = (
    (re.compile("\u00ad"), ""),  # soft hyphens
    (re.compile(r"(?<=[A-Za-z])-[ \t]*\r?\n[ \t]*(?=[a-z])"), ""),  # a word hyphenated at a line end
    (re.compile(r"</?(?:i|b|em|strong)>"), ""),  # HTML emphasis tags
    (re.compile(r"\*+"), ""),  # markdown emphasis (*word*, **word**)
    (re.compile("[\u201c\u201d\u201e\u201f\u00ab\u00bb]"), '"'),  # double quotation marks
    (re.compile("[\u2018\u2019\u201a\u201b]"), "'"),  # single quotation marks and apostrophes
    (re.compile("[\u2010\u2011\u2012\u2013\u2014\u2015\u2212]"), "-"),  # hyphen and dash variants, minus
    (re.compile(r"\s+"), " "),  # any run of whitespace (line breaks, tabs, no-break spaces)
)


def normalise_text(text: str) -> str:
    """``text`` with the layout and markup differences of :data:`_NORMALISE` removed (Unicode NFC
    first); the words, their case and their punctuation are kept, so a quote must be verbatim."""
    out = unicodedata.normalize("NFC", str(text))
    for pattern, repl in _NORMALISE:
        out = pattern.sub(repl, out)
    return out.strip()


def quote_words(quote: str) -> int:
    """Words of ``quote``: whitespace-separated tokens of the normalised quote."""
    return len(normalise_text(quote).split())


def find_quote(quote: str, text: str) -> int:
    """Where the normalised ``quote`` starts in the normalised ``text`` (-1: not there).

    A quote is one unbroken stretch of the thesis: no omission marks ("[…]") bridge a gap.
    ``text`` is normalised here; pass it already normalised (:func:`normalise_text` is
    idempotent) to check many quotes quickly.
    """
    quote = normalise_text(quote)
    if not quote:
        raise ValueError("quote must not be empty")
    return normalise_text(text).find(quote)

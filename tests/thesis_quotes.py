"""The thesis' plain text and the normalisation its quotes are checked under (data/thesis/claims.csv,
docs/method.md): layout and markup differences removed, the words, their case and their punctuation
kept, so a quote must be verbatim."""

import re
import unicodedata
from pathlib import Path

#: the thesis as plain text, shared next to the project (not part of the repository)
THESIS_TXT = Path(__file__).resolve().parents[2] / "shared" / "thesis" / "thesis.txt"
#: longest quote, in words (whitespace-separated tokens of the normalised quote)
QUOTE_MAX_WORDS = 30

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

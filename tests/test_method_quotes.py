"""Every thesis quote in docs/method.md is verbatim, short, free of withheld numbers and in the section it cites.

The marker (documented at the top of docs/method.md, §1.1): a thesis quote is a Markdown blockquote line
``> thesis WHERE: QUOTE``, WHERE being ``Abstract``, ``ch. N``, ``ch. 2 §ROMAN[.LETTER[.n]]``, ``§N.N[.N]`` or
``App. A`` / ``App. B[.n]``, optionally followed by a comma and a note (a table or figure name). Every
blockquote line of the document must have that form, so no quote escapes the check. Quotes are compared
after :func:`visrl.analysis.thesis_quotes.normalise_text`, the normalisation of the claims' quotes
(tests/test_thesis_data.py).
"""

import re
from pathlib import Path

import pytest
import thesis_quotes

METHOD_MD = Path(__file__).resolve().parents[1] / "docs" / "method.md"
#: longest quote in docs/method.md, in words (the brief: "at most about 40 words")
MAX_WORDS = 40
QUOTE_LINE = re.compile(r"^> thesis (?P<where>[^:]+): (?P<quote>.+)$")
# where: the section part first, then an optional ", note"
WHERE = re.compile(
    r"^(?:(?P<abstract>Abstract)|ch\. (?P<ch>\d)(?: §(?P<roman>[IVX]+)(?:\.(?P<letter>[A-F])(?:\.\d)?)?)?"
    r"|§(?P<num>\d(?:\.\d)+)|App\. (?P<app>[AB])(?:\.(?P<appsub>\d))?)(?:, .+)?$"
)


def method_quotes() -> list[tuple[int, str, str]]:
    """(line number, where, quote) of every thesis quote in docs/method.md; a blockquote line of
    another form is an error (it would be a quote the test does not see)."""
    out = []
    for n, line in enumerate(METHOD_MD.read_text(encoding="utf-8").splitlines(), 1):
        if not line.startswith(">"):
            continue
        m = QUOTE_LINE.match(line)
        if not m:
            raise ValueError(f"docs/method.md:{n}: a blockquote must be '> thesis WHERE: QUOTE'; got {line!r}")
        out.append((n, m["where"], m["quote"]))
    return out


def where_path(where: str) -> tuple[str, ...]:
    """The section path a WHERE names, e.g. "§4.2.3" -> ("ch4", "4.2", "4.2.3"), "ch. 2 §V.A.3" ->
    ("ch2", "V", "V.A")."""
    m = WHERE.match(where)
    if not m:
        raise ValueError(f"thesis WHERE {where!r} is not Abstract, ch. N, ch. 2 §ROMAN[.LETTER], §N.N or App. X")
    if m["abstract"]:
        return ("abstract",)
    if m["ch"]:
        path = (f"ch{m['ch']}",)
        if m["roman"]:
            path += (m["roman"],)
            if m["letter"]:
                path += (f"{m['roman']}.{m['letter']}",)
        return path
    if m["num"]:
        parts = m["num"].split(".")
        return (f"ch{parts[0]}",) + tuple(".".join(parts[: i + 1]) for i in range(1, len(parts)))
    return (f"app{m['app']}",) + ((f"{m['app']}.{m['appsub']}",) if m["appsub"] else ())


def _heading_path(line: str, chapter: str | None, roman: str | None) -> tuple[str, ...] | None:
    """The section path of a heading line of the thesis text, None for any other line."""
    text = line.strip()
    if text == "Abstract":
        return ("abstract",)
    if text == "List of abbreviations and symbols":
        return ("front",)
    if text == "Introduction" and chapter in (None, "abstract", "front"):
        return ("ch1",)
    if re.fullmatch(r"[2-6]", text):
        return (f"ch{text}",)
    if line == "Conclusion":
        return ("ch7",)
    if line == "Gridworld Implementation Details":
        return ("appA",)
    if line == "B":
        return ("appB",)
    if m := re.match(r"^(\d)((?:\.\d)+)\. [A-Z]", line):
        parts = (m[1] + m[2]).split(".")
        return (f"ch{parts[0]}",) + tuple(".".join(parts[: i + 1]) for i in range(1, len(parts)))
    if m := re.match(r"^B\.(\d)\. ", line):
        return ("appB", f"B.{m[1]}")
    if chapter == "ch2":
        if m := re.match(r"^(I|II|III|IV|V|VI)\. [A-Z]", line):
            return ("ch2", m[1])
        if roman and (m := re.match(r"^([A-F])\. [A-Z]", line)):
            return ("ch2", roman, f"{roman}.{m[1]}")
    return None


def section_spans(raw: str, text: str) -> dict[tuple[str, ...], tuple[int, int]]:
    """Each section path of the thesis -> its (start, end) in the normalised ``text``."""
    starts: list[tuple[tuple[str, ...], int]] = []
    chapter = roman = None
    pos = 0
    lines = raw.splitlines()
    for i, line in enumerate(lines):
        path = _heading_path(line, chapter, roman)
        if path is None:
            continue
        if re.fullmatch(r"\s*\d\s*", line):  # a chapter number: found with its title (the next line of text)
            line += " " + next(t for t in lines[i + 1 :] if t.strip())
        if len(path) == 1:
            chapter, roman = path[0], None
        elif path[0] == "ch2" and len(path) == 2:
            roman = path[1]
        found = text.find(thesis_quotes.normalise_text(line), pos)
        assert found >= 0, f"heading {line!r} not found in the normalised thesis"
        starts.append((path, found))
        pos = found + 1
    spans = {}
    for i, (path, start) in enumerate(starts):
        end = next((s for p, s in starts[i + 1 :] if p[: len(path)] != path), len(text))
        spans.setdefault(path, (start, end))
    return spans


@pytest.fixture(scope="module")
def thesis_text() -> tuple[str, str]:
    if not thesis_quotes.THESIS_TXT.is_file():
        pytest.skip(f"the thesis text is not here ({thesis_quotes.THESIS_TXT}): docs/method.md quotes not checked")
    raw = thesis_quotes.THESIS_TXT.read_text(encoding="utf-8")
    return raw, thesis_quotes.normalise_text(raw)


def test_quotes_are_marked_short_and_free_of_withheld_numbers():
    quotes = method_quotes()
    assert len(quotes) >= 60, f"docs/method.md should quote the thesis for its rules; found {len(quotes)} quotes"
    long = [(n, thesis_quotes.quote_words(q)) for n, _, q in quotes if thesis_quotes.quote_words(q) > MAX_WORDS]
    assert not long, f"quotes longer than {MAX_WORDS} words (line, words): {long}"
    withheld = [n for n, _, q in quotes if "withheld" in q.lower()]
    assert not withheld, f"quotes carrying a withheld number (lines): {withheld}"
    bridged = [n for n, _, q in quotes if re.search(r"\[\s*(?:\.\.\.|…)\s*\]|\.\.\.|…", q)]
    assert not bridged, f"a quote is one unbroken stretch, no omission marks (lines): {bridged}"
    for _, where, _ in quotes:
        where_path(where)  # raises with the offending WHERE


def test_quotes_verbatim_in_the_cited_section(thesis_text):
    raw, text = thesis_text
    spans = section_spans(raw, text)
    missing, misplaced = [], []
    for n, where, quote in method_quotes():
        # text is normalised once; find_quote would normalise all of it again for every quote
        needle = thesis_quotes.normalise_text(quote)
        if text.find(needle) < 0:
            missing.append((n, quote[:60]))
            continue
        path = where_path(where)
        assert path in spans, f"docs/method.md:{n}: the thesis has no section {where!r}"
        start, end = spans[path]
        # a quote may occur more than once; it is placed right if one occurrence is in the section
        if not any(start <= m.start() < end for m in re.finditer(re.escape(needle), text)):
            misplaced.append((n, where, quote[:60]))
    assert not missing, f"quotes of docs/method.md not verbatim in {thesis_quotes.THESIS_TXT} (line, start): {missing}"
    assert not misplaced, f"quotes found outside the section they cite (line, where, start): {misplaced}"


def test_a_changed_word_or_a_wrong_section_fails(thesis_text):
    raw, text = thesis_text
    spans = section_spans(raw, text)
    n, where, quote = next(q for q in method_quotes() if q[1] == "§4.1")
    assert thesis_quotes.find_quote(quote, text) >= 0
    words = quote.split()
    i = next(k for k, w in enumerate(words) if w.isalpha() and len(w) > 3)
    changed = " ".join(words[:i] + [words[i] + "s"] + words[i + 1 :])
    assert thesis_quotes.find_quote(changed, text) < 0, f"docs/method.md:{n}: a changed word still matched"
    start, end = spans[where_path("§4.2.3")]
    assert not start <= thesis_quotes.find_quote(quote, text) < end  # a §4.1 sentence is not in §4.2.3
    with pytest.raises(ValueError, match="WHERE"):
        where_path("chapter four")


def test_section_paths():
    assert where_path("§4.2.3") == ("ch4", "4.2", "4.2.3")
    assert where_path("ch. 2 §V.A.3") == ("ch2", "V", "V.A")
    assert where_path("ch. 2 §IV, Table 1") == ("ch2", "IV")
    assert where_path("App. B.1") == ("appB", "B.1")
    assert where_path("Abstract") == ("abstract",)

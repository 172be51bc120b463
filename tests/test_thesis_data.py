"""The transcribed thesis values and claims (data/thesis/) and their loader."""

import math
import re
from pathlib import Path

import pandas as pd
import pytest
import thesis_quotes

from visrl.analysis import thesis

TABLE1_CONDITIONS = {
    "start=fixed;actions=primitive",
    "start=fixed;actions=extended",
    "start=random;actions=primitive",
    "start=random;actions=extended",
}


@pytest.fixture(scope="module")
def pub():
    return thesis.published()


@pytest.fixture(scope="module")
def raw():
    return pd.read_csv(thesis.PUBLISHED_CSV, dtype=str, keep_default_na=False)


def test_columns(raw):
    assert list(raw.columns) == ["chapter", "where", "task", "condition", "measure", "value", "unit", "note"]
    claims = pd.read_csv(thesis.CLAIMS_CSV, dtype=str, keep_default_na=False)
    assert list(claims.columns) == [
        "chapter",
        "where",
        "notebook",
        "claim_id",
        "claim",
        "quote",
        "narrower_form",
    ]


def test_table1_complete(pub):
    t1 = pub[pub["where"] == "Table 1"]
    assert len(t1) == 16
    for task in ("one_goal", "two_goal"):
        for measure in ("sum_of_steps", "steps_to_goal"):
            cell = t1[(t1["task"] == task) & (t1["measure"] == measure)]
            assert set(cell["condition"]) == TABLE1_CONDITIONS, (task, measure)
    assert set(t1["start"]) == {"fixed", "random"}
    assert set(t1["actions"]) == {"primitive", "extended"}
    assert (t1["unit"] == "steps").all()


def test_table41_complete(pub):
    t41 = pub[pub["where"] == "Table 4.1"]
    assert len(t41) == 10
    steps = t41[t41["measure"] == "mean_steps_last_100"]
    for state in ("absolute", "vision"):
        assert sorted(steps.loc[steps["state"] == state, "size"].astype(int)) == [20, 40, 60]
    assert list(steps.loc[steps["policy"] == "random", "size"]) == ["60"]
    states = t41[t41["measure"] == "distinct_states"]
    assert sorted(states["size"].astype(int)) == [20, 40, 60] and set(states["state"]) == {"absolute"}
    assert set(t41["task"]) == {"one_goal"}


def test_keys_unique_and_values_finite(raw, pub):
    assert not raw.duplicated(["where", "task", "condition", "measure"]).any()
    assert all(math.isfinite(float(v)) for v in raw["value"])
    assert pub["value"].dtype == float
    assert (raw["unit"].str.strip() != "").all()
    assert (raw["where"].str.strip() != "").all()
    assert (raw["chapter"].str.strip() != "").all()
    assert set(raw["task"]) <= {"one_goal", "two_goal", "corridor"}
    for c in raw["condition"]:
        thesis.parse_condition(c)  # every condition parses


@pytest.mark.parametrize(
    "where, task, condition, measure, value",
    [
        ("Table 1", "two_goal", "start=fixed;actions=primitive", "sum_of_steps", 61311.12),
        ("Table 1", "one_goal", "start=fixed;actions=extended", "steps_to_goal", 14.91),
        ("Table 1", "two_goal", "start=random;actions=extended", "steps_to_goal", 58.40),
        ("Table 1", "one_goal", "start=random;actions=primitive", "sum_of_steps", 20317.54),
        ("Table 4.1", "one_goal", "state=vision;size=60", "mean_steps_last_100", 1502),
        ("Table 4.1", "one_goal", "policy=random;size=60", "mean_steps_last_100", 4628),
        ("Table 4.1", "one_goal", "state=absolute;size=40", "distinct_states", 6400),
        ("§4.2.3", "one_goal", "state=absolute;size=20", "steps_to_final", 163000),
        ("§4.2.3", "one_goal", "state=absolute;size=60", "steps_to_final", 5500000),
        ("§4.2.3", "one_goal", "state=absolute;size=60", "episodes_to_final", 3000),
        ("§4.2.5", "two_goal", "state=vision", "mean_steps_extended_minus_baseline", 100),
        ("Table 1 text", "one_goal", "", "sum_of_steps_ratio_primitive_vs_extended", 2.5),
        ("Table 1 text", "two_goal", "", "sum_of_steps_ratio_primitive_vs_extended", 1.5),
        ("§6.1", "one_goal", "", "time_ratio_agent_vs_autopilot", 2.0),
        ("§6.1", "one_goal", "n_episodes=30", "final_outlier_steps_above", 20),
    ],
)
def test_spot_values(where, task, condition, measure, value):
    assert thesis.published_value(where, task, condition, measure) == pytest.approx(value)


def test_condition_order_does_not_matter():
    a = thesis.published_value("Table 1", "one_goal", "actions=primitive;start=fixed", "sum_of_steps")
    assert a == pytest.approx(15839.08)


def test_filters(pub):
    assert len(thesis.published(where="Table 1")) == len(pub[pub["where"] == "Table 1"]) == 16
    assert "condition" in pub.columns and "start" in pub.columns and "actions" in pub.columns


def test_claims():
    c = thesis.claims()
    assert len(c) > 0
    assert c["claim_id"].is_unique
    assert c["claim_id"].str.fullmatch(r"[a-z0-9]+(_[a-z0-9]+)*").all()
    assert (c["claim"].str.strip() != "").all()
    assert set(c["notebook"]) <= {"01", "02", "03", "04", "05", "06"}
    assert (c["quote"].str.strip() != "").all()
    assert (c["where"].str.strip() != "").all() and (c["chapter"].str.strip() != "").all()


NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
CHAPTERS = Path(__file__).resolve().parents[1] / "visrl" / "chapters"


def test_claims_notebooks_exist_and_judge_them():
    """Every claim names an existing notebook, and its id appears in that notebook or its chapter
    module (where the claims are declared and judged)."""
    c = thesis.claims()
    for nb, ids in c.groupby("notebook")["claim_id"]:
        books = sorted(NOTEBOOKS.glob(f"{nb}_*.ipynb"))
        assert len(books) == 1, f"notebook {nb!r} of data/thesis/claims.csv: found {books}"
        modules = sorted(CHAPTERS.glob(f"ch{nb}_*.py"))
        source = books[0].read_text() + "".join(m.read_text() for m in modules)
        missing = [i for i in ids if not re.search(rf"\b{re.escape(i)}\b", source)]
        assert not missing, f"claims of notebook {nb} judged nowhere in {books[0].name} or {modules}: {missing}"


def test_quotes_short():
    c = thesis.claims()
    long = {
        r.claim_id: thesis_quotes.quote_words(r.quote)
        for r in c.itertuples()
        if thesis_quotes.quote_words(r.quote) > 30
    }
    assert not long, f"quotes longer than {thesis_quotes.QUOTE_MAX_WORDS} words: {long}"


def test_quotes_verbatim_in_thesis():
    if not thesis_quotes.THESIS_TXT.is_file():
        pytest.skip(f"the thesis text is not here ({thesis_quotes.THESIS_TXT}): quotes not checked")
    text = thesis_quotes.normalise_text(thesis_quotes.THESIS_TXT.read_text(encoding="utf-8"))
    c = thesis.claims()
    missing = [r.claim_id for r in c.itertuples() if thesis_quotes.find_quote(r.quote, text) < 0]
    assert not missing, f"quotes not found verbatim in {thesis_quotes.THESIS_TXT}: {missing}"


def test_a_wrong_quote_fails():
    if not thesis_quotes.THESIS_TXT.is_file():
        pytest.skip(f"the thesis text is not here ({thesis_quotes.THESIS_TXT})")
    text = thesis_quotes.normalise_text(thesis_quotes.THESIS_TXT.read_text(encoding="utf-8"))
    right = "However, there is no learning with the vision-based states."
    assert thesis_quotes.find_quote(right, text) >= 0
    for wrong in (
        "However, there is only a little learning with the vision-based states.",  # a changed word
        "however, there is no learning with the vision-based states.",  # case is kept
        "The vision-based agent gets worse with training.",  # the invented claim
        "There is an improvement in the performance of the vision-based agent as the number of identifiable [\u2026] features are increased.",  # an omission bridges nothing
    ):
        assert thesis_quotes.find_quote(wrong, text) < 0, wrong


@pytest.mark.parametrize(
    "text, quote",
    [
        ("the \u201cvision\u201d state", 'the "vision" state'),  # curly double quotes
        ("the quadcopter\u2019s view", "the quadcopter's view"),  # curly apostrophe
        ("0.5 \u2013 0.6", "0.5 - 0.6"),  # en dash
        ("a perfor-\n   mance gain", "a performance gain"),  # hyphenated at a line end
        ("the *option* every **step**", "the option every step"),  # markdown emphasis
        ("one\n\n  two\tthree\u00a0four", "one two three four"),  # whitespace of any kind
    ],
)
def test_normalisation(text, quote):
    assert thesis_quotes.find_quote(quote, text) == 0
    assert thesis_quotes.find_quote(quote.replace("e", "a", 1) + " x", text) < 0


def test_a_quote_is_one_unbroken_stretch_and_words_are_counted():
    assert thesis_quotes.find_quote("start end", "start middle end") < 0
    assert thesis_quotes.find_quote("start [...] end", "start middle end") < 0
    assert thesis_quotes.find_quote("middle end", "start middle end") == 6
    assert thesis_quotes.quote_words("one two  three") == 3
    with pytest.raises(ValueError, match="empty"):
        thesis_quotes.find_quote("  ", "text")


def test_loader_error_names_arguments():
    with pytest.raises(KeyError) as err:
        thesis.published_value("Table 1", "corridor", "start=fixed", "sum_of_steps")
    msg = str(err.value)
    for part in ("Table 1", "corridor", "start=fixed", "sum_of_steps", "found 0"):
        assert part in msg


def test_parse_condition_rejects_bad_text():
    assert thesis.parse_condition("") == {}
    assert thesis.parse_condition("state=absolute;size=20") == {"state": "absolute", "size": "20"}
    with pytest.raises(ValueError, match="key=value"):
        thesis.parse_condition("absolute")

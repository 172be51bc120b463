"""Every published value on the old defaults and the new: the frozen CSV, the moved rule, the time ratio
read from its claim, the table in docs/results.md and notebook 07's batch-folder form."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from visrl.analysis import report
from visrl.analysis.verdicts import VERDICTS, AllOf, Ratio

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import published_before  # noqa: E402  (tools/ is not a package)

OLD = report.read_csv_rows(report.PUBLISHED_BEFORE_CSV)


def key(r):
    return tuple(r[k] for k in report.PUBLISHED_KEYS)


def test_the_frozen_csv_parses_with_one_row_per_published_value():
    assert OLD and list(OLD[0]) == published_before.COLUMNS
    assert len({key(r) for r in OLD}) == len(OLD)
    for r in OLD:
        assert r["verdict"] in VERDICTS and r["source"] == "docs/results.md at cc1a748"
        assert all(math.isfinite(float(r[k])) for k in ("thesis", "visrl_mean", "ci_low", "ci_high", "ratio"))
        assert float(r["ci_low"]) <= float(r["visrl_mean"]) <= float(r["ci_high"]) and int(r["n_runs"]) > 0
    # every published-value table of issue 20: Table 1, Table 4.1, §4.2.3, the option factors, the time ratio
    ids = {r["table_id"] for r in OLD}
    for wanted in ("Table 1: sum_of_steps", "Table 1: steps_to_goal", "Table 4.1: mean_steps_last_100"):
        assert wanted in ids
    assert {"§4.2.3: steps_to_final", "§4.2.3: ratios", "option factors", report.TIME_RATIO["table_id"]} <= ids


def test_the_csv_is_what_the_tool_reads_from_the_old_page():
    """Re-reading docs/results.md at cc1a748 (with the CSV's own keys) gives the CSV's numbers again."""
    try:
        page = subprocess.run(["git", "show", "cc1a748:docs/results.md"], cwd=ROOT, capture_output=True,
                              text=True, check=True).stdout  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("commit cc1a748 is not in this clone's history")
    rows = published_before.old_rows(page, [key(r) for r in OLD], "docs/results.md at cc1a748")
    table_rows = [r for r in OLD if r["table_id"] != report.TIME_RATIO["table_id"]]
    assert [key(r) for r in rows] == [key(r) for r in table_rows]
    for got, frozen in zip(rows, table_rows):
        assert got["verdict"] == frozen["verdict"]
        for k in ("thesis", "visrl_mean", "ci_low", "ci_high", "ratio"):
            assert got[k] == pytest.approx(float(frozen[k]), rel=1e-6)


def test_page_numbers_read_back():
    assert report.page_number("15.8k") == 15800 and report.page_number("3.79M") == 3.79e6
    assert math.isnan(report.page_number("–")) and report.page_number("-121") == -121


def test_a_shortened_label_must_name_one_row():
    keys = [("T", "one_goal", "state=absolute;size=20", "steps_ratio_a"), ("T", "one_goal", "size=20", "steps_b")]
    page = {"task": "one_goal", "condition": "absolute, 20", "measure": "steps_rat…"}
    assert published_before.resolve("T", page, keys) == keys[0]
    with pytest.raises(SystemExit, match="0 rows"):
        published_before.resolve("T", page | {"condition": "vision, 20"}, keys)


def row(mean, lo, hi, thesis=100.0, verdict="not shown"):
    return {"thesis": thesis, "visrl_mean": mean, "ci_low": lo, "ci_high": hi, "verdict": verdict}


def test_moved_rule():
    assert report.moved(row(50, 45, 55), row(80, 75, 85)) == "towards"
    assert report.moved(row(80, 75, 85), row(50, 45, 55)) == "away"
    assert report.moved(row(50, 40, 60), row(58, 55, 70)) == "within"  # the intervals overlap
    # on the log scale 50 -> 190 is towards 100 (ln 2 > ln 1.9), though 90 steps further in a difference
    assert report.moved(row(50, 45, 55), row(190, 180, 200)) == "towards"
    # a value not positive: |d| / thesis for both, so the right sign 4.4 times too large is further away
    assert report.moved(row(-121, -131, -112), row(60, 50, 70)) == "towards"
    assert report.moved(row(-121, -131, -112), row(440, 431, 449)) == "away"
    assert report.moved(None, row(1, 0, 2)) == "new" and report.moved(row(1, 0, 2), None) == "not run"
    assert report.moved(row(50, float("nan"), float("nan")), row(90, 85, 95)) == "within"
    # the old values are the page's rounding: 1599.97 shows as 1600, so it has not moved away
    assert report.moved(row(1600, 1600, 1600), row(1599.97, 1599.9, 1599.99)) == "within"
    assert report.page_number(report.fmt_number(15_840.0)) == 15_800.0 and math.isnan(report.page_number("–"))


def time_claim(primitive, extended):
    rng = np.random.default_rng(0)
    test = AllOf({a: Ratio(rng.normal(m, 0.3, 50), 10.0, (1.6, 2.5), labels=(f"agent ({a})", "autopilot"))
                  for a, m in (("primitive", primitive), ("extended", extended))})  # fmt: skip
    return {"claim_id": "autopilot_twice_as_fast", "evidence": test.evaluate(0.05).evidence}


def test_the_time_ratio_is_read_from_its_claim_as_verdicts_writes_it():
    rows = report.time_ratio_rows(time_claim(10.0, 21.0))
    assert [r["condition"] for r in rows] == ["actions=primitive", "actions=extended"]
    assert [r["verdict"] for r in rows] == ["not reproduced", "reproduced"]
    assert rows[0]["thesis"] == 2.0 and rows[0]["n_runs"] == 50
    assert rows[0]["ci_low"] < rows[0]["visrl_mean"] < rows[0]["ci_high"]
    assert rows[0]["visrl_mean"] == pytest.approx(1.0, abs=0.02)
    assert report.time_ratio_rows(None) == []


def entries_like_the_old_batch(shift: float) -> list[dict]:
    """The frozen rows as a run's findings, Table 1's steps to goal moved by ``shift``."""
    tables = {}
    for r in OLD:
        if r["table_id"] == report.TIME_RATIO["table_id"]:
            continue
        new = {k: r[k] for k in ("task", "condition", "measure", "verdict")}
        moved = shift if r["table_id"] == "Table 1: steps_to_goal" else 0.0
        new |= {k: float(r[k]) + moved for k in ("visrl_mean", "ci_low", "ci_high")} | {"thesis": float(r["thesis"])}
        tables.setdefault(r["table_id"], []).append(new)
    tables["a new table"] = [{"task": "one_goal", "condition": "x=1", "measure": "m", "thesis": 1.0, "visrl_mean": 1.0,
                              "ci_low": 0.5, "ci_high": 1.5, "verdict": "reproduced"}]  # fmt: skip
    comparisons = [{"table_id": t, "rows": rows} for t, rows in tables.items()]
    return [{"notebook": "01", "findings": {"comparisons": comparisons, "claims": [time_claim(20.0, 10.0)]}}]


def summary_line(text, table_id):
    line = next(ln for ln in text.splitlines() if ln.startswith(f"| {table_id} "))
    return [c.strip() for c in line.strip("|").split("|")][1:]


def test_the_table_shows_every_value_old_and_new_with_a_summary_per_table():
    text = report.published_before_after(OLD, entries_like_the_old_batch(shift=-1000.0))
    assert all(len(line) <= report.MAX_WIDTH for line in text.splitlines())
    assert report.MOVED_RULE in " ".join(text.split())
    n_goal = sum(r["table_id"] == "Table 1: steps_to_goal" for r in OLD)
    # towards, away, within, new, not run, flips
    assert summary_line(text, "Table 1: steps_to_goal") == ["0", str(n_goal), "0", "0", "0", "0"]
    assert summary_line(text, "Table 1: sum_of_steps") == ["0", "0", "8", "0", "0", "0"]
    assert summary_line(text, "a new table") == ["0", "0", "0", "1", "0", "0"]
    # the time ratio: primitive now reaches the band, extended stays at 1
    assert summary_line(text, report.TIME_RATIO["table_id"]) == ["1", "0", "1", "0", "0", "1"]
    assert "| absolute, 20 |    145 | old " in text and "47.3 [43.4, 51.2]" in text


def test_results_doc_holds_the_published_values(tmp_path):
    out = tmp_path / "full"
    out.mkdir()
    f = {"version": 3, "notebook": "02_x", "quick": False, "claims": [], "comparisons": [
        {"table_id": "option factors", "title": "t", "rule": "r", "rows": [
            {"task": "one_goal", "condition": "start=random", "measure": "sum_of_steps_ratio_primitive_vs_extended",
             "thesis": 2.5, "visrl_mean": 2.0, "ci_low": 1.9, "ci_high": 2.1, "n_runs": 50, "verdict": "not shown"}]}]}  # fmt: skip
    (out / "02_x.findings.json").write_text(json.dumps(f))
    doc = tmp_path / "results.md"
    report.write_results_doc(out, doc, figures_dir=tmp_path)
    text = doc.read_text()
    assert f"## {report.PUBLISHED_TITLE}" in text
    assert "2 [1.9, 2.1]" in text and "| option factors " in text


def test_notebook_07_reads_its_batch_folder_or_the_reference_run(tmp_path, monkeypatch):
    folder = tmp_path / "quick"
    folder.mkdir()
    (folder / "02_x.findings.json").write_text(json.dumps({"version": 3, "notebook": "02_x", "quick": True}))
    (folder / "03_y.findings.json").write_text(json.dumps({"version": 2, "notebook": "03_y"}))
    manifest = {"notebooks": {"02_x": {"commit": "f" * 40, "finished": "2026-01-01T10:00:00+00:00"}}}
    (folder / "manifest.json").write_text(json.dumps(manifest))
    (folder / "versions.json").write_text(json.dumps({"written": "2026-01-01T11:00:00+00:00"}))
    text = report.published_from_batch(folder / "07_deviations.findings.json")
    assert f"Findings read from {folder}/" in text
    line = next(ln for ln in text.splitlines() if ln.startswith("| 02_x"))
    assert "quick mode, other code, earlier batch" in line
    assert "| unreadable" in next(ln for ln in text.splitlines() if ln.startswith("| 03_y"))
    # alone in its folder (an interactive run), the notebook reads the reference run's findings
    monkeypatch.setattr(report, "PROJECT_ROOT", tmp_path)
    (tmp_path / "build" / "notebooks" / "full").mkdir(parents=True)
    text = report.published_from_batch(tmp_path / "alone" / "07_deviations.findings.json")
    assert "Findings read from build/notebooks/full/" in text and "not run" in text

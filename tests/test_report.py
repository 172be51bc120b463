"""docs/results.md from synthetic findings JSONs (version 3): tables, verdicts by kind, figures, glance, README."""

import json

import pytest

from visrl.analysis import report
from visrl.analysis.claims import KINDS


def findings(notebook, verdicts, comparisons=True):
    claims = [
        {
            "claim_id": f"{notebook}.{i}",
            "claim": f"Claim {i} of notebook {notebook}, stated at some length as the thesis "
            "states it, with its condition and the direction of the effect",
            "verdict": v,
            "evidence": f"mean 15,642 [10,563, 20,722] vs 8,018 [4,793, 11,242] over 50 runs (claim {i})",
            "test": "permutation test on run means",
            "p_value": 0.000999,
            "p_holm": "< 1/1001" if i == 0 else 0.0123456,
            "margin": 0.2 if v == "reproduced" else None,
            "runs_needed": 123 if v == "not shown" else None,
            "robust": i == 0,
            "kind": "thesis",
        }
        for i, v in enumerate(verdicts)
    ]
    # a project check that holds and a hypothesis that does not: counted apart from the thesis' claims
    claims += [
        {
            "claim_id": f"{notebook}.check",
            "claim": "A check",
            "verdict": "reproduced",
            "evidence": "e",
            "kind": "check",
        },
        {"claim_id": f"{notebook}.hyp", "claim": "A hypothesis", "verdict": "not reproduced", "kind": "hypothesis"},
    ]
    rows = [
        {
            "task": "two_goal",
            "condition": f"{start}_start, {actions} actions",
            "measure": "final steps to goal",
            "thesis": 163_000.0,
            "visrl_mean": 5_512_345.678,
            "ci_low": 4_100_000.1,
            "ci_high": 6_900_000.9,
            "n_runs": 50,
            "ratio": 33.8123,
            "verdict": "not reproduced",
        }
        for start in ("fixed", "random")
        for actions in ("primitive", "extended")
    ]
    counts = {k: {v: 0 for v in report.VERDICTS} for k in KINDS}
    for c in claims:
        counts[c["kind"]][c["verdict"]] += 1
    return {
        "version": 3,
        "notebook": notebook,
        "counts": counts,
        "quick": False,
        "seed": 0,
        "params": {"n_runs": 50},
        "claims": claims,
        "comparisons": [
            {
                "table_id": "Table 1",
                "title": "Training cost per condition",
                "rule": "within 20% of the thesis",
                "rows": rows,
            }
        ]
        if comparisons
        else [],
        "figures": [f"{notebook}_learning.png", f"{notebook}_final.png"],
        "result_hashes": {"final": "0" * 64},
        "conclusions": {"study 1": "The evidence shows something. It differs."},
    }


def write(tmp_path):
    out = tmp_path / "full"
    out.mkdir()
    (out / "02_one_and_two_goal.findings.json").write_text(
        json.dumps(findings("02", ["reproduced", "not reproduced", "not shown", "not tested", "reproduced"]))
    )
    (out / "03_options.findings.json").write_text(json.dumps(findings("03", ["not shown"], comparisons=False)))
    summary = [
        {"notebook": "02_one_and_two_goal", "result": "ok", "seconds": 512.3, "error": ""},
        {"notebook": "03_options", "result": "ok", "seconds": 65.0, "error": ""},
        {"notebook": "04_corridor", "result": "FAILED", "seconds": 3.0, "error": "AssertionError: x"},
    ]
    manifest = {
        "notebooks": {
            "02_one_and_two_goal": {
                "commit": "a" * 40,
                "dirty": True,
                "seed": 0,
                "finished": "2026-12-15T10:00:00+00:00",
                "python": "3.11.7",
                "versions": {"numpy": "2.4.6", "pandas": "3.1.2"},
            },
            "03_options": {
                "commit": "b" * 40,
                "dirty": False,
                "seed": 0,
                "python": "3.11.7",
                "versions": {"numpy": "2.5.0", "pandas": "3.1.2"},
            },
        }
    }
    env = {"python": "3.11.7", "platform": "Linux", "packages": {"numpy": "2.4.6", "pandas": "3.1.2"}}
    doc = tmp_path / "docs" / "results.md"
    figures = tmp_path / "figures"  # what the reference run made: 02_final.png was not, so it is not linked
    figures.mkdir()
    (figures / "02_learning.png").write_bytes(b"png")
    glance = report.write_results_doc(out, doc, summary, manifest, env, figures)
    return doc.read_text(), glance


def test_results_doc_holds_every_part(tmp_path):
    text, glance = write(tmp_path)
    assert text.startswith("# Results\n") and "## Results at a glance" in text
    # glance: counts per verdict, run time, a failed notebook without findings
    line02 = next(row for row in glance.splitlines() if row.startswith("| 02_one"))
    assert [c.strip() for c in line02.strip("|").split("|")] == [
        "02_one_and_two_goal",
        *("2", "1", "1", "1"),  # thesis claims only
        *("1/1", "0/1"),  # checks, hypotheses that hold / all
        "8.5 min",
    ]
    assert "| 04_corridor" in glance and "3 s, FAILED" in glance
    # side-by-side: rounded numbers, shared columns in the caption, the rule
    flat = " ".join(text.split())
    assert (
        "**Table 1** Training cost per condition. task: two_goal; measure: final steps to goal. rule: within 20%"
        in flat
    )
    assert "163k" in text and "5.51M" in text and "[4.1M, 6.9M]" in text and "33.8" in text and "5512345" not in text
    # every claim with its verdict, evidence, Holm p as given
    for v in report.VERDICTS:
        assert f"*{v}*" in text
    assert "< 1/1001" in text and "0.012" in text and "mean 15,642 [10,563, 20,722]" in flat
    # figures and reproducibility
    assert "[02_learning.png](../figures/02_learning.png)" in text and "02_final.png" not in text
    assert "commit `aaaaaaaaaaaa` with uncommitted changes; seed 0" in flat
    assert "as under *Environment* above" in flat  # 02 ran with the shared versions
    assert "numpy 2.5.0" in text  # 03 did not
    assert "**study 1.** The evidence shows something." in text
    assert "AssertionError: x" in text and "_No full-mode findings" in text
    # items grouped by kind; the counts before issue 19 (data/ledger/before.csv, commit 636bffd) beside this run's
    assert text.index("**Thesis claims**") < text.index("**Project checks**") < text.index("**Hypotheses")
    assert "## The ledger before and after issue 19" in text and "636bffd" in text
    section = text.split("## The ledger before and after issue 19")[1]
    before_02 = next(row for row in section.splitlines() if row.startswith("| 02_one"))
    assert [c.strip() for c in before_02.strip("|").split("|")][1:] == ["5/2", "3/1", "6/1", "1/1"]


def test_counts_by_kind():
    f = findings("02", ["reproduced", "not shown"])
    assert report.verdict_counts(f)["reproduced"] == 1  # the check is not a thesis claim
    assert report.verdict_counts(f, "check")["reproduced"] == 1
    assert report.verdict_counts(f, "hypothesis")["not reproduced"] == 1
    assert report.verdict_counts(None) == dict.fromkeys(report.VERDICTS, 0)
    with pytest.raises(ValueError, match="kind must be one of"):
        report.verdict_counts(f, "claims")


def test_tables_fit_in_100_characters(tmp_path):
    text, glance = write(tmp_path)
    for line in text.splitlines() + glance.splitlines():
        assert len(line) <= report.MAX_WIDTH, line


def test_number_formats():
    f = report.fmt_number
    assert [f(5.5e6), f(163_000), f(15_642), f(842.4), f(12.345), f(0.45678), f(None), f(float("nan")), f(0)] == [
        "5.5M",
        "163k",
        "15.6k",
        "842",
        "12.3",
        "0.457",
        "–",
        "–",
        "0",
    ]
    assert (
        report.fmt_p(0.04321) == "0.043"
        and report.fmt_p(None) == report.fmt_p(float("nan")) == "–"
        and report.fmt_p("< 1/1001") == "< 1/1001"
        and report.fmt_p(1e-6) == "1.0e-06"
    )
    assert (
        report.fmt_seconds(42) == "42 s"
        and report.fmt_seconds(600) == "10.0 min"
        and report.fmt_seconds(7300) == "2.0 h"
    )


def test_findings_of_another_version_are_refused(tmp_path):
    p = tmp_path / "f.json"
    p.write_text(json.dumps({"version": 2, "notebook": "01", "claims": []}))
    with pytest.raises(ValueError, match="findings version must be 3; got 2"):
        report.read_findings(p)


def test_readme_markers(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(f"top\n{report.START}\nstale table\n{report.END}\nbottom\n")
    assert report.update_readme(readme, "| new |")
    text = readme.read_text()
    assert (
        text.startswith("top\n")
        and text.endswith(f"{report.END}\nbottom\n")
        and "| new |" in text
        and "stale" not in text
    )
    assert report.update_readme(readme, "| newer |") and "| new |\n" not in readme.read_text()
    readme.write_text("no markers\n")
    assert not report.update_readme(readme, "| new |") and readme.read_text() == "no markers\n"


def test_conclusions_come_from_the_executed_notebook(tmp_path):
    import json as _json

    from visrl.analysis import report

    nb = {
        "cells": [
            {"cell_type": "markdown", "source": ["# 04 The corridor\n"]},
            {"cell_type": "markdown", "source": ["## Training\n", "prose"]},
            {"cell_type": "markdown", "source": ["**Conclusion.** The agent\n", "learns it."]},
            {"cell_type": "code", "source": ["x = 1"]},
            {"cell_type": "markdown", "source": ["### Paths\n"]},
            {"cell_type": "markdown", "source": ["**Conclusion.** Paths shorten."]},
        ]
    }
    path = tmp_path / "04_corridor.ipynb"
    path.write_text(_json.dumps(nb))
    assert report.notebook_conclusions(path) == {"Training": "The agent learns it.", "Paths": "Paths shorten."}


def test_a_band_margin_is_written_as_an_interval():
    from visrl.analysis import report

    assert report.fmt_number([1.6, 2.5]) == "[1.6, 2.5]"
    assert report.fmt_number((1200.0, 25000.0)) == "[1200, 25k]"


def test_conditions_are_shown_by_their_values():
    from visrl.analysis import report

    assert report.short_condition("start=fixed;actions=primitive") == "fixed, primitive"
    assert report.short_condition("state=absolute;size=20") == "absolute, 20"
    assert report.short_condition("") == ""


def test_pinned_evidence_is_written_from_full_runs_only_and_merged(tmp_path):
    out = tmp_path / "full"
    out.mkdir()
    f = findings("02", ["reproduced"])
    f["quick"], f["inputs"] = False, {"02.0": {"x": [1.0, 2.0]}}
    (out / "02.findings.json").write_text(json.dumps(f))
    path = tmp_path / "pinned.json"
    path.write_text(json.dumps({"old": {"notebook": "04", "verdict": "reproduced"}}))
    manifest = {"notebooks": {"02": {"commit": "a" * 40, "dirty": False}}}
    pinned = report.write_pinned(out, path, manifest)
    assert set(pinned) == {"old", "02.0"}  # another notebook's entry is kept
    assert pinned["02.0"]["inputs"] == {"x": [1.0, 2.0]} and pinned["02.0"]["verdict"] == "reproduced"
    assert pinned["02.0"]["source"] == {"seed": 0, "commit": "a" * 40, "dirty": False}
    f["quick"] = True
    (out / "02.findings.json").write_text(json.dumps(f))
    with pytest.raises(ValueError, match="not a full-mode run"):
        report.write_pinned(out, path, manifest)


def test_verdicts_before_after_lists_every_flip_with_both_evidences_and_its_reason():
    from visrl.analysis.report import run_claims, verdicts_before_after

    before = [
        {
            "notebook": "02_x",
            "claim_id": "a",
            "kind": "thesis",
            "verdict": "reproduced",
            "evidence": "old a",
            "source": "s",
        },
        {
            "notebook": "02_x",
            "claim_id": "b",
            "kind": "check",
            "verdict": "not shown",
            "evidence": "old b",
            "source": "s",
        },
        {
            "notebook": "03_y",
            "claim_id": "c",
            "kind": "thesis",
            "verdict": "reproduced",
            "evidence": "old c",
            "source": "s",
        },
    ]
    claims = [
        {"claim_id": "a", "verdict": "reproduced", "evidence": "new a"},
        {"claim_id": "b", "verdict": "reproduced", "evidence": "new b"},
        {"claim_id": "d", "verdict": "not tested", "evidence": "new d"},
    ]
    after = run_claims([{"notebook": "02_x", "findings": {"claims": claims}}])
    text = verdicts_before_after(before, after, {"b": "at its threshold"}, "The change")
    assert "The change. 1 of 3 verdicts are unchanged, 2 flipped" in " ".join(text.split())
    flat = " ".join(text.split())
    assert "**b**: before *not shown*: old b; after *reproduced*: new b. Reason: at its threshold" in flat
    assert "**c**: before *reproduced*: old c; after *not run*" in flat and "no reason written yet" in flat
    assert "Judged after but not before: d (not tested)" in flat

"""Notebook 05's chapter module: declared rules, the detection analysis helpers, the learning tables."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from visrl.chapters import ch05_rgb_yuv as ch


def _summary():
    rows = []
    for comp in ("sensor", "jpeg"):
        for st in (0.0, 0.5):
            for rule, f1 in (
                ("rgb", 1.0 if comp == "sensor" else 0.90),
                ("yuv", 1.0 if st == 0 else (0.45 if comp == "sensor" else 0.95)),
            ):
                f1 = 1.0 if st == 0 else f1
                rows.append(
                    {
                        "component": comp,
                        "strength": st,
                        "rule": rule,
                        "group": "all",
                        "precision": 1.0 if st == 0 else f1,
                        "recall": 1.0,
                        "f1": f1,
                        "f1_lo": f1 - 0.01,
                        "f1_hi": f1 + 0.01,
                    }
                )
    return pd.DataFrame(rows)


def test_declared_rules_name_every_claim_and_the_margin():
    t = ch.declared_rules(0.02)
    assert {"yuv_because_rgb_noisy", "yuv_better_somewhere", "rules_exact_noise_free"} <= set(t.rule)
    assert t["what decides it"].str.contains("0.02").any()


def test_better_rule_table_uses_the_declared_rule():
    b = ch.better_rule_table(_summary(), ["sensor", "jpeg"], (0.0, 0.5), 0.01)
    assert dict(zip(b.component, b.better)) == {"sensor": "rgb", "jpeg": "yuv"}
    assert ch.better_rule_table(_summary(), ["jpeg"], (0.0, 0.5), 0.2).better.tolist() == ["neither"]
    verdict, text = ch.yuv_somewhere_evidence(b)
    assert verdict == "reproduced" and "jpeg@0.5" in text


def test_learning_conditions_add_the_most_favourable_point_once():
    b = ch.better_rule_table(_summary(), ["sensor", "jpeg"], (0.0, 0.5), 0.01)
    conds = ch.learning_conditions(b, ("sensor", "all"), 0.5, True)
    assert conds == [("sensor", "sensor", 0.5), ("all", "all", 0.5), ("most_favourable", "jpeg", 0.5)]
    assert ch.learning_conditions(b, ("jpeg",), 0.5, True) == [("jpeg", "jpeg", 0.5)]
    assert len(ch.learning_conditions(b, ("sensor",), 0.5, False)) == 1


def test_noise_free_exact():
    ok, text = ch.noise_free_exact(_summary())
    assert ok and "strength 0" in text


def test_per_draw_f1_pairs_the_rules_by_draw():
    rows = []
    for frame in range(3):
        for pose in range(2):
            rows.append(
                {
                    "group": "near",
                    "pose": pose,
                    "component": "sensor",
                    "strength": 0.5,
                    "frame": frame,
                    "rule": "rgb",
                    "red_tp": 10,
                    "red_fp": 0,
                    "red_fn": 0,
                }
            )
            rows.append(
                {
                    "group": "near",
                    "pose": pose,
                    "component": "sensor",
                    "strength": 0.5,
                    "frame": frame,
                    "rule": "yuv",
                    "red_tp": 10,
                    "red_fp": 10 * (frame + 1),
                    "red_fn": 0,
                }
            )
    d = ch.per_draw_f1(pd.DataFrame(rows), "sensor", 0.5)
    assert list(d.columns) == ["rgb", "yuv"] and len(d) == 3
    assert np.allclose(d["rgb"], 1.0) and (np.diff(d["yuv"].to_numpy()) < 0).all()
    with pytest.raises(ValueError, match="component"):
        ch.per_draw_f1(pd.DataFrame(rows), "jpeg", 0.5)


def test_final_per_run_and_paired():
    rows = []
    for rule in ("rgb", "yuv"):
        for run in range(3):
            for ep in range(10):
                ok = rule == "rgb" or ep < 5
                rows.append(
                    {
                        "key": "sensor",
                        "noise": "sensor at 0.5",
                        "rule": rule,
                        "run": run,
                        "episode": ep,
                        "steps": 14,
                        "success": True,
                        "true_success": ok,
                        "false_visit": not ok,
                    }
                )
    fin = ch.final_per_run(pd.DataFrame(rows))
    yuv, rgb = ch.paired(fin[fin.key == "sensor"], "yuv", "rgb", "true_success", by="rule")
    assert np.allclose(rgb, 1.0) and np.allclose(yuv, 0.0)  # the final block is the last fifth (episodes 8, 9)
    t = ch.final_table(fin)
    assert list(t.columns) == ["steps", "truly at marker", "false visits", "runs"]
    assert "[" in t.iloc[0]["steps"] and t["truly at marker"].str.contains("-").sum() == 0

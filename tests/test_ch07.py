"""visrl.chapters.ch07_deviations: the ablation functions at tiny sizes, the verdict rules, the new gridworld knobs."""

import dataclasses

import numpy as np
import pandas as pd
import pytest

from visrl.chapters import ch07_deviations as ch
from visrl.chapters import ch07_readings as rdg
from visrl.flight.params import EmulatorParams
from visrl.gridworld.engine import Condition, run_conditions
from visrl.gridworld.world import GridWorld, GridWorldParams
from visrl.vision.noise import apply_yuv_noise


def defaults(cls) -> dict:
    """The parameters cell as it stands: every field at its default."""
    return {
        f.name: f.default if f.default is not dataclasses.MISSING else f.default_factory()
        for f in dataclasses.fields(cls)
    }


def test_verdict_rules():
    assert ch.level_verdict(10, 30, 12, 8, 16) == ch.EXPLAINED
    assert ch.level_verdict(10, 30, 18, 17, 19) == ch.PARTLY  # distance 8 < half of 20
    assert ch.level_verdict(10, 30, 25, 24, 26) == ch.UNEXPLAINED
    assert ch.level_verdict(10, 30, 25, -5, 55) == ch.NOT_SHOWN  # a wide interval alone explains nothing
    assert ch.sign_verdict(+1, 2.0, 0.5, 3.5) == ch.EXPLAINED
    assert ch.sign_verdict(+1, 2.0, -0.5, 3.5) == ch.PARTLY
    assert ch.sign_verdict(+1, -2.0, -3.0, -1.0) == ch.UNEXPLAINED
    assert ch.gap_verdict([ch.UNEXPLAINED, ch.PARTLY]) == ch.PARTLY


def test_parameters_resolve_in_both_modes():
    p = ch.Chapter07.resolve(defaults(ch.Chapter07) | {"quick": True})
    assert p.grid_sizes == [20] and p.room_cells == [1]
    assert ch.Chapter07.resolve(defaults(ch.Chapter07) | {"quick": False}).grid_runs == 20


def test_gridworld_knobs_default_unchanged_and_effective():
    base = run_conditions([Condition("a", GridWorldParams(), n_episodes=5)], 2, 0).frame
    same = run_conditions(
        [Condition("a", GridWorldParams(start_cell=None, hit_flag=False), n_episodes=5)], 2, 0, ties="lowest"
    ).frame
    pd.testing.assert_frame_equal(base, same)
    tied = run_conditions([Condition("a", GridWorldParams(), n_episodes=5)], 2, 0, ties="random").frame
    assert not base["steps"].equals(tied["steps"])
    w = GridWorld(hit_flag=True)
    assert w.n_configs == 2 * GridWorld().n_configs
    cfg = w.config_id(1, 5, 0, 0)  # top row facing North: forward hits the wall
    nxt = int(w.next_config[cfg, 0])
    assert nxt % 2 == 1 and w.state_of_config[nxt] != w.state_of_config[cfg]
    assert w.decode(nxt)[:3] == (1, 5, 0)
    assert GridWorld(start_cell=(9, 9)).start_configs[0] == GridWorld().config_id(9, 9, 0, 0)
    with pytest.raises(ValueError, match="start_cell"):
        GridWorld(start_cell=(10, 1))
    with pytest.raises(ValueError, match="ties"):
        run_conditions([Condition("a", GridWorldParams(), n_episodes=1)], 1, 0, ties="first")
    assert GridWorld(layout=ch.ABLATION_LAYOUTS["fan"]).layout.name == "fan"


def test_world_size_and_alpha_ablations_tiny():
    ws = ch.world_size_ablation([9], 2, 4, n_last=2)
    assert set(ws.columns) >= {"gap", "hypothesis", "run", "value", "size"}
    assert ws.groupby("hypothesis").size().eq(2).all() and len(ws.hypothesis.unique()) == len(ch.grid_hypotheses(9))
    aa = ch.alpha_action_ablation(2, 2, 4, hypotheses=(ch.DEFAULT,))
    eff = ch.alpha_action_effects(aa)
    assert len(eff) == 2 and eff[["mean", "lo", "hi"]].notna().all().all()


def test_settle_crossing():
    s = pd.DataFrame(
        {"settle_s": [0.0, 1.0, 2.0], "mean": [1.0, 2.0, 3.0], "lo": [0.9, 1.8, 2.7], "hi": [1.1, 2.2, 3.3]}
    )
    c = ch.settle_for_ratio(s)
    assert c["mean"] == pytest.approx(1.0) and c["lo"] > 1.0 > c["hi"]


def test_noise_variants_shape_and_determinism():
    img = np.full((8, 8, 3), 120, dtype=np.uint8)
    img[:, :4] = (200, 10, 10)
    for name, fn in ch.noise_variants(0.5).items():
        a = fn(img, np.random.default_rng(1))
        b = fn(img, np.random.default_rng(1))
        assert a.shape == img.shape and a.dtype == np.uint8 and np.array_equal(a, b), name
    out = apply_yuv_noise(img.astype(np.float32), np.random.default_rng(0), 0.0, 0.0)
    assert np.allclose(out, img, atol=1e-3)


def test_motion_and_transfer_variants():
    assert ch.motion_params(0.0).summary() == EmulatorParams.ideal().summary()
    p = ch.motion_params(2.0)
    assert p.heading.sigma_rad == pytest.approx(2 * EmulatorParams().heading.sigma_rad) and not p.frame_clock.enabled
    v = ch.transfer_variants([0.0, 1.0])
    assert ("none", 0.0) in v and v[("delayed perception", 1.0)].frame_clock == EmulatorParams().frame_clock
    assert v[(ch.ALL_PARTS, 1.0)] == EmulatorParams() and (ch.ALL_PARTS, 0.0) not in v


def test_transfer_ablation_splits_stuck_flights():
    """The offset of a part alone is the stuck flights' step limit plus the finished flights'
    offset (notebook 07's +159 was a few flights at the limit, docs/method.md §13)."""
    tf = ch.transfer_ablation(2, [1.0], [4], n_flights=2)
    assert set(tf.part) == {*ch.scaled_parts(1.0), ch.ALL_PARTS} and tf.stuck.between(0, 1).all()
    free = tf[tf.stuck == 0]
    np.testing.assert_allclose(free.value, free.finished_offset)


def test_transfer_shape():
    s = pd.DataFrame(
        {
            "part": "x",
            "scale": 1.0,
            "checkpoint": [1, 2, 3],
            "mean": [20.0, 5.0, 5.5],
            "lo": [15.0, 3.0, 3.5],
            "hi": [25.0, 7.0, 7.5],
        }
    )
    assert bool(ch.transfer_shape(s).thesis_shape.iloc[0])


def test_room_ablation_tiny_runs_every_hypothesis():
    cell = ("one_goal", "random", "extended")
    r = ch.room_ablation(
        2,
        0,
        episodes_scale=0.01,
        width=40,
        motion_strengths=(1.0,),
        cells=[cell],
        threshold_cells=[cell],
        threshold_max_steps=50,
    )
    hyps = set(ch.room_hypotheses()) | {"motion in the simulation (§10.1 parts)"}
    assert set(r.hypothesis) == hyps and r.groupby("hypothesis").size().eq(2).all()
    assert r[["steps_to_goal", "sum_of_steps"]].notna().all().all()
    d = r.set_index(["hypothesis", "run"])["sum_of_steps"]
    assert not d[ch.DEFAULT].equals(d["random tie-breaking (§6.1 lowest index)"])  # the knob acts


def test_method_md_names_every_reading_row_and_no_placeholder():
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "method.md").read_text()
    assert "see notebook 07 (issue 20)" not in text
    named = {
        i
        for m in re.finditer(r"readings\s+table,\s+rows?\s+([^.]*)\.", text)
        for i in re.findall(r"`([a-z0-9_]+)`", m[1])
    }
    assert named == {r.id for r in rdg.READINGS}
    assert len({r.id for r in rdg.READINGS}) == len(rdg.READINGS)


def test_readings_table_rows_are_declared_consistently():
    ids = [r.id for r in rdg.READINGS]
    for r in rdg.READINGS:
        assert r.section.startswith("§")
        if r.on:  # an analysis row re-reads an earlier, trained row's default runs
            assert r.on in ids[: ids.index(r.id)] and dict(zip(ids, rdg.READINGS))[r.on].alternative is not None
    with pytest.raises(ValueError, match="study"):
        rdg.Reading("x", "§1", "nowhere", {}, {"a": 1})
    with pytest.raises(ValueError, match="note"):
        rdg.Reading("x", "§1", "room", {}, None)
    with pytest.raises(ValueError, match="on"):
        rdg.Reading("x", "§1", "analysis", {}, {"block": 5}, "steps_to_final")


def test_measure_readings_pairs_the_runs():
    """An alternative equal to the default gives a difference of exactly 0 (the same seeds, run for run);
    a real alternative a finite difference; an unmeasured row its note and no number."""
    rows = (
        rdg.Reading("same_grid", "§2.1", "gridworld", {}, {"show_base": False}),
        rdg.Reading("sarsa", "§6.1", "gridworld", {}, {"method": "sarsa"}),
        rdg.Reading("final", "§8.2", "analysis", {"block": 5}, {"block": 10}, "steps_to_final", on="same_grid"),
        rdg.Reading("same_room", "§3.2", "room", {"task": "one_goal"}, {"markers": {"red": {"z": 1.0}}}, "truncated"),
        rdg.Reading("limit", "§6.6", "room", {"task": "one_goal"}, {"max_steps": 20}, "truncated"),
        rdg.Reading("open", "§2.2", "gridworld", {}, None, note="not measured: no option"),
    )
    t = rdg.measure_readings(3, 0, grid_episodes=30, episodes_scale=0.05, width=80, readings=rows).set_index("id")
    for same in ("same_grid", "same_room"):
        assert t.loc[same, "steps_diff"] == 0 and t.loc[same, "steps_lo"] == 0 and t.loc[same, "n_runs"] == 3
    assert t.loc["same_room", "metric_diff"] == 0
    assert np.isfinite(t.loc["sarsa", "steps_diff"]) and np.isnan(t.loc["final", "steps_diff"])
    assert (
        np.isfinite(t.loc["final", "metric_diff"]) and t.loc["final", "metric"] == rdg.READING_METRICS["steps_to_final"]
    )
    assert t.loc["limit", "metric_diff"] >= 0  # a lower limit truncates at least as many episodes
    assert np.isnan(t.loc["open", "steps_diff"]) and t.loc["open", "note"].startswith("not measured")


def test_readings_table_reaches_results_md():
    """Findings.add_table keeps the notebook's cells and docs/results.md's notebook section shows them (the
    shrink columns cut to the page, the others whole)."""
    from visrl.analysis.claims import Findings
    from visrl.analysis.report import MAX_WIDTH, notebook_section

    f = Findings("07_deviations", seed=0, quick=True)
    shown = pd.DataFrame({"reading": ["base_grid"], "alternative": ["show_base=True" * 20], "Δ": ["+1.5 [0.2, 2.8]"]})
    f.add_table("readings", "Readings without a hypothesis", shown, shrink=("alternative",))
    f.add_table("readings", "Readings without a hypothesis", shown, shrink=("alternative",))  # a re-run replaces
    text = notebook_section({"notebook": "07_deviations", "findings": f.to_dict()}, {})
    assert text.count("**readings** Readings without a hypothesis") == 1
    assert "| base_grid |" in text and "+1.5 [0.2, 2.8]" in text
    assert max(len(line) for line in text.splitlines() if line.startswith("|")) <= MAX_WIDTH

"""The palette and the redone figures (synthetic data, Agg backend)."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from visrl.plots import common, corridor, detection, flight, learning, options, policy


@pytest.fixture(autouse=True)
def _close():
    yield
    plt.close("all")


def test_palette_roles_are_okabe_ito_and_named_once():
    palette = set(common.OKABE_ITO.values())
    for role, keys in common.ROLES.items():
        for key, c in keys.items():
            assert c in palette or c == "#DDDDDD", (role, key)
    assert common.colour("rule", "rgb") != common.colour("rule", "yuv")
    assert (
        common.colour("actions", "primitive")
        == common.colour("actions", "baseline")
        != common.colour("actions", "extended")
    )
    assert common.colour("start", "fixed") != common.colour("start", "random")
    assert len({common.colour("who", w) for w in ("agent", "rule-based", "autopilot")}) == 3
    assert common.colour("source", "simulation") != common.colour("source", "emulated flight")
    assert common.condition_style("random", "extended") == {"color": common.colour("actions", "extended"), "ls": "--"}
    assert common.rgb("#D55E00") == (213, 94, 0)
    with pytest.raises(ValueError, match="role must be one of"):
        common.colour("mood", "x")
    with pytest.raises(ValueError, match="key must be one of"):
        common.colour("rule", "hsv")
    assert detection.RULE_STYLE["yuv"]["color"] == common.colour("rule", "yuv")


def learning_frame(n_runs=3, n_ep=20):
    r = np.random.default_rng(0)
    rows = []
    for task in ("one_goal",):
        for s in ("fixed", "random"):
            for a in ("primitive", "extended"):
                for run in range(n_runs):
                    for ep in range(n_ep):
                        rows.append(
                            {
                                "task": task,
                                "start": s,
                                "actions": a,
                                "run": run,
                                "episode": ep,
                                "steps": int(r.integers(5, 100)),
                                "sum_abs_dq": r.random(),
                                "return": -r.random(),
                            }
                        )
    return pd.DataFrame(rows)


def test_learning_figures_and_camera_table():
    df = learning_frame()
    assert learning.plot_learning_curves(df, {"one_goal": 5}) is not None
    cc = pd.concat(
        [df[(df.start == "fixed") & (df.actions == "extended")].assign(camera=c) for c in ("raycast", "pybullet")]
    )
    table, sentence = learning.camera_crosscheck_table(cc)
    assert table.camera.tolist() == ["raycast", "pybullet"] and table.runs.tolist() == [3, 3]
    assert sentence.startswith("3 of 3 runs are step-for-step identical")
    assert max(len(line) for line in table.to_string().splitlines()) <= 100
    changed = cc.copy()
    changed.loc[(changed.camera == "pybullet") & (changed.run == 0) & (changed.episode == 3), "steps"] += 1
    assert learning.camera_crosscheck_table(changed)[1].startswith("2 of 3")
    st = learning.block_stats(df, 5, "steps", ["start", "actions"])
    assert st.episode.max() == 20 and {"mean", "se"} <= set(st.columns)


def test_corridor_final_strip_on_a_log_axis():
    final = pd.DataFrame(
        {
            "run": range(50),
            "steps": np.r_[np.full(49, 20.0) + np.arange(49) * 0.1, 5000.0],
            "success": np.r_[np.ones(49), 0.4],
        }
    )
    fig = corridor.corridor_final(final, rule_steps=18)
    ax = fig.axes[0]
    assert ax.get_yscale() == "log"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("step-limit episodes (1)" in t for t in labels) and any("rule-based" in t for t in labels)
    with pytest.raises(ValueError, match="final must have a column"):
        corridor.corridor_final(final.drop(columns="steps"))


def test_rule_learning_curves_show_false_visits_apart():
    r = np.random.default_rng(1)
    rows = []
    for rule in ("rgb", "yuv"):
        for run in range(3):
            for ep in range(20):
                truly = r.random() < 0.5
                rows.append(
                    {
                        "noise": "full",
                        "rule": rule,
                        "run": run,
                        "episode": ep,
                        "steps": int(r.integers(5, 50)),
                        "true_success": truly,
                        "success": truly or (rule == "yuv" and r.random() < 0.5),
                    }
                )
    fig = detection.rule_learning_curves(pd.DataFrame(rows), block=5)
    assert len(fig.axes) == 3 and "false visit" in fig.axes[2].get_ylabel()
    yuv_false = next(ln for ln in fig.axes[2].get_lines() if "YUV" in ln.get_label()).get_ydata()
    rgb_false = next(ln for ln in fig.axes[2].get_lines() if "RGB" in ln.get_label()).get_ydata()
    assert np.all(rgb_false == 0) and np.mean(yuv_false) > 0.1


def test_outlier_share_plot():
    per_run = pd.DataFrame(
        {
            "task": "one_goal",
            "actions": np.repeat(["primitive", "extended"], 5),
            "run": np.tile(range(5), 2),
            "n_episodes": 60,
            "outlier_share": np.r_[[0.1, 0.2, 0.15, 0.1, 0.3], [0.0, 0.05, 0.0, 0.0, 0.1]],
        }
    )
    summary = common.summarize_runs(per_run, "outlier_share", ["task", "actions"])
    fig = options.outlier_share_plot(per_run, summary)
    assert len(fig.axes) == 1


def test_flight_figures_use_the_source_colours():
    r = np.random.default_rng(2)
    frames = {
        name: pd.DataFrame(
            {"run": np.repeat(range(3), 20), "episode": np.tile(range(20), 3), "steps": r.integers(5, 50, 60)}
        )
        for name in ("simulation", "emulated flight")
    }
    fig = flight.learning_curves(frames, block=5)
    cols = [ln.get_color() for ln in fig.axes[0].get_lines()]
    assert common.colour("source", "simulation") in cols and common.colour("source", "emulated flight") in cols
    assert flight.final_boxes(frames, block=5) is not None


def test_policy_map_has_a_key_and_leaves_goals_free():
    from visrl.gridworld.world import GridWorld

    world = GridWorld()
    n_states = int(world.state_of_config.max()) + 1
    greedy = np.tile(np.arange(6), n_states // 6 + 1)[:n_states]  # every action somewhere
    seen = np.ones(n_states, dtype=bool)
    seen[::7] = False
    fig = policy.policy_snapshots(
        world, greedy[None].repeat(2, 0), seen[None].repeat(2, 0), [10, 100], [0, 1], "vision"
    )
    ax = fig.axes[0]
    goals = {(c, r) for r, c in world.params.goals}
    glyphs = [t for t in ax.texts if t.get_text() in policy.TURN_GLYPHS.values()]
    assert glyphs and not any(t.get_position() in goals for t in glyphs)
    assert {t.get_text() for t in ax.texts} >= {"G1", "G2"}
    for q in [c for c in ax.collections if hasattr(c, "U")]:
        tails = q.get_offsets()
        assert not any((np.abs(tails - np.array(g)) < 0.45).all(axis=1).any() for g in goals)  # no arrow in a goal cell
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert (
        any("turn" in t for t in labels)
        and any("never seen" in t for t in labels)
        and any("goal 1" in t for t in labels)
    )

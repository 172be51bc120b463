"""The palette and the redone figures (synthetic data, Agg backend)."""

import json

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from visrl.analysis.blocks import summarize_runs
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
    assert detection.OUTCOME_RGB["true positive"].tolist() == [0, 158, 115]  # Okabe-Ito green #009E73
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
    with pytest.raises(ValueError, match="column 'camera' holding two cameras"):
        learning.camera_crosscheck_table(df)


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
                false = not truly and rule == "yuv" and r.random() < 0.5
                rows.append(
                    {
                        "noise": "full",
                        "rule": rule,
                        "run": run,
                        "episode": ep,
                        "steps": int(r.integers(5, 50)),
                        "true_success": truly,
                        "false_visit": false,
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
    summary = summarize_runs(per_run, "outlier_share", ["task", "actions"])
    fig = options.outlier_share_plot(per_run, summary)
    assert len(fig.axes) == 1


def _learning_frames(seed: int, low: int, high: int) -> dict[str, pd.DataFrame]:
    """Steps per episode of 3 runs x 20 episodes for the simulation and the emulated flight."""
    r = np.random.default_rng(seed)
    return {
        name: pd.DataFrame(
            {"run": np.repeat(range(3), 20), "episode": np.tile(range(20), 3), "steps": r.integers(low, high, 60)}
        )
        for name in ("simulation", "emulated flight")
    }


def test_flight_figures_use_the_source_colours():
    frames = _learning_frames(2, 5, 50)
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


# ----------------------------------------------------------------------------- what a reader needs
def labelled(fig):
    """The figure passes save_figure's check (title, a label on every axis showing tick labels)."""
    from visrl.core.notebook import missing_labels

    assert missing_labels(fig) == []
    return fig


def test_save_figure_refuses_a_figure_without_labels_and_writes_them_into_the_png(tmp_path):
    from PIL import Image

    from visrl.core.notebook import AXES_KEY, save_figure

    fig, ax = plt.subplots()
    ax.plot([1, 2], [3, 4])
    with pytest.raises(ValueError, match=r"'bare' lacks .*title.*x label.*y label"):
        save_figure(fig, "bare", tmp_path)
    with pytest.raises(ValueError, match="y label"):  # refused before anything is written
        ax.set_xlabel("episode")
        ax.set_title("condition")
        save_figure(fig, "half", tmp_path)
    assert not list(tmp_path.iterdir())
    ax.set_ylabel("steps per episode")
    path = save_figure(fig, "whole", tmp_path)
    text = Image.open(path).text
    assert text["Title"] == "condition"
    assert json.loads(text[AXES_KEY]) == [{"title": "condition", "xlabel": "episode", "ylabel": "steps per episode"}]


def test_label_check_follows_shared_axes_colourbars_and_hidden_axes():
    from visrl.core.notebook import missing_labels

    fig, axes = plt.subplots(1, 3, sharey=True)
    for ax in axes:
        ax.plot([0, 1], [0, 1])
        ax.set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")  # the inner panels hide their y tick labels
    fig.suptitle("shared")
    assert missing_labels(fig) == []
    fig, axes = plt.subplots(1, 2)  # not shared: the second panel shows its own y ticks
    for ax in axes:
        ax.plot([0, 1], [0, 1])
        ax.set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")
    axes[1].set_title("free")
    assert missing_labels(fig) == ["axes 1 (free): y label"]
    fig.supylabel("y (m)")
    assert missing_labels(fig) == []
    fig, ax = plt.subplots()
    im = ax.imshow(np.ones((3, 3)))
    ax.axis("off")
    ax.set_title("image")
    cb = fig.colorbar(im)
    assert missing_labels(fig) == ["axes 1 (untitled): y label"]  # the colourbar's scale needs its unit
    cb.set_label("steps")
    assert missing_labels(fig) == []


def sweep_frame():
    r = np.random.default_rng(3)
    rows = []
    for state in ("absolute", "vision"):
        for prm in ("epsilon", "alpha", "gamma"):
            for x in (0.0, 0.5, 1.0):
                for run in range(4):
                    rows.append({"state": state, "param": prm, "x": x, "run": run, "perf": r.uniform(10, 5000)})
    return pd.DataFrame(rows)


def test_heatmap_colourbar_is_in_steps_and_sweeps_show_intervals():
    from matplotlib.colors import LogNorm

    from visrl.plots import gridworld

    sw = sweep_frame()
    fig = labelled(gridworld.plot_sensitivity_curves(sw, "after training, 4 runs"))
    assert fig.get_suptitle() == "after training, 4 runs"
    assert all(len(ax.containers) == 2 for ax in fig.axes)  # an error bar container per state kind
    tight = gridworld.plot_sensitivity_curves(sw.assign(perf=100 + sw.run * 0.1), "t").get_suptitle()
    assert "within 0% of its mean" in tight  # intervals too narrow to see are said to be so
    grid = pd.DataFrame(
        [
            {"state": st, "epsilon": e, "alpha": a, "run": run, "perf": 10.0 + 1000 * e * a + run}
            for st in ("absolute", "vision")
            for e in (0.0, 0.5, 1.0)
            for a in (0.0, 0.5, 1.0)
            for run in range(2)
        ]
    )
    fig = labelled(gridworld.plot_heatmap(grid, "gamma = 0.5"))
    mesh = fig.axes[0].collections[0]
    assert isinstance(mesh.norm, LogNorm)  # cells coloured by log steps ...
    cbar = mesh.colorbar
    assert "steps" in cbar.ax.get_ylabel() and "log10" not in cbar.ax.get_ylabel()
    fig.canvas.draw()
    ticks = [float(t.get_text().replace("\u2212", "-")) for t in cbar.ax.get_yticklabels() if t.get_text()]
    assert ticks and min(ticks) >= 10  # ... and the colourbar reads in steps, not log10 steps


def test_final_box_panels_share_one_labelled_scale():
    df = learning_frame().assign(task=lambda d: np.where(d.run == 0, "one_goal", "two_goal"))
    df.loc[df.task == "two_goal", "steps"] *= 40  # the second task's spread alone would ask for a log axis
    fig = labelled(learning.plot_final_box(df, title="final block"))
    assert {ax.get_yscale() for ax in fig.axes} == {"log"}
    assert fig.axes[0].get_shared_y_axes().joined(fig.axes[0], fig.axes[1])


def test_corridor_legend_is_off_the_data():
    final = pd.DataFrame(
        {"run": range(10), "steps": np.r_[np.full(9, 20.0), 5000.0], "success": np.r_[np.ones(9), 0.4]}
    )
    fig = labelled(corridor.corridor_final(final, rule_steps=18, title="final block"))
    fig.canvas.draw()
    ax = fig.axes[0]
    legend_box, axes_box = ax.get_legend().get_window_extent(), ax.get_window_extent()
    assert legend_box.x0 >= axes_box.x1  # beside the axes: it cannot hide the stuck run


def test_detection_prf_one_panel_per_component_and_learning_key():
    rows = []
    for comp in ("sensor", "blur", "jpeg"):
        for rule in ("rgb", "yuv"):
            for s in (0.0, 0.5, 1.0):
                vals = {f"{m}{suf}": 1 - s / 2 for m in ("f1", "precision", "recall") for suf in ("", "_lo", "_hi")}
                rows.append({"component": comp, "group": "all", "rule": rule, "strength": s, **vals})
    fig = labelled(detection.prf_curves(pd.DataFrame(rows), ["sensor", "blur", "jpeg"], ncols=2, title="all poses"))
    assert sum(ax.axison for ax in fig.axes) == 3
    keys = [t.get_text() for t in fig.legends[0].get_texts()]
    assert keys == ["RGB rule", "YUV rule", "F1", "precision", "recall"]


def test_rule_learning_key_tells_line_styles_apart():
    r = np.random.default_rng(4)
    rows = [
        {"noise": nz, "rule": rule, "run": run, "episode": ep, "steps": int(r.integers(5, 50))}
        | {"true_success": True, "false_visit": False}
        for nz in ("sensor at 0.5", "all at 0.5")
        for rule in ("rgb", "yuv")
        for run in range(3)
        for ep in range(10)
    ]
    fig = labelled(detection.rule_learning_curves(pd.DataFrame(rows), block=5, title="one goal"))
    handles = fig.legends[0].legend_handles
    styles = {h.get_label(): h.get_linestyle() for h in handles}
    assert styles["sensor at 0.5"] != styles["all at 0.5"]
    assert {h.get_color() for h in handles[2:]} == {"0.35"}  # the style keys carry no rule colour


def test_flight_log_axis_has_readable_ticks_and_simulated_boxes_show():
    frames = _learning_frames(5, 12, 35)
    fig = labelled(flight.learning_curves(frames, block=5, title="one goal"))
    fig.canvas.draw()
    assert len([t for t in fig.axes[0].get_yticklabels() if t.get_text()]) >= 3
    study = pd.DataFrame(
        [
            {"checkpoint": c, "where": w, "run": run, "flight": f, "steps": 14 if w == "simulated" else 14 + f % 3}
            for c in (60, 120)
            for w in ("simulated", "emulated", "training")
            for run in range(2)
            for f in range(5)
        ]
    )
    fig = labelled(flight.transfer_boxes(study, title="transfer"))
    sim = common.colour("source", "simulated")
    medians = [
        ln
        for ln in fig.axes[0].get_lines()
        if ln.get_color() == sim and ln.get_linewidth() >= 3 and len(ln.get_xdata())
    ]
    assert len(medians) == 2  # a flat box of identical flights still shows as its coloured median


def test_deviation_figures_keep_every_row_and_panel_readable():
    from visrl.plots import deviations

    sg = pd.DataFrame(
        {
            "gap": ["two_goal fixed/extended steps_to_goal"] * 3 + ["one_goal random/extended steps_to_goal"] * 2,
            "hypothesis": ["default", "threshold 1700", "motion", "default", "motion"],
            "strength": [np.nan, np.nan, 3.0, np.nan, 1.0],
            "mean": [30.0, 484.0, 40.0, 17.0, 15.0],
            "lo": [27.0, 470.0, 36.0, 15.0, 14.0],
            "hi": [33.0, 498.0, 44.0, 19.0, 16.0],
            "thesis": [41.0, 41.0, 41.0, 19.0, 19.0],
            "n_runs": 5,
        }
    )
    fig = labelled(deviations.room_table1(sg, "room"))
    assert len(fig.axes) == 2 and {ax.get_xscale() for ax in fig.axes} == {"log"}
    tf = pd.DataFrame(
        [
            {"part": p, "scale": s, "checkpoint": c, "mean": m * s, "lo": m * s - 1, "hi": m * s + 1, "n_runs": 3}
            for p, m in (("heading error", 1.0), ("position error", 100.0))
            for s in (1.0, 3.0)
            for c in (60, 120)
        ]
    )
    fig = labelled(deviations.transfer_offsets(tf, "transfer"))
    lo0, hi0 = fig.axes[0].get_ylim()
    assert hi0 - lo0 < 50  # the small part's panel keeps its own scale
    palette = set(common.OKABE_ITO.values())
    assert {ln.get_color() for ax in fig.axes for ln in ax.get_lines()} <= palette


def test_default_colours_come_from_the_palette():
    fig, ax = plt.subplots()
    lines = [ax.plot([0, 1], [k, k])[0] for k in range(len(common.DEFAULT_CYCLE))]
    assert {ln.get_color() for ln in lines} == set(common.DEFAULT_CYCLE) <= set(common.OKABE_ITO.values())


def test_world_size_figure_is_labelled_with_every_size_of_the_full_run():
    """Quick mode draws one world size; the full run's three panels must pass the label check too."""
    from visrl.core.notebook import missing_labels
    from visrl.plots import deviations

    rows = [
        {"size": size, "hypothesis": h, "mean": 100.0 + size, "lo": 90.0, "hi": 120.0 + size, "thesis": 150.0}
        for size in (20, 40, 60)
        for h in ("default", "base in the vision grid")
    ]
    fig = deviations.world_size(pd.DataFrame(rows), 10, "vision agent per world size")
    assert missing_labels(fig) == []
    plt.close(fig)

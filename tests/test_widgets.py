"""Notebook sliders: the static rule and the static figures (what papermill and nbval show)."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest

from visrl.core import notebook
from visrl.plots import widgets


@pytest.fixture
def in_kernel(monkeypatch):
    """Pretend to run in a Jupyter kernel, with no automated-run variables set."""
    monkeypatch.setattr(widgets, "_in_jupyter_kernel", lambda: True)
    monkeypatch.setattr(notebook, "_mode", {})  # no notebook mode resolved yet
    for v in ("CI", "VISRL_QUICK", "PYTEST_CURRENT_TEST", "VISRL_STATIC_WIDGETS"):
        monkeypatch.delenv(v, raising=False)
    return monkeypatch


def test_static_outside_a_kernel(monkeypatch):
    monkeypatch.setenv("VISRL_STATIC_WIDGETS", "0")  # cannot force a slider where none could show
    assert widgets.static_widgets()


def test_rule_in_a_kernel(in_kernel):
    assert widgets.static_widgets()  # a kernel started by a test (pytest sets PYTEST_CURRENT_TEST per phase)
    in_kernel.delenv("PYTEST_CURRENT_TEST")
    assert not widgets.static_widgets()  # live JupyterLab
    in_kernel.setenv("VISRL_QUICK", "1")
    assert widgets.static_widgets()  # quick / nbval run
    in_kernel.setenv("VISRL_STATIC_WIDGETS", "off")
    assert not widgets.static_widgets()  # the variable wins
    in_kernel.delenv("VISRL_QUICK")
    in_kernel.setenv("VISRL_STATIC_WIDGETS", "1")
    assert widgets.static_widgets()  # the batch's full-mode papermill runs
    in_kernel.setenv("VISRL_STATIC_WIDGETS", "")
    in_kernel.setenv("CI", "true")
    assert widgets.static_widgets()
    in_kernel.setenv("CI", "0")
    assert not widgets.static_widgets()
    in_kernel.setattr(notebook, "_mode", {"quick": True})  # papermill -p quick True: no variable set
    assert widgets.static_widgets()


def test_static_draws_the_default_once():
    calls = []

    def draw(v):
        calls.append(v)
        fig, ax = plt.subplots()
        ax.set_title(f"value {v}")
        return fig

    before = set(plt.get_fignums())
    fig = widgets.interactive_or_static(draw, "heading", range(16), 4)
    assert calls == [4]
    assert fig.axes[0].get_title() == "value 4"
    assert set(plt.get_fignums()) == before  # closed: the inline backend does not show it twice


def test_live_widget_builds(in_kernel):
    calls = []

    def draw(v):
        calls.append(v)
        return plt.figure()

    w = widgets.interactive_or_static(draw, "episode", [0, 10, 20], 10, static=False)
    slider = w.children[0]
    assert (
        slider.value == 10
        and slider.description == "episode"
        and list(slider.options) == [("0", 0), ("10", 10), ("20", 20)]
    )
    slider.value = 20
    assert calls[-1] == 20


def test_bad_arguments():
    with pytest.raises(ValueError, match="default"):
        widgets.interactive_or_static(lambda v: None, "x", [1, 2], 3)
    with pytest.raises(ValueError, match="values"):
        widgets.interactive_or_static(lambda v: None, "x", [], 3)
    with pytest.raises(ValueError, match="draw"):
        widgets.interactive_or_static(None, "x", [1], 1)
    with pytest.raises(ValueError, match="name"):
        widgets.interactive_or_static(lambda v: None, "", [1], 1)


def test_blind_map_slider_static():
    fig = widgets.blind_map_slider("one_goal", default=8, spacing=0.5, width=80, height=60)
    assert len([ax for ax in fig.axes if ax.get_visible() and ax.images]) == 1


def test_policy_slider_static():
    from visrl.gridworld.world import GridWorld

    world = GridWorld()
    n = world.n_states
    greedy = np.zeros((3, n), dtype=np.int64)
    seen = np.ones((3, n), dtype=bool)
    fig = widgets.policy_slider(world, greedy, seen, [0, 50, 100], label="run 0")
    assert "after 100 episodes" in fig.axes[0].get_title()
    with pytest.raises(ValueError, match="one entry per episode"):
        widgets.policy_slider(world, greedy[:2], seen, [0, 50, 100])

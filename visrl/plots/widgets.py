"""Sliders in a live notebook, the default as a static figure elsewhere (:func:`static_widgets`, first match wins):
outside a Jupyter kernel or without ipywidgets, static; ``VISRL_STATIC_WIDGETS`` 0/false/no/off live, else static; an
automated run (quick mode, ``CI``, ``VISRL_QUICK``, ``PYTEST_CURRENT_TEST``) static; else live. nbval and papermill
have no frontend, where a slider leaves "Loading widget...": the batch sets ``VISRL_STATIC_WIDGETS=1``."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from importlib.util import find_spec

import matplotlib.pyplot as plt

from visrl.core.notebook import current_quick
from visrl.core.validation import env_flag
from visrl.plots.common import finish
from visrl.plots.policy import greedy_policy_map, policy_key
from visrl.plots.room import blind_map


def _in_jupyter_kernel() -> bool:
    try:
        from IPython import get_ipython  # deferred: IPython is optional, present only where notebooks run
    except ImportError:
        return False
    shell = get_ipython()
    return shell is not None and type(shell).__name__ == "ZMQInteractiveShell"


def static_widgets() -> bool:
    """True when :func:`interactive_or_static` draws a static figure (the rule of the module docstring)."""
    if not _in_jupyter_kernel() or find_spec("ipywidgets") is None:
        return True
    setting = env_flag("VISRL_STATIC_WIDGETS")
    if setting is not None:
        return setting
    # quick mode is an automated run (CI, nbval, `papermill -p quick True`): keep the default figure
    return current_quick() or any(env_flag(v) for v in ("CI", "VISRL_QUICK", "PYTEST_CURRENT_TEST"))


def interactive_or_static(draw: Callable, name: str, values: Sequence, default, *, static: bool | None = None):
    """A slider over ``values`` redrawing ``draw(value)`` live, or ``draw(default)`` (``static`` None: the rule above)."""
    if not callable(draw):
        raise ValueError(f"draw must be a callable value -> matplotlib Figure; got {draw!r}")
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string (the slider's label); got {name!r}")
    values = list(values)
    if not values:
        raise ValueError("values must hold at least one value")
    if default not in values:
        raise ValueError(
            f"default must be one of values {values[:8]}{' ...' if len(values) > 8 else ''}; got {default!r}"
        )
    if static is None:
        static = static_widgets()

    def show(value):
        fig = draw(value)
        if hasattr(fig, "savefig"):
            plt.close(fig)  # the inline backend would show it a second time
        return fig

    if static:
        return show(default)
    import ipywidgets  # deferred: only live notebooks need it

    look = dict(layout=ipywidgets.Layout(width="min(100%, 40em)"), style={"description_width": "initial"})
    options = [(str(v), v) for v in values]
    slider = ipywidgets.SelectionSlider(
        options=options, value=default, description=name, continuous_update=False, **look
    )
    # auto_display: show the returned figure in the output area (interact's default, not interactive's)
    return ipywidgets.interactive(show, {"auto_display": True}, value=slider)


def blind_map_slider(task="one_goal", headings: Sequence[int] = range(16), default: int = 0, **blind_map_kw):
    """Heading -> :func:`visrl.plots.room.blind_map` of that one heading (notebook 03)."""

    def draw(h):
        return blind_map(task, headings=(int(h),), ncols=1, **blind_map_kw)

    return interactive_or_static(draw, "heading", list(headings), default)


def policy_slider(world, greedy, seen, episodes: Sequence[int], label: str = ""):
    """Training episode -> :func:`visrl.plots.policy.greedy_policy_map` (``greedy[k]``, ``seen[k]``: ``episodes[k]``)."""
    episodes = [int(e) for e in episodes]
    if len(greedy) != len(episodes) or len(seen) != len(episodes):
        raise ValueError(
            f"greedy and seen must hold one entry per episode of episodes ({len(episodes)}); got {len(greedy)} and {len(seen)}"
        )
    index = {e: k for k, e in enumerate(episodes)}

    def draw(e):
        k, prefix = index[int(e)], f"{label}: " if label else ""
        fig, ax = plt.subplots(figsize=(4, 4.6))
        greedy_policy_map(world, greedy[k], seen[k], ax=ax, title=f"{prefix}after {e} episodes")
        return finish(fig, key=policy_key(world), fontsize=7, rect=(0, 0.2, 1, 1))

    return interactive_or_static(draw, "episode", episodes, episodes[-1])

"""Sliders in a live notebook, the default as a static figure in executed notebooks.

:func:`interactive_or_static` is the one helper: ``draw(value) -> Figure`` is shown behind an
ipywidgets slider over ``values`` in a live JupyterLab kernel, and drawn once, at ``default``,
as a plain figure everywhere else. Put the call last in a cell (it returns what the cell
shows: the widget or the figure; or pass it to ``display``). Two ready-made uses:
:func:`blind_map_slider` (heading -> blind map, notebook 03) and :func:`policy_slider`
(training episode -> greedy policy arrows, notebook 01).

The rule (:func:`static_widgets`), first match wins:

1. not inside a Jupyter kernel (plain python, pytest, a terminal IPython) or ipywidgets
   missing: static, since no slider could show;
2. ``VISRL_STATIC_WIDGETS`` set: ``1``/``true``/``yes``/``on`` static, ``0``/``false``/``no``/``off``
   live (anything else: as if unset);
3. an automated run: the notebook in quick mode, ``CI`` or ``VISRL_QUICK`` set (what nbval and the
   quick batch use), or
   ``PYTEST_CURRENT_TEST`` (a kernel started by a test): static;
4. otherwise live.

papermill and nbval execute notebooks in a real kernel with no frontend, where a slider
would leave only a placeholder ("Loading widget...") in the saved notebook; the quick runs
are caught by 3, and a full-mode papermill run (``python -m visrl.batch``) by the batch
setting ``VISRL_STATIC_WIDGETS=1`` for the kernels it starts (as it sets ``VISRL_PROGRESS=0``).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence

import matplotlib.pyplot as plt

from visrl.core.notebook import current_quick
from visrl.plots.gridworld import plot_greedy_policy_arrows
from visrl.plots.room import blind_map

_ON = {"1", "true", "yes", "on"}
_OFF = {"0", "false", "no", "off"}
_AUTOMATED = ("CI", "VISRL_QUICK", "PYTEST_CURRENT_TEST")


def _in_jupyter_kernel() -> bool:
    try:  # deferred and optional: IPython exists only where notebooks run
        from IPython import get_ipython
    except ImportError:
        return False
    shell = get_ipython()
    return shell is not None and type(shell).__name__ == "ZMQInteractiveShell"


def _ipywidgets_available() -> bool:
    try:
        import ipywidgets  # noqa: F401  (deferred: only live notebooks need it)
    except ImportError:
        return False
    return True


def static_widgets() -> bool:
    """True when :func:`interactive_or_static` draws a static figure (the module docstring's rule)."""
    if not _in_jupyter_kernel() or not _ipywidgets_available():
        return True
    setting = os.environ.get("VISRL_STATIC_WIDGETS", "").strip().lower()
    if setting in _ON:
        return True
    if setting in _OFF:
        return False
    # quick mode is an automated run (CI, nbval, `papermill -p quick True`): keep the default figure
    return current_quick() or any(os.environ.get(v, "").strip().lower() not in {"", *_OFF} for v in _AUTOMATED)


def _close(fig) -> None:
    """Close a matplotlib figure so the inline backend does not show it a second time."""
    if fig is not None and hasattr(fig, "savefig"):
        plt.close(fig)


def interactive_or_static(
    draw: Callable,
    name: str,
    values: Sequence,
    default,
    *,
    static: bool | None = None,
    description: str | None = None,
):
    """A slider over ``values`` redrawing ``draw(value)`` live, or ``draw(default)`` alone.

    Parameters
    ----------
    draw:
        ``draw(value) -> matplotlib Figure`` (a new figure per call).
    name:
        What the slider sets (e.g. ``"heading"``): its label unless ``description`` is given.
    values:
        The slider's positions, in order (ints, or any values with a readable ``str``).
    default:
        One of ``values``: the slider's start, and the static figure.
    static:
        None: :func:`static_widgets` decides; True / False force it.

    Returns
    -------
    The figure ``draw(default)`` (static), or the ipywidgets widget (live): the cell's output.
    """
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
    if static:
        fig = draw(default)
        _close(fig)
        return fig

    import ipywidgets  # deferred: only live notebooks need it

    slider = ipywidgets.SelectionSlider(
        options=[(str(v), v) for v in values],
        value=default,
        description=description or name,
        continuous_update=False,
        style={"description_width": "initial"},
        layout=ipywidgets.Layout(width="min(100%, 40em)"),
    )

    def show(value):
        fig = draw(value)
        _close(fig)
        return fig

    # auto_display: show the returned figure in the output area (interact's default, not interactive's)
    return ipywidgets.interactive(show, {"auto_display": True}, value=slider)


# ----------------------------------------------------------------------------- the notebooks' uses


def blind_map_slider(
    task="one_goal",
    headings: Sequence[int] = range(16),
    default: int = 0,
    *,
    static: bool | None = None,
    **blind_map_kw,
):
    """Heading -> :func:`visrl.plots.room.blind_map` of that one heading (notebook 03)."""

    def draw(h):
        return blind_map(task, headings=(int(h),), ncols=1, **blind_map_kw)

    return interactive_or_static(draw, "heading", list(headings), default, static=static)


def policy_slider(
    world,
    greedy,
    seen,
    episodes: Sequence[int],
    default: int | None = None,
    *,
    visited: int = 0,
    label: str = "",
    static: bool | None = None,
):
    """Training episode -> :func:`visrl.plots.gridworld.plot_greedy_policy_arrows` (notebook 01).

    ``greedy[k]``, ``seen[k]``: the greedy action and seen flag per state after ``episodes[k]``
    episodes (the arrays :func:`visrl.plots.policy.policy_snapshots` takes);
    ``default``: an episode of ``episodes`` (None: the last).
    """

    episodes = [int(e) for e in episodes]
    if len(greedy) != len(episodes) or len(seen) != len(episodes):
        raise ValueError(
            f"greedy and seen must hold one entry per episode of episodes ({len(episodes)}); got {len(greedy)} and {len(seen)}"
        )
    index = {e: k for k, e in enumerate(episodes)}

    def draw(e):
        k = index[int(e)]
        prefix = f"{label}: " if label else ""
        return plot_greedy_policy_arrows(
            world, greedy[k], seen[k], visited=visited, title=f"{prefix}after {e} episodes"
        )

    return interactive_or_static(draw, "episode", episodes, episodes[-1] if default is None else default, static=static)

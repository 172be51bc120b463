"""Greedy policies of the gridworld drawn with a key (notebook 01's ``01_greedy_policy_*``): for a
North-facing agent, moves as arrows, turns as curved-arrow glyphs, never-seen states as grey dots;
goal cells coloured and left free, the start cell outlined."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from visrl.gridworld.world import GridWorld
from visrl.plots.common import OKABE_ITO, finish

#: arrow (dx, dy) in plot coordinates (y up = North) for a North-facing agent, per move action
MOVE_ARROWS = {0: (0.0, 1.0), 3: (0.0, -1.0), 4: (-1.0, 0.0), 5: (1.0, 0.0)}
#: glyph of each turn action (turning does not move the agent)
TURN_GLYPHS = {1: "\u21b6", 2: "\u21b7"}
MOVE_COLOUR = OKABE_ITO["blue"]
STRAFE_COLOUR = OKABE_ITO["sky_blue"]
TURN_COLOUR = OKABE_ITO["vermillion"]
GOAL_COLOURS = (OKABE_ITO["green"], OKABE_ITO["purple"])
OBJECT_COLOUR = OKABE_ITO["yellow"]


def draw_cells(ax, world: GridWorld, font: float = 7.0) -> None:
    """The world's cells on ``ax`` (row 1 at the top): grid, goals coloured and labelled, objects, start outlined."""
    n = world.size
    ax.set(xlim=(0.5, n + 0.5), ylim=(n + 0.5, 0.5), aspect="equal")  # row 1 at the top
    ax.set_xticks(np.arange(0.5, n + 1), minor=True)
    ax.set_yticks(np.arange(0.5, n + 1), minor=True)
    ax.grid(which="minor", color="0.88", lw=0.5)
    ax.tick_params(which="minor", length=0)
    step = max(1, n // 9)
    ax.set(xticks=range(1, n + 1, step), yticks=range(1, n + 1, step))
    ax.set_xlabel("column (cells)", fontsize=8)
    ax.set_ylabel("row (cells)", fontsize=8)
    p = world.params
    for i, (r, c) in enumerate(p.goals):
        ax.add_patch(plt.Rectangle((c - 0.5, r - 0.5), 1, 1, color=GOAL_COLOURS[i], alpha=0.55, zorder=1))
        ax.text(c, r, f"G{i + 1}", ha="center", va="center", fontsize=font, weight="bold", zorder=5)
    for r, c in p.objects:
        ax.add_patch(plt.Rectangle((c - 0.5, r - 0.5), 1, 1, color=OBJECT_COLOUR, alpha=0.6, zorder=1))
    sr, sc = world.start_cell
    ax.add_patch(plt.Rectangle((sc - 0.5, sr - 0.5), 1, 1, fill=False, ec="black", lw=1.4, zorder=4))


def greedy_policy_map(world: GridWorld, greedy: np.ndarray, seen: np.ndarray, ax, title: str):
    n = world.size
    # each cell's state for heading North, no goal visited yet
    cfg = np.array([[world.config_id(r, c, 0, 0) for c in range(1, n + 1)] for r in range(1, n + 1)])
    sid = world.state_of_config[cfg]
    act, ok = np.asarray(greedy)[sid], np.asarray(seen, dtype=bool)[sid]
    cell_font = max(4.0, min(8.0, 80.0 / n))
    draw_cells(ax, world, cell_font)
    rr, cc = np.meshgrid(np.arange(1, n + 1), np.arange(1, n + 1), indexing="ij")
    free = np.ones((n, n), dtype=bool)
    for r, c in (*world.params.goals, *world.params.objects):
        free[r - 1, c - 1] = False  # nothing on the goal labels
    arrow = dict(angles="xy", scale_units="xy", scale=1 / 0.64, width=0.011, headwidth=4, zorder=3)
    for a, (dx, dy) in MOVE_ARROWS.items():
        sel = free & ok & (act == a)
        if sel.any():
            c = STRAFE_COLOUR if a >= 4 else MOVE_COLOUR
            ax.quiver(cc[sel] - dx * 0.32, rr[sel] + dy * 0.32, dx, -dy, color=c, **arrow)
    for a, glyph in TURN_GLYPHS.items():
        sel = free & ok & (act == a)
        for r, c in zip(rr[sel], cc[sel]):
            ax.text(c, r, glyph, ha="center", va="center", color=TURN_COLOUR, fontsize=cell_font + 2, zorder=3)
    never = free & ~ok
    ax.plot(cc[never], rr[never], ".", color=OKABE_ITO["grey"], ms=2.5, zorder=2)
    ax.tick_params(labelsize=6)
    ax.set_title(title, fontsize=9)


def policy_key(world: GridWorld) -> list:
    glyphs = (
        (r"$\uparrow$", MOVE_COLOUR, 9, "move forward / back"),
        (r"$\rightarrow$", STRAFE_COLOUR, 9, "strafe"),
        (r"$\circlearrowleft$", TURN_COLOUR, 9, "turn left / right (\u21b6 \u21b7)"),
        (".", OKABE_ITO["grey"], 6, "state never seen"),
    )
    h = [Line2D([], [], marker=m, ls="none", color=c, ms=ms, label=label) for m, c, ms, label in glyphs]
    h.append(Patch(facecolor="none", edgecolor="black", label="start cell"))
    for i, _ in enumerate(world.params.goals):
        h.append(Patch(color=GOAL_COLOURS[i], alpha=0.55, label=f"goal {i + 1}"))
    if world.params.objects:
        h.append(Patch(color=OBJECT_COLOUR, alpha=0.6, label="object"))
    return h


def policy_snapshots(
    world: GridWorld, snapshots: np.ndarray, seen: np.ndarray, episodes: Sequence[int], pick: Sequence[int], label: str
):
    """A row of :func:`greedy_policy_map` panels of one run at the ``pick`` snapshots, the key below."""
    fig, axes = plt.subplots(1, len(pick), figsize=(2.7 * len(pick), 3.5), squeeze=False)
    for ax, k in zip(axes[0], pick):
        greedy_policy_map(world, snapshots[k], seen[k], ax=ax, title=f"{label}: after {episodes[k]} episodes")
    key = policy_key(world)
    return finish(fig, rect=(0, 0.12, 1, 1), key=key, ncol=min(len(key), 4), fontsize=7)

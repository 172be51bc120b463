"""Figures of the room: what the drone sees (detections highlighted, state as title) and where it
sees nothing (the one-goal room's positions from which no marker is in view, ray-cast camera)."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np

from visrl.analysis.options import blind_map_data
from visrl.plots.common import colour, finish, no_ticks, panel_grid
from visrl.room.frames import highlight_detections
from visrl.scene.tasks import N_HEADINGS, Task, get_task
from visrl.vision.cameras import make_camera
from visrl.vision.encoder import Thresholds, encode_state, mask_third_counts, pixel_masks, state_string

#: A few instructive poses (x, y, heading index) per task: nothing seen, far, near, off-centre.
EXAMPLE_POSES = {
    "one_goal": ((0.0, 0.0, 0), (0.0, 0.0, 8), (1.2, -1.5, 9), (-0.4, -2.6, 7)),
    "two_goal": ((0.0, 0.0, 0), (0.0, 0.0, 13), (1.5, 0.0, 5), (-2.8, 1.0, 12)),
    "corridor": ((0.0, -3.0, 8), (0.0, -3.0, 0), (0.0, 2.6, 2), (2.2, 3.2, 4)),
}


def what_the_drone_sees(task: Task | str, width: int = 800, height: int = 600):
    """One panel per pose of :data:`EXAMPLE_POSES`: the frame with thirds and detections, its state as title (RGB rule)."""
    task = get_task(task)
    poses = EXAMPLE_POSES[task.name]
    cam = make_camera("pybullet", task, width, height)
    try:
        thr = Thresholds.scaled(cam.width, cam.height)
        fig, axes = plt.subplots(1, len(poses), figsize=(3.6 * len(poses), 3.1), squeeze=False)
        for ax, (x, y, h) in zip(axes.ravel(), poses):
            rgb, _ = cam.render(x, y, h)
            red, blue = pixel_masks(rgb, "rgb")
            counts = mask_third_counts(red, blue)
            state = encode_state(counts, 0, 0, task, thr)
            ax.imshow(highlight_detections(rgb, red, blue))
            for edge in cam.edges[1:3]:
                ax.axvline(edge - 0.5, color="k", lw=1.0, ls="--")
            ax.set_title(state_string(state), fontsize=11, family="monospace")
            seen = f"red {counts[:, 0].tolist()} blue {counts[:, 1].tolist()}"
            ax.set_xlabel(f"({x:+.1f}, {y:+.1f}) heading {h}   {seen}", fontsize=7)
            no_ticks(ax)
        frame = f"{cam.width} x {cam.height}, RGB rule; state l,c,r;f;g;h"
        return finish(fig, f"What the drone sees: {task.name} ({frame})")
    finally:
        cam.close()


def blind_map(task: Task | str = "one_goal", headings: Sequence[int] = (0, 2, 4, 6, 8, 10, 12, 14), ncols=4, **grid):
    """Where the drone sees nothing (dark) per heading; ``grid``: spacing, width, height of ``blind_map_data``."""
    task = get_task(task)
    xs, ys, seen = blind_map_data(task, headings, **grid)
    headings = list(headings)
    fig, axes = panel_grid(len(headings), min(ncols, len(headings)), 2.9, 3.0, sharex=True, sharey=True)
    cmap = plt.get_cmap("gray").with_extremes(bad="#d9c9a8")  # beige: outside the flight area
    half = (xs[1] - xs[0]) / 2 if len(xs) > 1 else 0.05
    extent = (xs[0] - half, xs[-1] + half, ys[0] - half, ys[-1] + half)
    xmin, xmax, ymin, ymax = task.bounds
    arrow = dict(arrowstyle="-|>", color=colour("who", "agent"), lw=2)
    image = dict(origin="lower", cmap=cmap, vmin=0, vmax=1, extent=extent, interpolation="nearest")
    for k, (ax, h) in enumerate(zip(axes, headings)):
        ax.imshow(seen[k].astype(float), **image)
        ax.plot(*np.vstack([task.outline, task.outline[:1]]).T, color="k", lw=1.5)
        for m in task.markers:
            seg = m.endpoints(0.0)
            ax.plot(seg[:, 0], seg[:, 1], color=colour("marker", m.colour), lw=5, solid_capstyle="butt")
        theta, corner = 2 * np.pi * h / N_HEADINGS, (xmin + 0.9, ymax - 0.9)  # the heading, drawn top left
        tip = (corner[0] + 0.7 * np.sin(theta), corner[1] + 0.7 * np.cos(theta))
        ax.annotate("", xy=tip, xytext=corner, arrowprops=arrow)
        frac = float(1 - seen[k].mean())
        ax.set_title(f"heading {h} ({h * 360 / N_HEADINGS:.1f} deg): blind {frac:.0%}", fontsize=9)
        ax.set(xlim=(xmin - 0.1, xmax + 0.1), ylim=(ymin - 0.1, ymax + 0.1), aspect="equal")
    fig.supxlabel("x (m)", fontsize=9)
    fig.supylabel("y (m)", fontsize=9)
    what = "dark = every column 0; white = marker in view; ray-cast camera"
    return finish(fig, f"Where the drone sees nothing ({task.name}, {what})")

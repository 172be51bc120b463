"""The room's forward move over arrays, for tests: the compiled ``forward_one`` (what the room loop
steps with) called per pose, so tests compare against the one implementation."""

import numpy as np

from visrl.scene.tasks import LOOK_AHEAD, STEP, check_headings, direction_table, forward_one, get_task


def forward(task, x, y, h):
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    h = np.broadcast_to(check_headings(h), x.shape)
    area, dirs = get_task(task).area, direction_table()
    moved = [
        forward_one(area, *dirs[int(k)], float(a), float(b), LOOK_AHEAD, STEP)
        for a, b, k in zip(x.flat, y.flat, h.flat)
    ]
    x2, y2, hit = (
        np.array([m[i] for m in moved], dtype=t).reshape(x.shape) for i, t in enumerate((float, float, bool))
    )
    return x2, y2, hit

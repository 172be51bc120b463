"""``python -m visrl.warm``: compile the three training loops into numba's disk cache, once.

The room's loop, the emulated drones' loop and the gridworld's take 10-30 s each to compile on a
machine whose cache is empty (a fresh clone, or any change to the package's source: see
:mod:`visrl.core.compiled`). Run this before starting several processes that train (the test
suite's root conftest starts it beside its workers): each loop's first call goes through
:func:`visrl.core.compiled.load_or_compile`, so a process that needs a loop this command is
compiling waits for it and loads it instead of compiling it a second time.
"""

from __future__ import annotations

import sys
import time

from visrl.flight.emulator import FLIGHT_CONDITION, fly
from visrl.gridworld.bench import first_call_seconds
from visrl.room.engine import RoomCondition, train

#: (name, a tiny first training): the most used loop first
LOOPS = (
    ("room", lambda: train(RoomCondition(task="two_goal", n_episodes=1), 1, 0)),
    ("emulated drones", lambda: fly(1, 0, FLIGHT_CONDITION, n_episodes=1)),
    ("gridworld", first_call_seconds),
)


def main() -> int:
    for name, first_training in LOOPS:
        t0 = time.perf_counter()
        first_training()
        print(f"{name} loop ready in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

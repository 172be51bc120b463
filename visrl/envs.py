"""Gymnasium registrations of visrl's environments.

``register_envs()`` registers

- ``"visrl/GridWorld-v0"``: :class:`visrl.gridworld.world.GridWorldEnv` (keywords: the fields
  of :class:`visrl.gridworld.world.GridWorldParams`, ``render_mode`` "ansi" or "rgb_array");
- ``"visrl/Room-v0"``: :class:`visrl.room.env.RoomEnv` (e.g. ``task="two_goal"``).

Entry points are strings, so registering imports neither environment; calling it again
does nothing. Then ``gymnasium.make("visrl/GridWorld-v0", state="absolute")`` works.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

#: environment id -> entry point
ENVS = {
    "visrl/GridWorld-v0": "visrl.gridworld.world:GridWorldEnv",
    "visrl/Room-v0": "visrl.room.env:RoomEnv",
}


def register_envs() -> None:
    """Register every visrl environment with Gymnasium (idempotent)."""
    for env_id, entry_point in ENVS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry_point)

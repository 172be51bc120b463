"""Gymnasium registrations: ``gymnasium.make("visrl/GridWorld-v0", state="absolute")`` (keywords: the
fields of :class:`visrl.gridworld.world.GridWorldParams`) and ``"visrl/Room-v0"`` (e.g.
``task="two_goal"``). Entry points are strings, so registering imports neither environment.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

ENVS = {"visrl/GridWorld-v0": "visrl.gridworld.world:GridWorldEnv", "visrl/Room-v0": "visrl.room.env:RoomEnv"}


def register_envs() -> None:
    for env_id, entry_point in ENVS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry_point)

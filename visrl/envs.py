"""Gymnasium registration of visrl's environments.

    import visrl                      # registers them (visrl/__init__.py calls register_envs)
    env = gymnasium.make("visrl/Room-v0", task="two_goal")
    env = gymnasium.make("visrl/GridWorld-v0", state="vision", actions="extended")

Ids: ``"visrl/GridWorld-v0"`` (:class:`visrl.gridworld.world.GridWorldEnv`) and
``"visrl/Room-v0"`` (:class:`visrl.room.env.RoomEnv`). The entry points are strings, so
registering imports neither environment (nor gymnasium's env modules); ``gymnasium.make``
imports the module on first use. The same function is the ``gymnasium.envs`` entry point
of the package (``pyproject.toml``), which gymnasium calls when it is imported.
Episode limits stay inside the environments (``max_steps``), so no ``TimeLimit`` is added.
"""

from __future__ import annotations

ENV_IDS = {
    "visrl/GridWorld-v0": "visrl.gridworld.world:GridWorldEnv",
    "visrl/Room-v0": "visrl.room.env:RoomEnv",
}


def register_envs() -> None:
    """Register every id of :data:`ENV_IDS` with gymnasium (again registering is a no-op)."""
    import gymnasium  # cheap here: visrl's modules import it anyway

    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point, disable_env_checker=False)

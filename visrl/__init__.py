"""visrl: vision-based reinforcement learning for indoor quadcopter guidance.

A small package behind six notebooks that reproduce a thesis on guiding a Parrot AR Drone 2
towards coloured markers with tabular Q-learning. Where to find things:

- ``visrl.gridworld.world``, ``visrl.gridworld.engine``: the chapter-4 gridworld and its batched engine.
- ``visrl.scene.tasks``: the room tasks as data and the drone's kinematics.
- ``visrl.vision.cameras``: the pybullet render and the per-column ray-cast camera, one interface.
- ``visrl.vision.encoder``: the colour-threshold encoder (RGB and YUV rules) and the state tuple.
- ``visrl.learning.learner``: tabular Q-learning / SARSA batched over independent runs.
- ``visrl.room.rules``, ``visrl.room.model``, ``visrl.room.loop``: the step rules, the batched room model and the one
  episode loop; ``visrl.room.env``, ``visrl.room.engine``, ``visrl.analysis.experiments``: learning in the room.
- ``visrl.room.controllers``, ``visrl.room.autopilot``: the rule-based controller and the position autopilot.
- ``visrl.room.corridor``: the corridor study's condition and baseline.
- ``visrl.vision.noise``, ``visrl.vision.noisy_camera``: the camera noise model and the noisy pybullet camera.
- ``visrl.flight.params``, ``visrl.flight.drones``, ``visrl.flight.emulator``, ``visrl.flight.env``: the flight-test
  emulator's parameters, drone model, flights and Gymnasium env; ``visrl.flight.flightlog``, ``visrl.flight.logwriter``,
  ``visrl.flight.calibration``, ``visrl.flight.flights``: MAVLink logs (read and write), noise calibration from real
  logs, the committed logs.
- ``visrl.core.stats``: confidence intervals and permutation tests over runs; ``visrl.plots.*``: figures.
- ``visrl.batch`` (``python -m visrl.batch``) runs every notebook; ``visrl.bench`` measures speed.
- ``visrl.envs``: Gymnasium ids ``"visrl/GridWorld-v0"`` and ``"visrl/Room-v0"``, registered on import;
  ``visrl.plots.animation``: episode and flight-log animations (GIF / MP4).
"""

__version__ = "0.1.0"

# before any compiled kernel is defined: numba's disk cache keyed by the package's source, so a
# change to any module recompiles the kernels that call into it (visrl.core.compiled)
from visrl.core.compiled import use_source_keyed_cache as _use_source_keyed_cache

_use_source_keyed_cache()

from visrl.envs import register_envs as _register_envs  # noqa: E402

_register_envs()

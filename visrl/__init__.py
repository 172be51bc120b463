"""visrl: vision-based reinforcement learning for indoor quadcopter guidance.

A small package behind six notebooks that reproduce a thesis on guiding a Parrot AR Drone 2
towards coloured markers with tabular Q-learning. Where to find things:

- ``visrl.gridworld``, ``visrl.gridworld_engine``: the chapter-4 gridworld and its batched engine.
- ``visrl.room``: the room tasks as data and the drone's kinematics.
- ``visrl.camera``: the pybullet render and the per-column ray-cast camera, one interface.
- ``visrl.vision``: the colour-threshold encoder (RGB and YUV rules) and the state tuple.
- ``visrl.learner``: tabular Q-learning / SARSA batched over independent runs.
- ``visrl.room_env``, ``visrl.room_engine``, ``visrl.experiments``: learning in the room.
- ``visrl.controllers``, ``visrl.autopilot``: the rule-based controller and the position autopilot.
- ``visrl.corridor``: the corridor study's condition and baseline.
- ``visrl.noise``, ``visrl.noisy_camera``: the camera noise model and the noisy pybullet camera.
- ``visrl.emulator``, ``visrl.flightlog``, ``visrl.calibration``, ``visrl.flights``: the flight-test
  emulator, MAVLink logs (write and read), noise calibration from real logs, the committed logs.
- ``visrl.stats``: confidence intervals and permutation tests over runs; ``visrl.plots.*``: figures.
- ``visrl.batch`` (``python -m visrl.batch``) runs every notebook; ``visrl.bench`` measures speed.
"""

__version__ = "0.1.0"

"""Learning through the noisy camera (notebook 05): the room engine with a
:class:`visrl.vision.noisy_camera.NoisyCamera`, above the room so that the camera stays in the vision layer."""

from __future__ import annotations

import numpy as np

from visrl.core.validation import check_choice
from visrl.room import engine as room_engine
from visrl.vision.encoder import RULES
from visrl.vision.noise import CameraNoise
from visrl.vision.noisy_camera import NOTEBOOK_HEIGHT, NOTEBOOK_WIDTH, NoisyCamera


def train_noisy(
    conditions,
    n_runs: int,
    seed: int,
    *,
    noise: CameraNoise,
    rule: str,
    noise_seed: np.random.SeedSequence,
    width: int = NOTEBOOK_WIDTH,
    height: int = NOTEBOOK_HEIGHT,
    base: NoisyCamera | None = None,
    **train_kw,
):
    """Train with :func:`visrl.room.engine.train` through a :class:`NoisyCamera` (the engine's
    ``camera_factory``, whose counts it never memoises: that would freeze one noise draw per pose);
    returns ``(result, cameras)``. One generator seeded with ``noise_seed`` is shared by all runs of
    the call (frames drawn in the engine's slot order): a run's noise depends on its batch.
    ``base``: an earlier call's camera whose renderer and clean frames to share (the same results,
    fewer renders)."""
    check_choice("rule", rule, RULES)  # here, not at the first camera the engine makes
    made: list[NoisyCamera] = []

    def factory(task, w, h, fov):
        made.append(
            NoisyCamera(task, noise, rule, np.random.default_rng(noise_seed), width=w, height=h, fov_deg=fov, base=base)
        )
        return made[-1]

    kw = dict(camera="pybullet", width=width, height=height, camera_factory=factory)
    result = room_engine.train(conditions, n_runs, seed, **kw, **train_kw)
    return result, made

"""visrl: vision-based reinforcement learning for indoor quadcopter guidance.

A small package behind the notebooks that reproduce a thesis on guiding a Parrot AR Drone 2
towards coloured markers with tabular Q-learning. The README's package table says where things
are; importing the package registers the Gymnasium ids (:mod:`visrl.envs`).
"""

__version__ = "0.1.0"

# before any compiled kernel is defined: numba's disk cache keyed by the package's source, so a
# change to any module recompiles the kernels that call into it (visrl.core.compiled)
from visrl.core.compiled import use_source_keyed_cache as _use_source_keyed_cache

_use_source_keyed_cache()

from visrl.envs import register_envs as _register_envs  # noqa: E402

_register_envs()

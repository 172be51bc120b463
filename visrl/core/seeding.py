"""Seeded random streams: one ``SeedSequence`` per run, split into an agent stream (the learner's epsilon-greedy
choices) and an env stream (random starts, noise), so changing the start mode does not shift the agent's numbers.

Compiled loops draw with :func:`counter_uniform`: number ``n`` of a stream is a pure function of its 64-bit key
(:func:`stream_key`) and ``n``, so a kernel needs one key and one counter per run, never a buffer refilled from
Python, and a run's numbers do not depend on its batch or chunk. :class:`CounterStream` draws the same numbers for
the plain-Python references."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit

from visrl.core.validation import check_int


def run_seed_sequences(seed: int, n_runs: int, condition: int = 0) -> list[np.random.SeedSequence]:
    check_int("seed", seed, min_value=0)
    check_int("n_runs", n_runs, min_value=1)
    check_int("condition", condition, min_value=0)
    return np.random.SeedSequence(seed, spawn_key=(condition,)).spawn(n_runs)


def child_seed(ss: np.random.SeedSequence, *key: int) -> np.random.SeedSequence:
    """The child of ``ss`` with spawn key ``ss.spawn_key + key`` from its entropy (``spawn`` advances a counter): the
    same each call."""
    return np.random.SeedSequence(ss.entropy, spawn_key=tuple(ss.spawn_key) + key, pool_size=ss.pool_size)


def split_run_seed(ss: np.random.SeedSequence) -> tuple[np.random.SeedSequence, np.random.SeedSequence]:
    """Split a run's ``SeedSequence`` into (agent stream, env stream) (:func:`child_seed` 0 and 1)."""
    return child_seed(ss, 0), child_seed(ss, 1)


def make_rng(ss: np.random.SeedSequence) -> np.random.Generator:
    """The Generator used for a stream everywhere in visrl (PCG64)."""
    return np.random.Generator(np.random.PCG64(ss))


# SplitMix64 (Steele, Lea & Flood, "Fast splittable pseudorandom number generators", OOPSLA
# 2014; the generator Java's SplittableRandom uses): its n-th output is a fixed mix of
# key + (n + 1) * golden ratio, which is what makes it counter-based. It passes BigCrush.
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_TO_UNIT = 1.0 / 9007199254740992.0  # 2**-53: the top 53 bits as a double in [0, 1)


@njit(cache=True)
def counter_uniform(key, counter):
    """The ``counter``-th uniform in [0, 1) of the stream with 64-bit ``key`` (counter from 0)."""
    z = np.uint64(key) + (np.uint64(counter) + np.uint64(1)) * _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    z = z ^ (z >> np.uint64(31))
    return np.float64(z >> np.uint64(11)) * _TO_UNIT


def stream_key(ss: np.random.SeedSequence) -> np.uint64:
    return ss.generate_state(1, np.uint64)[0]


def stream_keys(seqs: Sequence[np.random.SeedSequence]) -> np.ndarray:
    return np.array([stream_key(ss) for ss in seqs], dtype=np.uint64)


class CounterStream:
    """One stream's :func:`counter_uniform` numbers one at a time, as the plain-Python references draw them."""

    def __init__(self, ss: np.random.SeedSequence):
        self.key = stream_key(ss)
        self.counter = 0
        """numbers drawn so far (the next one is number ``counter``)"""

    def random(self) -> float:
        u = counter_uniform(self.key, self.counter)
        self.counter += 1
        return float(u)

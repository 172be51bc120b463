"""Seeded random streams: one ``SeedSequence`` per run, split into an agent and an env stream.

Every experiment in visrl derives its randomness from a single integer seed:

    SeedSequence(seed, spawn_key=(condition,)).spawn(n_runs)   # one child per run
    child.spawn(2) -> (agent stream, env stream)

The agent stream feeds the learner's epsilon-greedy choices, the env stream the
environment (random starts, noise). Keeping them apart means that changing, say, the
start mode does not shift the agent's random numbers.

Compiled loops draw with :func:`counter_uniform`: the ``n``-th number of a stream is a pure
function of the stream's 64-bit key (:func:`stream_key`, from its ``SeedSequence``) and ``n``,
so a kernel needs only one key and one counter per run, never a buffer refilled from Python,
and a run's numbers do not depend on which batch or chunk it is trained in.
:class:`CounterStream` draws the same numbers one at a time for the plain-Python references.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit

from visrl.core.validation import check_int


def run_seed_sequences(seed: int, n_runs: int, condition: int = 0) -> list[np.random.SeedSequence]:
    """One independent ``SeedSequence`` per run of condition ``condition``."""
    check_int("seed", seed, min_value=0)
    check_int("n_runs", n_runs, min_value=1)
    check_int("condition", condition, min_value=0)
    return np.random.SeedSequence(seed, spawn_key=(condition,)).spawn(n_runs)


def split_run_seed(ss: np.random.SeedSequence) -> tuple[np.random.SeedSequence, np.random.SeedSequence]:
    """Split a run's ``SeedSequence`` into (agent stream, env stream).

    ``spawn`` advances the parent's child counter, so this derives the children from the
    parent's entropy and spawn key instead: calling it twice gives the same pair.
    """
    key = tuple(ss.spawn_key)
    return (
        np.random.SeedSequence(ss.entropy, spawn_key=key + (0,), pool_size=ss.pool_size),
        np.random.SeedSequence(ss.entropy, spawn_key=key + (1,), pool_size=ss.pool_size),
    )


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
    """The 64-bit key of a stream's counter-based numbers (:func:`counter_uniform`)."""
    return ss.generate_state(1, np.uint64)[0]


def stream_keys(seqs: Sequence[np.random.SeedSequence]) -> np.ndarray:
    """:func:`stream_key` of each sequence, as a uint64 array (one key per run)."""
    return np.array([stream_key(ss) for ss in seqs], dtype=np.uint64)


class CounterStream:
    """One stream's :func:`counter_uniform` numbers drawn one at a time (the plain-Python
    references draw exactly what the compiled loops draw)."""

    def __init__(self, ss: np.random.SeedSequence):
        self.key = stream_key(ss)
        self.counter = 0
        """numbers drawn so far (the next one is number ``counter``)"""

    def random(self) -> float:
        u = counter_uniform(self.key, self.counter)
        self.counter += 1
        return float(u)


class UniformStreams:
    """Per-run uniform [0, 1) draws, buffered so a batch of runs draws without a Python loop.

    Parameters
    ----------
    seed_seqs:
        One ``SeedSequence`` per run.
    chunk:
        How many draws each run's buffer holds. Refills take ``chunk * width`` numbers at
        once from the run's own generator, which gives the same sequence as single draws
        (PCG64 makes one double per 64-bit output), so the buffering never changes results.
    width:
        Numbers per draw: ``draw`` returns shape (k,) for width 1, else (k, width), the
        ``width`` numbers being consecutive in the run's stream.

    While every draw is for all runs (``runs=None``), the runs' positions stay equal and a
    draw is one contiguous slice ("lockstep"); the first draw for a subset of runs switches
    to per-run positions for good. Both paths give the same numbers.
    """

    def __init__(self, seed_seqs: Sequence[np.random.SeedSequence], chunk: int = 4096, width: int = 1):
        check_int("chunk", chunk, min_value=1)
        check_int("width", width, min_value=1)
        self._rngs = [make_rng(ss) for ss in seed_seqs]
        self.n_runs = len(self._rngs)
        self.width = width
        self._chunk = chunk
        # layout (chunk, run, width): lockstep draws are contiguous rows
        self._buf = np.empty((chunk, self.n_runs, width))
        for i in range(self.n_runs):
            self._refill(i)
        self._lockstep = True
        self._p = 0  # shared position while in lockstep
        self._pos = np.zeros(self.n_runs, dtype=np.int64)

    def per_run(self) -> tuple[np.ndarray, np.ndarray]:
        """``(buffer (chunk, runs, width), positions (runs,))`` for a caller that draws itself
        (the compiled room loop): run i's next numbers are ``buffer[pos[i], i]``; advance
        ``pos[i]`` and call :meth:`refill` when it reaches ``chunk``. Leaves lockstep."""
        if self._lockstep:
            self._lockstep = False
            self._pos[:] = self._p
        return self._buf, self._pos

    def refill(self, run: int) -> None:
        """Next ``chunk`` draws of one run (its position back to 0); see :meth:`per_run`."""
        self._refill(run)
        self._pos[run] = 0

    def top_up(self, run: int) -> None:
        """Move run ``run``'s unread numbers to the front of its buffer and draw the rest, so
        a caller that reads several draws at once (the compiled emulator, :meth:`per_run`)
        always finds them buffered; the run's sequence is unchanged (see ``chunk``)."""
        if self._lockstep:
            self._lockstep = False
            self._pos[:] = self._p
        p = int(self._pos[run])
        left = self._chunk - p
        self._buf[:left, run, :] = self._buf[p:, run, :]
        if p:
            self._buf[left:, run, :] = self._rngs[run].random((p, self.width))
        self._pos[run] = 0

    def _refill(self, run: int) -> None:
        self._buf[:, run, :] = self._rngs[run].random((self._chunk, self.width))

    def _shape(self, out: np.ndarray) -> np.ndarray:
        return out[:, 0] if self.width == 1 else out

    def draw(self, runs: np.ndarray | None = None) -> np.ndarray:
        """``width`` uniform numbers for each listed run (all runs when ``runs`` is None).

        ``runs`` must not list a run twice (each listed run advances by one draw).
        """
        if runs is None and self._lockstep:
            out = self._buf[self._p].copy()
            self._p += 1
            if self._p == self._chunk:
                for i in range(self.n_runs):
                    self._refill(i)
                self._p = 0
            return self._shape(out)
        if self._lockstep:  # leave lockstep: per-run positions from now on
            self._lockstep = False
            self._pos[:] = self._p
        if runs is None:
            runs = np.arange(self.n_runs)
        runs = np.asarray(runs, dtype=np.int64)
        pos = self._pos[runs]
        out = self._buf[pos, runs]
        pos += 1
        self._pos[runs] = pos
        if pos.size and pos.max() == self._chunk:
            for i in runs[pos == self._chunk]:  # rare: once every `chunk` draws per run
                self._refill(i)
                self._pos[i] = 0
        return self._shape(out)

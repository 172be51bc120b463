"""Emulated flight test: train or validate seeded runs on drones that move, see and react like real ones
(the room's episode loop with :class:`visrl.flight.drones.EmulatedDrones` as its model)."""

from __future__ import annotations

import time
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np
import pandas as pd

from visrl.core.seeding import child_seed
from visrl.core.validation import check_bool, check_choice, check_int, check_range
from visrl.flight.drones import EmulatedDrones
from visrl.flight.logwriter import FlightLogWriter, write_flight_logs
from visrl.flight.params import EmulatorParams
from visrl.learning.learner import TIE_RULES
from visrl.learning.schedule import TASK_EPISODES
from visrl.room.engine import RoomCondition
from visrl.room.loop import LoopHooks, run_episodes, run_streams
from visrl.room.rules import N_ACTIONS
from visrl.vision.encoder import N_STATES, Thresholds

FLIGHT_CONDITION = RoomCondition(task="one_goal", actions="extended", start="fixed", n_episodes=TASK_EPISODES["flight"])
"""The flight test's condition (thesis §7): one goal, fixed start, extended actions, the other fields the room's."""


@dataclass
class FlightResult:  # what fly returns
    frame: pd.DataFrame  # per (run, episode): steps, sum_abs_dq, return, n_states, success, flight_s, stale_frac
    q: np.ndarray  # final Q-tables (n_runs, 1080, n_actions)
    logs: list[Path]  # the MAVLink logs written (one per run), if asked
    # per step (with record_steps): run, episode, step, time, x, y, psi, action, state, reward, stale
    steps: pd.DataFrame | None = None


def noise_streams(env_ss) -> list[np.random.SeedSequence]:
    """Each run's emulator stream: a child of its env stream (which draws the random starts: they never move)."""
    return [child_seed(e, 5) for e in env_ss]


class FlightRecorder(LoopHooks):
    """Loop hooks for logged flights or recorded steps: the agent's records go straight into one
    :class:`FlightLogWriter` per run (episode ends wait for the returns), the flown segments are
    kept for the telemetry."""

    def __init__(self, drones: EmulatedDrones, log_paths, *, record_steps: bool):
        self.drones = drones
        self.writers = None if log_paths is None else [FlightLogWriter(p) for p in log_paths]
        self.record_steps = record_steps
        self.seg_rows: list = []  # per start / step: (runs, segments, yaw changes) for the telemetry
        self.ends: list = []  # (run, t, episode, steps, success)
        self.step_rows: list = []

    def on_start(self, slots, episode, out):
        d = self.drones
        if self.writers:
            self.seg_rows.append((slots, d.prev[slots].copy(), d.prev_dpsi[slots].copy()))
            for i, e in zip(slots, episode):
                self.writers[i].episode_start(max(float(d.clock[i]) - 1e-3, 0.0), int(e) + 1)

    def on_step(self, runs, episode, steps, actions, states, out):
        d = self.drones
        if self.writers:
            self.seg_rows.append((runs, d.seg[runs].copy(), d.seg_dpsi[runs].copy()))
            for i, t, n, a, s, r in zip(runs, out["time"], steps, actions, states, out["reward"]):
                self.writers[i].step(float(t), int(n) + 1, int(a), int(s), float(r))
        if self.record_steps:
            cols = {k: out[k] for k in ("time", "x", "y", "psi")}
            cols |= {"action": actions, "state": states, "reward": out["reward"], "stale": out["stale"]}
            self.step_rows.append(pd.DataFrame({"run": runs, "episode": episode, "step": steps + 1} | cols))

    def on_end(self, slots, episode, steps, success):
        if self.writers:
            self.ends += [
                (i, float(self.drones.clock[i]), int(e) + 1, int(n), bool(ok))
                for i, e, n, ok in zip(slots, episode, steps, success)
            ]


def fly(
    n_runs: int = 5,
    seed: int = 0,
    condition: RoomCondition | None = None,
    *,
    params: EmulatorParams | None = None,
    q_init: np.ndarray | None = None,
    learn: bool = True,
    camera: str = "raycast",
    width: int = 800,
    height: int = 600,
    fov_deg: float = 90.0,
    log_paths: list | None = None,
    telemetry_hz: float = 1.0,
    record_steps: bool = False,
    thresholds: Thresholds | None = None,
    ties: str = "lowest",
    **changes,
) -> FlightResult:
    """Fly ``n_runs`` seeded runs of ``condition`` (default :data:`FLIGHT_CONDITION`, its fields
    replaced by ``changes``) on the emulated drone through the room's episode loop, with the room's
    seed streams (seed key 0 when the condition has none) and the emulator drawing from a child of
    each env stream: with :meth:`EmulatorParams.ideal` the results equal the simulated room's.

    ``q_init`` (n_runs, 1080, n_actions): start Q-tables (non-zero rows count as visited);
    ``learn=False`` freezes them (validation flights). ``log_paths``: one MAVLink 2 tlog per run,
    telemetry at ``telemetry_hz``. ``camera``, ``width``, ``height``, ``fov_deg``: the clean camera
    when ``params.camera`` is off; ``thresholds`` and ``ties`` as in :func:`visrl.room.engine.train`.
    """
    check_int("n_runs", n_runs, min_value=1)
    check_int("seed", seed, min_value=0)
    condition = FLIGHT_CONDITION if condition is None else condition
    if not isinstance(condition, RoomCondition):
        raise ValueError(f"condition must be a visrl.room.engine.RoomCondition or None; got {condition!r}")
    names = [f.name for f in fields(RoomCondition)]
    unknown = sorted(set(changes) - set(names))
    if unknown:
        raise ValueError(f"fly() got unknown arguments {unknown}; condition fields are {names}")
    c = replace(condition, **changes)
    check_bool("learn", learn)
    check_range("telemetry_hz", telemetry_hz, 0.05, 50.0)
    check_choice("ties", ties, TIE_RULES)
    params = EmulatorParams() if params is None else params
    n_act = N_ACTIONS[c.actions]
    if log_paths is not None and len(log_paths) != n_runs:
        raise ValueError(f"log_paths must hold one path per run ({n_runs}); got {len(log_paths)}")
    if q_init is not None:
        q_init = np.asarray(q_init, dtype=float)
        if q_init.shape != (n_runs, N_STATES, n_act):
            raise ValueError(f"q_init must have shape ({n_runs}, {N_STATES}, {n_act}); got {q_init.shape}")
    key = 0 if c.seed_key is None else c.seed_key
    agent_ss, env_ss = run_streams(seed, n_runs, [key])
    vision = dict(camera=camera, width=width, height=height, fov_deg=fov_deg, thresholds=thresholds)
    drones = EmulatedDrones(c.task, noise_streams(env_ss), params, actions=c.actions, reward=c.reward, **vision)
    rec = FlightRecorder(drones, log_paths, record_steps=record_steps)
    hooks = rec if log_paths is not None or record_steps else None  # without them the loop stays compiled
    out = run_episodes(
        drones, [c], [key], n_runs, seed, streams=(agent_ss, env_ss), q_init=q_init, learn=learn, hooks=hooks, ties=ties
    )
    log = out.log
    frame = log.to_frame(task=c.task, actions=c.actions, start=c.start, **params.summary())
    frame["flight_s"] = drones.flight_log[:, : c.n_episodes, 0].ravel()
    frame["stale_frac"] = (drones.flight_log[:, : c.n_episodes, 1] / np.maximum(log.steps, 1)).ravel()
    written = []
    if log_paths is not None:
        written = write_flight_logs(rec.writers, rec.seg_rows, rec.ends, log.returns, drones.clock, telemetry_hz)
    steps_df = pd.concat(rec.step_rows, ignore_index=True) if rec.step_rows else None
    return FlightResult(frame=frame, q=out.q[:, :, :n_act].copy(), logs=written, steps=steps_df)


class _SteppedInPython(EmulatedDrones):
    """The same drones moved from Python (advance / begin at every step and start): the bench's reference."""

    def compiled_driver(self, n_slots: int, n_episodes: int):
        super().compiled_driver(n_slots, n_episodes)  # the checks and the flight log
        return None


def bench(quick: bool, smoke: bool = False) -> dict[str, float]:
    """``flight.*`` keys of ``python -m visrl.bench``: the flight condition on the default emulator, 50
    runs of 100 episodes (quick: 20 of 20, smoke: 2 of 3), the motion compiled (as :func:`fly`) and
    moved from Python; both must train the same Q-tables. ``flight.compile_seconds``: the process's
    first tiny flight."""
    t0 = time.perf_counter()
    fly(1, 0, FLIGHT_CONDITION, n_episodes=1)
    out = {"flight.compile_seconds": time.perf_counter() - t0}
    n_runs, n_episodes = (2, 3) if smoke else (20, 20) if quick else (50, 100)
    c = replace(FLIGHT_CONDITION, n_episodes=n_episodes, epsilon_every=max(n_episodes // 10, 1), seed_key=0)
    rates, tables = {}, {}
    for name, cls in (("compiled", EmulatedDrones), ("python", _SteppedInPython)):
        agent_ss, env_ss = run_streams(0, n_runs, [0])
        drones = cls(c.task, noise_streams(env_ss), EmulatorParams(), actions=c.actions)
        t0 = time.perf_counter()
        res = run_episodes(drones, [c], [0], n_runs, 0, streams=(agent_ss, env_ss))
        rates[name] = res.agent_steps / (time.perf_counter() - t0)
        tables[name] = res.q
    if not np.array_equal(tables["compiled"], tables["python"]):  # pragma: no cover - a kernel bug
        raise RuntimeError("flight bench: the compiled and the Python-stepped drones trained different Q-tables")
    out["flight.agent_steps_per_s"] = rates["compiled"]
    out["flight.python_stepped_steps_per_s"] = rates["python"]
    out["flight.ratio"] = rates["compiled"] / rates["python"]
    out["flight.bench_agent_steps"] = float(res.agent_steps)
    return out

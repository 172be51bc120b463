"""How one emulated drone moves and when it looks, compiled: the one implementation.

:class:`visrl.flight.drones.EmulatedDrones` keeps every drone's state in one float array
(columns ``S_*``) and calls :func:`advance_batch` / :func:`begin_batch` when stepped from Python;
:func:`drive` runs a whole emulated training compiled, over the stages of :mod:`visrl.room.loop`.
The parts and their parameters are :mod:`visrl.flight.params`.

Random numbers: each part that draws has its own sub-stream per drone (:data:`DRAW_PARTS`, one
key each, :func:`visrl.core.seeding.counter_uniform`), and event ``c`` (a step or an episode
start) reads numbers ``4c`` to ``4c + 3`` of it, so switching one part on or off never changes
another part's numbers (ablations compare like with like, variants with one seed stay paired).
Normals come from Box-Muller on two of them (:func:`visrl.room.rules.normal_pair`, the C
library's ``log1p``: numpy's vectorised ``log1p`` rounds its last bit differently on CPUs with
AVX-512, which would tie the numbers to the machine).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from visrl.core.seeding import counter_uniform
from visrl.room.loop import end_stage, learn_stage, select_stage, start_stage
from visrl.room.rules import FORWARD, HEADING_TURN, TURN_RAD, normal_pair, outwards
from visrl.scene.tasks import LOOK_AHEAD, N_HEADINGS, STEP, clip_to_fence, forward_one
from visrl.vision.cameras.raycast import raycast_batch

DRAW_PARTS = ("heading", "position", "yaw_drift", "timing", "start_pose", "frame_clock", "mocap")
"""The parts with a sub-stream (:class:`visrl.flight.params.EmulatorParams` fields); the last two
draw once per run (the frame clock's phase, the motion capture's frame), the others per event."""
D_HEADING, D_POSITION, D_YAW, D_TIMING, D_START, D_FRAME, D_MOCAP = range(len(DRAW_PARTS))
N_EVENT_PARTS, PER_EVENT = 5, 4
"""parts drawing per event, numbers each reads per event"""

# per-drone state (one row per drone)
S_E, S_CLOCK, S_PHASE, S_X, S_Y, S_STALE = 0, 1, 2, 3, 4, 5
"""heading error [rad], flight clock [s], frame-clock phase [s], position [m], stale frames this episode"""
S_SEG = 6
"""current segment, 7 columns: start time, motion duration, start x, y, psi, dx, dy"""
S_SEG_DPSI = 13
S_PREV = 14
"""previous segment (same 7 columns)"""
S_PREV_DPSI = 21
S_EP_START = 22
"""flight clock when the current episode's first state was read"""
S_MOCAP = 23
"""the motion capture frame's offset x, y [m] and rotation [rad] (the true pose from the measured)"""
N_STATE = 26

# outputs per drone of the last step / start
O_FX, O_FY, O_FPSI, O_FRATE, O_TFRAME, O_PSI, O_TIME, O_DURATION, O_AGE, O_STALE = range(10)
"""pose the state's frame was captured at (x, y, psi, yaw rate) and its capture time; actual
heading after the action; time the state was read; action + wait; frame age; stale (0/1)"""
N_OUT = 10

MotionParams = namedtuple(
    "MotionParams",
    "heading heading_sigma heading_accumulate position position_sigma yaw_drift drift_m drift_sigma tether"
    " tether_m frame_clock frame_hz latency stale timing forward_s turn_s settle_min settle_max"
    " forward_motion yaw_rate reset_s start start_sigma_m start_sigma_rad mocap",
)
"""The :class:`visrl.flight.params.EmulatorParams` as the floats the compiled code reads (flags 0/1)."""


def param_vector(p) -> MotionParams:
    fc, t, s = p.frame_clock, p.timing, p.start_pose
    values = (
        (p.heading.enabled, p.heading.sigma_rad, p.heading.accumulate, p.position.enabled, p.position.sigma_m),
        (p.yaw_drift.enabled, p.yaw_drift.drift_m, p.yaw_drift.sigma_m, p.tether.enabled, p.tether.drift_m),
        (fc.enabled, fc.frame_hz, fc.latency_s, p.stale_frames.enabled, t.enabled, t.forward_s, t.turn_s),
        (t.settle_min_s, t.settle_max_s, t.forward_motion_s, t.yaw_rate_rad_s, t.reset_s),
        (s.enabled, s.sigma_m, s.sigma_rad, p.mocap.enabled),
    )
    return MotionParams(*(float(v) for group in values for v in group))


@njit(cache=True)
def next_frame(phase, frame_hz, t):
    """Capture time of the first frame at or after t."""
    return phase + math.ceil((t - phase) * frame_hz - 1e-9) / frame_hz


@njit(cache=True)
def pose_at(st, t):
    """Pose (x, y, psi, yaw rate) of a drone (state row ``st``) at time t, on its current
    segment or, before that began, its previous one; linear during the motion, then held."""
    base, dpsi = S_SEG, st[S_SEG_DPSI]
    if t < st[S_SEG]:
        base, dpsi = S_PREV, st[S_PREV_DPSI]
    t0, m = st[base], st[base + 1]
    f = 1.0
    rate = 0.0
    if m > 0:
        f = min(max((t - t0) / m, 0.0), 1.0)
        if t >= t0 and t < t0 + m:
            rate = dpsi / m
    return st[base + 2] + f * st[base + 5], st[base + 3] + f * st[base + 6], st[base + 4] + f * dpsi, rate


@njit(cache=True)
def advance_one(st, h0, a, u, pv, fence, area, directions, out):
    """Fly action ``a`` (0..3) for one drone: state row ``st`` (updated in place), nominal
    heading ``h0``, its uniforms ``u`` (one row per part, ``D_*``). Writes the frame the new state
    is read from and the step's extras into ``out`` (``O_*``); returns (x, y, h, hit)."""
    z0, _ = normal_pair(u[D_HEADING, 0], u[D_HEADING, 1])
    z1, _ = normal_pair(u[D_YAW, 0], u[D_YAW, 1])
    z2, z3 = normal_pair(u[D_POSITION, 0], u[D_POSITION, 1])
    x0, y0, e0 = st[S_X], st[S_Y], st[S_E]
    psi0 = h0 * TURN_RAD + e0
    fwd = a == FORWARD
    turn_dir = 0 if fwd else HEADING_TURN[a]
    turning = turn_dir != 0
    # forward: along the actual heading (exactly the room's forward move when e == 0)
    dx0, dy0 = directions[h0, 0], directions[h0, 1]
    ce, se = math.cos(e0), math.sin(e0)
    dx, dy = dx0 * ce + dy0 * se, dy0 * ce - dx0 * se
    x1, y1, hit = forward_one(area, dx, dy, x0, y0, LOOK_AHEAD, STEP) if fwd else (x0, y0, False)
    moved = fwd and not hit
    # turns: the nominal heading steps; the actual one settles with an error
    h1 = (h0 + turn_dir) % N_HEADINGS if turning else h0
    e1 = e0
    if pv.heading != 0 and turning:
        err = pv.heading_sigma * z0
        # accumulated errors are wrapped: an offset kept small is an error, not a heading
        e1 = (e0 + err + math.pi) % (2 * math.pi) - math.pi if pv.heading_accumulate != 0 else err
    noisy = False
    xn, yn = x1, y1
    if pv.position != 0 and moved:
        xn, yn = xn + pv.position_sigma * z2, yn + pv.position_sigma * z3
        noisy = True
    if turning and (pv.yaw_drift != 0 or pv.tether != 0):
        d = (pv.drift_m + pv.drift_sigma * z1 if pv.yaw_drift != 0 else 0.0) + (pv.tether_m if pv.tether != 0 else 0.0)
        dx, dy = outwards(d, turn_dir, math.cos(psi0), math.sin(psi0))
        xn, yn = xn + dx, yn + dy
        noisy = True
    # timing: the action, then a settle time
    duration = pv.forward_s if fwd else pv.turn_s
    if pv.timing != 0:
        duration += pv.settle_min + (pv.settle_max - pv.settle_min) * u[D_TIMING, 0]
    t0 = st[S_CLOCK]
    if noisy:
        xn, yn = clip_to_fence(fence, area, x1, y1, xn, yn)
    psi1 = h1 * TURN_RAD + e1
    dpsi = turn_dir * TURN_RAD + (e1 - e0) if turning else 0.0
    # the pose moves for the 0.5 m move (none when blocked) or the turn at the slew rate, within the action
    motion = min((pv.forward_motion if moved else 0.0) if fwd else abs(dpsi) / pv.yaw_rate, duration)
    # segments: the one just flown becomes current, the old current becomes previous
    for c in range(8):
        st[S_PREV + c] = st[S_SEG + c]
    st[S_SEG], st[S_SEG + 1], st[S_SEG + 2], st[S_SEG + 3] = t0, motion, x0, y0
    st[S_SEG + 4], st[S_SEG + 5], st[S_SEG + 6], st[S_SEG_DPSI] = psi0, xn - x0, yn - y0, dpsi
    st[S_X], st[S_Y], st[S_E] = xn, yn, e1
    t_end = t0 + duration
    # which frame the state comes from
    if pv.frame_clock == 0:  # a frame whenever the agent asks (the simulation)
        t_frame = t_read = t_end
        fx, fy, fpsi, frate = xn, yn, psi1, 0.0
    elif pv.stale == 0:  # wait for a frame captured after the action ended
        t_frame = next_frame(st[S_PHASE], pv.frame_hz, t_end)
        t_read = t_frame + pv.latency
        fx, fy, fpsi, frate = xn, yn, psi1, 0.0
    else:  # the latest frame whose state is ready at t_end, captured during the action or before it
        t_frame = st[S_PHASE] + math.floor((t_end - pv.latency - st[S_PHASE]) * pv.frame_hz + 1e-9) / pv.frame_hz
        t_read = t_end
        fx, fy, fpsi, frate = pose_at(st, t_frame)
    if pv.mocap != 0:
        fx, fy, fpsi = true_pose(st, fence, area, fx, fy, fpsi)
    st[S_CLOCK] = t_read
    stale = t_frame < t0 + motion - 1e-9
    st[S_STALE] += 1.0 if stale else 0.0
    out[O_FX], out[O_FY], out[O_FPSI], out[O_FRATE], out[O_TFRAME] = fx, fy, fpsi, frate, t_frame
    out[O_PSI], out[O_TIME], out[O_DURATION] = psi1, t_read, t_read - t0
    out[O_AGE], out[O_STALE] = t_read - t_frame, 1.0 if stale else 0.0
    return xn, yn, h1, hit


@njit(cache=True)
def true_pose(st, fence, area, x, y, psi):
    """The pose in the room of a pose the motion capture measures (its frame offset and rotated),
    kept inside the geofence: the room's walls bound the real drone whatever its frame says."""
    dx, dy, rot = st[S_MOCAP], st[S_MOCAP + 1], st[S_MOCAP + 2]
    c, s = math.cos(rot), math.sin(rot)  # clockwise by rot, as compass headings turn
    xt, yt = clip_to_fence(fence, area, x, y, x * c + y * s + dx, y * c - x * s + dy)
    return xt, yt, psi + rot


@njit(cache=True)
def begin_one(st, x, y, h, u, pv, fence, area, out):
    """Put one drone at its start pose (x, y, h) after flying back, and take a fresh frame
    (``out``; a noisy camera's light is evaluated at ``out[O_TFRAME]``). Returns (x, y): the
    autopilot brings it back only so precisely (:class:`visrl.flight.params.StartPose`)."""
    e, x2, y2 = 0.0, x, y
    if pv.start != 0:
        z0, _ = normal_pair(u[D_START, 0], u[D_START, 1])
        z2, z3 = normal_pair(u[D_START, 2], u[D_START, 3])
        e = pv.start_sigma_rad * z0
        x2, y2 = clip_to_fence(fence, area, x, y, x + pv.start_sigma_m * z2, y + pv.start_sigma_m * z3)
    psi = h * TURN_RAD + e
    t_prev = st[S_CLOCK]
    t_back = t_prev + pv.reset_s
    # the fly-back is a segment ending at the start pose (flown at the new heading); then hold there
    st[S_PREV], st[S_PREV + 1], st[S_PREV + 2], st[S_PREV + 3] = t_prev, pv.reset_s, st[S_X], st[S_Y]
    st[S_PREV + 4], st[S_PREV + 5], st[S_PREV + 6], st[S_PREV_DPSI] = psi, x2 - st[S_X], y2 - st[S_Y], 0.0
    st[S_SEG], st[S_SEG + 1], st[S_SEG + 2], st[S_SEG + 3] = t_back, 0.0, x2, y2
    st[S_SEG + 4], st[S_SEG + 5], st[S_SEG + 6], st[S_SEG_DPSI] = psi, 0.0, 0.0, 0.0
    st[S_X], st[S_Y], st[S_E] = x2, y2, e
    t_read = t_back
    if pv.frame_clock != 0:  # the first state is a frame captured at the start pose
        t_read = next_frame(st[S_PHASE], pv.frame_hz, t_back) + pv.latency
    st[S_CLOCK] = st[S_EP_START] = t_read
    st[S_STALE] = 0.0
    fx, fy, fpsi = true_pose(st, fence, area, x2, y2, psi) if pv.mocap != 0 else (x2, y2, psi)
    out[O_FX], out[O_FY], out[O_FPSI], out[O_FRATE], out[O_TFRAME] = fx, fy, fpsi, 0.0, t_read
    out[O_PSI], out[O_TIME], out[O_DURATION], out[O_AGE], out[O_STALE] = psi, t_read, 0.0, 0.0, 0.0
    return x2, y2


Drones = namedtuple("Drones", "state h keys counters pv fence last flight_log")
"""The emulated drones as the compiled code reads them: state rows (``S_*``), nominal headings,
sub-stream keys (drone, ``D_*``) and events drawn, the parameter vector, the geofence, the last
frame and extras (``O_*``) and, per (drone, episode), flight time and stale frames."""


@njit(cache=True)
def _uniforms(dr, i, u):  # event c's numbers of drone i's parts that are on (the others' rows 0)
    c, pv = dr.counters[i], dr.pv
    on = (pv.heading, pv.position, pv.yaw_drift, pv.timing, pv.start)
    for p in range(N_EVENT_PARTS):
        for k in range(PER_EVENT):
            u[p, k] = counter_uniform(dr.keys[i, p], PER_EVENT * c + k) if on[p] != 0 else 0.0
    dr.counters[i] = c + 1


@njit(cache=True)
def advance_batch(dr, runs, actions, area, directions, x2, y2, h2, hit):
    """:func:`advance_one` for the listed drones (outputs in ``x2``, ``y2``, ``h2``, ``hit``)."""
    u = np.empty((N_EVENT_PARTS, PER_EVENT))
    for j in range(runs.shape[0]):
        i = runs[j]
        _uniforms(dr, i, u)
        out = advance_one(dr.state[i], dr.h[i], actions[j], u, dr.pv, dr.fence, area, directions, dr.last[i])
        x2[j], y2[j], h2[j], hit[j] = out
        dr.h[i] = h2[j]


@njit(cache=True)
def begin_batch(dr, runs, x, y, h, area):
    """:func:`begin_one` for the listed drones (the poses reached written back into ``x``, ``y``)."""
    u = np.empty((N_EVENT_PARTS, PER_EVENT))
    for j in range(runs.shape[0]):
        i = runs[j]
        _uniforms(dr, i, u)
        x[j], y[j] = begin_one(dr.state[i], x[j], y[j], h[j], u, dr.pv, dr.fence, area, dr.last[i])
        dr.h[i] = h[j]


@njit(cache=True)
def log_flights(dr, slots, episodes):
    """Flight time since the first state read and stale frames of the listed drones' episodes."""
    for j in range(slots.shape[0]):
        i, e = slots[j], episodes[j]
        dr.flight_log[i, e, 0] = dr.state[i, S_CLOCK] - dr.state[i, S_EP_START]
        dr.flight_log[i, e, 1] = dr.state[i, S_STALE]


@njit(cache=True)
def frame_counts(dr, slots, world, counts):
    """The ray caster's counts of the listed drones' last frames (the pose each was captured at)."""
    n = slots.shape[0]
    x, y, sn, cs = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for j in range(n):
        last = dr.last[slots[j]]
        x[j], y[j], sn[j], cs[j] = last[O_FX], last[O_FY], math.sin(last[O_FPSI]), math.cos(last[O_FPSI])
    raycast_batch(x, y, sn, cs, world.tables, counts)


@njit(cache=True)
def drive(sl, plan, table, st, world, lg, rc, dr):
    """:func:`visrl.room.loop.drive` with the emulated drones' motion (``dr``, :data:`Drones`)
    and the ray caster on their frames: the same stages, the whole training compiled."""
    R = sl.x.shape[0]
    while rc.pos[0] + 2 * R <= rc.rows.shape[0]:
        k = end_stage(sl, plan, table, st, rc)
        begin_batch(dr, st.ended[:k], st.x[:k], st.y[:k], st.h[:k], world.kin.area)
        frame_counts(dr, st.ended[:k], world, st.counts)
        start_stage(sl, plan, st, k, world, rc)
        n = select_stage(sl, plan, table, st)
        if n == 0:
            return True
        advance_batch(dr, st.runs[:n], st.a[:n], world.kin.area, world.kin.directions, st.x, st.y, st.h, st.hit)
        frame_counts(dr, st.runs[:n], world, st.counts)
        m = learn_stage(sl, plan, table, st, n, world, lg, rc)
        log_flights(dr, st.ended[:m], sl.ep[st.ended[:m]])
    return False

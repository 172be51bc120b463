"""The emulated drones: the room model with only how a drone moves and when it looks overridden
(the step rules, the encoder and the masks stay the room model's, so with
:meth:`visrl.flight.params.EmulatorParams.ideal` the drones reproduce the simulated room)."""

from __future__ import annotations

import math

import numpy as np

from visrl.core.seeding import child_seed, counter_uniform, make_rng, stream_key
from visrl.core.validation import check_choice, check_int
from visrl.flight import kinematics as kin
from visrl.flight.params import EmulatorParams
from visrl.room.model import RoomModel, make_room_camera
from visrl.room.rules import ACTION_SETS
from visrl.scene import tasks as room
from visrl.vision.cameras import KINDS
from visrl.vision.cameras.raycast import RaycastCamera
from visrl.vision.noisy_camera import NoisyCamera


class EmulatedDrones(RoomModel):
    """The room task flown by ``n`` emulated drones at once, one per run and ``noise_seeds`` stream
    (``camera``, ``width``, ``height``, ``fov_deg``: the clean camera when ``params.camera`` is off).

    :meth:`advance` and :meth:`begin` run the compiled functions of :mod:`visrl.flight.kinematics`,
    which the room loop also runs itself (:meth:`compiled_driver`). Per drone: nominal heading
    index ``h`` (what the agent believes it commanded), heading error ``e`` (actual heading
    ``h * 22.5 deg + e``), position, flight clock, frame clock phase, current and previous action
    segments (the pose at a frame's capture time). Steps add psi (actual heading), time (state
    read), duration (action + wait), frame_age (read minus capture time) and stale (captured
    before the motion ended).
    """

    def __init__(
        self,
        task,
        noise_seeds,
        params: EmulatorParams | None = None,
        *,
        actions="extended",
        reward="vision",
        camera="raycast",
        width=800,
        height=600,
        fov_deg=90.0,
        thresholds=None,
    ):
        task = room.get_task(task)
        self.params = EmulatorParams() if params is None else params
        if not isinstance(self.params, EmulatorParams):
            raise ValueError(f"params must be a visrl.flight.params.EmulatorParams; got {params!r}")
        check_choice("actions", actions, ACTION_SETS)  # reward: RoomModel checks it
        check_choice("camera", camera, KINDS)
        self.n = n = check_int("number of drones", len(noise_seeds), min_value=1)
        # one sub-stream per drawing part (kin.DRAW_PARTS), the camera's apart
        keys = np.array(
            [[stream_key(child_seed(ss, 0, p)) for p in range(len(kin.DRAW_PARTS))] for ss in noise_seeds],
            dtype=np.uint64,
        )
        cm = self.params.camera
        if cm.enabled:
            rngs = [make_rng(child_seed(ss, 1)) for ss in noise_seeds]  # each drone's camera noise
            cam = NoisyCamera(
                task, cm.camera_noise(), cm.rule, rngs, width=cm.width, height=cm.height, fov_deg=fov_deg, cache_mb=0
            )
        else:
            cam = make_room_camera(task, camera, width, height, fov_deg)
        super().__init__(task, cam, extended=actions == "extended", reward=reward, thresholds=thresholds)
        self.fence = self.task.fence(self.params.geofence_m)  # the flight area kept geofence_m from the walls
        # per drone a float state row (columns kin.S_*, read through the named views below), the
        # nominal heading index, the frame and extras of its last step or start (kin.O_*)
        self.motion = kin.Drones(
            np.zeros((n, kin.N_STATE)),
            np.zeros(n, dtype=np.int64),
            keys,
            np.zeros(n, dtype=np.int64),
            kin.param_vector(self.params),
            self.fence,
            np.zeros((n, kin.N_OUT)),
            np.zeros((n, 1, 2)),
        )
        self.state, self.h, self.last = self.motion.state, self.motion.h, self.motion.last
        self.e = self.state[:, kin.S_E]
        self.x = self.state[:, kin.S_X]
        self.y = self.state[:, kin.S_Y]
        self.clock = self.state[:, kin.S_CLOCK]
        self.seg = self.state[:, kin.S_SEG : kin.S_SEG + 7]  # t0, m, x0, y0, psi0, dx, dy
        self.seg_dpsi = self.state[:, kin.S_SEG_DPSI]
        self.prev = self.state[:, kin.S_PREV : kin.S_PREV + 7]
        self.prev_dpsi = self.state[:, kin.S_PREV_DPSI]
        self.state[:, kin.S_PHASE] = [
            counter_uniform(k, 0) / self.params.frame_clock.frame_hz for k in keys[:, kin.D_FRAME]
        ]
        m = self.params.mocap
        if m.enabled:  # one calibration error per run (session): offset x, y and rotation
            for i, k in enumerate(keys[:, kin.D_MOCAP]):
                zx, zy = kin.normal_pair(counter_uniform(k, 0), counter_uniform(k, 1))
                zr, _ = kin.normal_pair(counter_uniform(k, 2), counter_uniform(k, 3))
                self.state[i, kin.S_MOCAP : kin.S_MOCAP + 3] = m.offset_m * zx, m.offset_m * zy, m.rotation_rad * zr

    def psi(self):  # actual compass heading [rad]
        return self.h * kin.TURN_RAD + self.e

    def frame_counts(self, runs, rows) -> np.ndarray:  # of the frames in the drones' rows of `last`
        fx, fy, fpsi = rows[:, kin.O_FX], rows[:, kin.O_FY], rows[:, kin.O_FPSI]
        cm = self.params.camera
        if not cm.enabled:
            return np.asarray(self.camera.counts(fx, fy, heading_rad=fpsi))
        # the light changes over the day: extra illumination loss at time t
        light = [
            cm.light_amplitude * 0.5 * (1.0 - math.cos(2.0 * math.pi * float(tj) / cm.light_period_s))
            for tj in rows[:, kin.O_TFRAME]
        ]
        return self.camera.counts_at(runs, fx, fy, fpsi, rows[:, kin.O_FRATE], light)

    def compiled_driver(self, n_slots: int, n_episodes: int):
        """(kinematics.drive, motion) when the frames are the exact ray caster's, else None; (re)allocates
        the flight log (per drone and episode: flight time [s] from the first state read to its end, stale frames)."""
        if n_slots != self.n:  # the loop indexes the drones by slot
            raise ValueError(f"the model moves {self.n} drones; the loop needs one per slot ({n_slots})")
        self.motion = self.motion._replace(flight_log=np.zeros((self.n, max(1, n_episodes), 2)))
        in_kernel = not self.params.camera.enabled and isinstance(self.camera, RaycastCamera)
        return (kin.drive, self.motion) if in_kernel else None

    @property
    def flight_log(self) -> np.ndarray:
        return self.motion.flight_log

    def end_episodes(self, slots, episodes) -> None:
        kin.log_flights(self.motion, np.asarray(slots, dtype=np.int64), np.asarray(episodes, dtype=np.int64))

    def _extra(self, rows) -> dict:
        return {
            "psi": rows[:, kin.O_PSI].copy(),
            "time": rows[:, kin.O_TIME].copy(),
            "duration": rows[:, kin.O_DURATION].copy(),
            "frame_age": rows[:, kin.O_AGE].copy(),
            "stale": rows[:, kin.O_STALE] != 0,
        }

    def begin(self, runs, x, y, h):  # fly the drones back to their start poses, take a fresh frame
        runs = np.ascontiguousarray(runs, dtype=np.int64)
        n = runs.size
        x2, y2 = (np.array(np.broadcast_to(v, (n,)), dtype=np.float64) for v in (x, y))
        h = np.array(np.broadcast_to(h, (n,)), dtype=np.int64)
        kin.begin_batch(self.motion, runs, x2, y2, h, self.task.area)
        rows = self.last[runs]
        return x2, y2, h, self.frame_counts(runs, rows), {"psi": rows[:, kin.O_PSI], "time": rows[:, kin.O_TIME]}

    def advance(self, runs, x, y, h, actions):
        """Fly one action per listed drone (their poses are the drones' own: ``x``, ``y``, ``h`` unused)."""
        runs = np.ascontiguousarray(runs, dtype=np.int64)
        n = runs.size
        x2, y2, h2, hit = np.empty(n), np.empty(n), np.empty(n, dtype=np.int64), np.empty(n, dtype=bool)
        a = np.ascontiguousarray(actions, dtype=np.int64)
        kin.advance_batch(self.motion, runs, a, self.task.area, room.direction_table(), x2, y2, h2, hit)
        rows = self.last[runs]
        return x2, y2, h2, hit, self.frame_counts(runs, rows), self._extra(rows)

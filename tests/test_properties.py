"""Property-based tests (hypothesis): the flight-log reader, the vision encoder and the
environments' parameter checks take anything and answer with a result or a clear error.

- reader: any bytes (bare, or after a tlog record, a DataFlash binary FMT record or a text
  banner + FMT line, to reach every pymavlink reader), and damaged copies of the project's own
  logs, give a FlightLog whose frames come out or :class:`FlightLogError`, nothing else;
- encoder: an image of any shape and dtype gives a state or a ``ValueError``;
- environments: arbitrary values give a working env (reset + one step) or a ``ValueError``
  naming the parameter.
"""

from __future__ import annotations

import dataclasses
import math
import struct
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from fixtures.flightlogs import write_dataflash
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from visrl.flight import flightlog as fl
from visrl.flight.params import PARTS

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)

# -- the reader ------------------------------------------------------------------------------

_TEXT_HEAD = (
    b"ArduCopter V3.2.1 (36b405fb)\nFree RAM: 1331\nAPM 2\nFMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format,Columns\n"
)
_BIN_HEAD = b"\xa3\x95\x80" + struct.pack("<BB4s16s64s", 128, 89, b"FMT", b"BBnNZ", b"Type,Length,Name,Format,Columns")


def _tlog_head() -> bytes:
    from pymavlink.dialects.v20 import common as mavlink2

    class _Buf(list):
        def write(self, b):
            self.append(bytes(b))

    buf = _Buf()
    mav = mavlink2.MAVLink(buf, srcSystem=1, srcComponent=1)
    mav.send(mavlink2.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3))
    return struct.pack(">Q", 1_700_000_000_000_000) + b"".join(buf)


PREFIXES = [b"", _TEXT_HEAD, _BIN_HEAD, _tlog_head()]


def _frames_or_error(path: Path) -> str:
    try:
        log = fl.read_log(path, time_budget_s=10.0)
    except fl.FlightLogError:
        return "error"
    for frame in (log.trajectory, log.attitude, log.steps, log.episodes):
        try:
            assert isinstance(frame(), pd.DataFrame)
        except fl.FlightLogError:
            pass
    return "frames"


@SETTINGS
@given(
    prefix=st.sampled_from(PREFIXES),
    body=st.binary(max_size=4096),
    name=st.sampled_from(["x.tlog", "x.BIN", "x.log", "x"]),
)
def test_reader_takes_any_bytes(prefix, body, name):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / name
        path.write_bytes(prefix + body)
        event(_frames_or_error(path))


def _own_logs() -> dict[str, bytes]:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        w = fl.FlightLogWriter(tmp / "f.tlog")
        t = np.arange(0.0, 20.0, 0.5)
        w.telemetry(t, np.sin(t), np.cos(t), -1.0, 0.0, 0.0, 0.1 * t)
        for k in range(5):
            w.step(1.0 + 3 * k, k + 1, k % 3, 100 + k, -1.0)
        sim = write_dataflash(tmp / "f.log")
        text = sim.read_bytes()[:30_000]  # the head of the fixture: quicker, still every type
        binary = write_dataflash(tmp / "f.bin", "binary").read_bytes()[:15_000]
        return {"tlog": w.close().read_bytes(), "text": text, "binary": binary}


OWN = _own_logs()


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(data=st.data(), kind=st.sampled_from(sorted(OWN)))
def test_reader_takes_any_damage_to_a_real_log(data, kind):
    raw = bytearray(OWN[kind])
    cut = data.draw(st.integers(1, len(raw)), label="cut")
    raw = raw[:cut]
    flips = data.draw(
        st.lists(st.tuples(st.integers(0, len(raw) - 1), st.integers(1, 255)), max_size=20), label="flips"
    )
    for pos, x in flips:
        raw[pos] ^= x
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "damaged"
        path.write_bytes(bytes(raw))
        event(_frames_or_error(path))


# -- the encoder -----------------------------------------------------------------------------

_DTYPES = st.sampled_from(
    [np.uint8, np.int8, np.uint16, np.int32, np.int64, np.float16, np.float32, np.float64, np.bool_, np.complex64]
)


@SETTINGS
@given(
    image=st.one_of(
        hnp.arrays(dtype=_DTYPES, shape=hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=9)),
        hnp.arrays(
            dtype=np.uint8, shape=st.tuples(st.integers(0, 6), st.integers(0, 9), st.integers(1, 5))
        ),  # near-images
        hnp.arrays(
            dtype=np.uint8, shape=st.tuples(st.integers(1, 6), st.integers(3, 9), st.sampled_from([3, 4]))
        ),  # images
    ),
    rule=st.sampled_from(["rgb", "yuv"]),
)
def test_encoder_gives_a_state_or_value_error(image, rule):
    from visrl.vision.encoder import Thresholds, encode_state, third_counts

    thresholds = Thresholds.scaled(10, 10)
    try:
        state = encode_state(third_counts(image, rule), 0, 0, "one_goal", thresholds)
    except ValueError as exc:
        assert "image" in str(exc)
        event("ValueError")
        return
    event("state")
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] in (3, 4)
    assert state.shape == (6,) and np.issubdtype(state.dtype, np.integer)


@SETTINGS
@given(
    image=st.one_of(
        st.none(),
        st.integers(),
        st.floats(),
        st.text(max_size=5),
        st.lists(st.lists(st.integers(0, 255), max_size=4), max_size=4),
    )
)
def test_encoder_rejects_what_is_not_an_image(image):
    from visrl.vision.encoder import third_counts

    with pytest.raises(ValueError, match="image"):
        third_counts(image)


# -- the environments ------------------------------------------------------------------------

_JUNK = st.one_of(
    st.none(), st.integers(-5, 5), st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6), st.booleans()
)


def _choice(valid):
    return st.one_of(st.sampled_from(list(valid)), st.sampled_from(list(valid)), _JUNK)  # mostly valid


def _maybe():
    return st.integers(0, 3).map(lambda k: k == 0)  # set a field in one draw of four


def _assert_names_a_parameter(exc: ValueError, names) -> None:
    msg = str(exc)
    assert any(n in msg for n in names), f"ValueError does not name a parameter: {msg}"


def _grid_fields():
    from visrl.gridworld import world as gw

    cell = st.one_of(
        st.tuples(st.integers(1, 9), st.integers(1, 9)), st.tuples(st.integers(-1, 12), st.integers(-1, 12))
    )
    return {
        "size": st.one_of(st.integers(-2, 12), st.integers(5, 12), _JUNK),
        "goals": st.one_of(st.tuples(cell, cell), st.lists(cell, max_size=3).map(tuple)),
        "task": _choice(gw.TASKS),
        "objects": st.lists(cell, max_size=3).map(tuple),
        "show_base": st.one_of(st.booleans(), _JUNK),
        "wall_detection": st.one_of(st.booleans(), _JUNK),
        "layout": _choice(gw.VISION_LAYOUTS),
        "actions": _choice(gw.ACTION_SETS),
        "state": _choice(getattr(gw, "STATE_KINDS", ("vision", "absolute"))),
        "reward": _choice(tuple(getattr(gw, "REWARD_SCHEMES", ("vision", "absolute"))) + (None,)),
        "start": _choice(gw.START_MODES),
        "max_steps": st.one_of(st.integers(-2, 50), _JUNK),
        "step_reward": st.one_of(st.floats(-2, 2), _JUNK),
        "wall_reward": st.one_of(st.floats(-2, 2), _JUNK),
        "goal_reward": st.one_of(st.floats(-2, 2), _JUNK),
    }


@SETTINGS
@given(data=st.data())
def test_gridworld_params_give_an_env_or_name_the_parameter(data):
    from visrl.gridworld.world import GridWorldEnv, GridWorldParams

    fields = _grid_fields()
    chosen = {k: data.draw(v, label=k) for k, v in fields.items() if data.draw(_maybe(), label=f"set {k}")}
    try:
        env = GridWorldEnv(GridWorldParams(**chosen))
    except ValueError as exc:
        _assert_names_a_parameter(exc, list(fields))
        event("ValueError")
        return
    event("env")
    obs, info = env.reset(seed=0)
    env.step(0)
    assert env.observation_space.contains(obs)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(data=st.data())
def test_room_env_params_give_an_env_or_name_the_parameter(data):
    from visrl.room import env as room_env
    from visrl.room import rules
    from visrl.scene.tasks import TASK_NAMES

    fields = {
        "task": _choice(TASK_NAMES),
        "actions": _choice(rules.ACTION_SETS),
        "start": _choice(rules.START_MODES),
        "camera": st.one_of(st.just("raycast"), _JUNK),  # the pybullet camera is slow to start; its own tests cover it
        "reward": _choice(rules.REWARDS),
        "width": st.one_of(st.integers(-1, 48), st.integers(3, 48), _JUNK),
        "height": st.one_of(st.integers(-1, 36), st.integers(1, 36), _JUNK),
        "fov_deg": st.one_of(st.floats(-10, 200), st.floats(10, 170), _JUNK),
        "max_steps": st.one_of(st.integers(-1, 20), _JUNK),
    }
    chosen = {k: data.draw(v, label=k) for k, v in fields.items() if data.draw(_maybe(), label=f"set {k}")}
    chosen.setdefault("width", 32)
    chosen.setdefault("height", 24)
    try:
        env = room_env.RoomEnv(**chosen)
    except ValueError as exc:
        _assert_names_a_parameter(exc, list(fields))
        event("ValueError")
        return
    event("env")
    obs, info = env.reset(seed=0)
    env.step(int(np.flatnonzero(info["action_mask"])[0]))
    assert obs.shape == (6,) and not math.isnan(float(obs.sum()))


# -- the emulated drones: the loop's compiled motion is the Python-stepped model's


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(
    parts=st.fixed_dictionaries({name: st.booleans() for name in PARTS if name != "camera"}),
    accumulate=st.booleans(),
    task=st.sampled_from(["one_goal", "two_goal", "corridor"]),
    actions=st.sampled_from(["primitive", "extended"]),
    seed=st.integers(0, 2**16),
)
def test_compiled_and_python_stepped_drones_fly_the_same(parts, accumulate, task, actions, seed):
    from visrl.flight import emulator as em
    from visrl.flight.params import EmulatorParams
    from visrl.room.engine import RoomCondition
    from visrl.room.loop import run_episodes, run_streams

    params = EmulatorParams().with_parts(**parts)
    params = dataclasses.replace(params, heading=dataclasses.replace(params.heading, accumulate=accumulate))
    c = RoomCondition(task=task, actions=actions, start="random", n_episodes=4, max_steps=60, seed_key=1)
    out = {}
    for name, cls in (("compiled", em.EmulatedDrones), ("python", em._SteppedInPython)):
        agent_ss, env_ss = run_streams(seed, 3, [1])
        drones = cls(c.task, em.noise_streams(env_ss), params, actions=c.actions, width=120, height=90)
        res = run_episodes(drones, [c], [1], 3, seed, streams=(agent_ss, env_ss))
        out[name] = (res.q, res.log.steps, drones.state.copy(), drones.h.copy())
    for a, b in zip(out["compiled"], out["python"]):
        assert np.array_equal(a, b)

"""Generate the emulated flight-test logs that notebook 06 analyses by default (``data/flights/``).

    python -m visrl.flight.flights                 # writes data/flights/ (about 4 MB, a few seconds)
    python -m visrl.flight.flights --check         # regenerates in a temp folder, compares hashes

One MAVLink 2 tlog per flight (thesis §7): ``train_run{0..4}.tlog``, experiment (a), learning in
emulated flight (5 runs of :data:`visrl.flight.emulator.FLIGHT_CONDITION` on the default
emulator); ``val_ep{060,...,300}.tlog``, experiment (b), transfer: the Q-tables of a simulated
training after 60, 120, ..., 300 episodes, each flown for 10 episodes with the training's epsilon
at the checkpoint (:data:`VALIDATION_POLICIES`); and
``manifest.json`` (command, parameters, version, per file its size, SHA-256 and episodes).
Seeded, with a fixed start time in the logs: the same command gives the same bytes.

Also notebook 06's studies and the readers of the agent's records. The flights use the extended
action set (a reconstruction): with primitive actions the first episodes from the fixed start take
about 1,500 steps, more than a battery-powered drone could fly.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from visrl import __version__
from visrl.core.io import atomic_write
from visrl.core.progress import progress_bar
from visrl.core.validation import check_choice, check_int
from visrl.flight.emulator import fly
from visrl.flight.flightlog import FlightLog, read_log
from visrl.flight.params import CameraModel, EmulatorParams
from visrl.room.engine import RoomCondition, train
from visrl.vision.noise import CameraNoise, preset

CHECKPOINTS = (60, 120, 180, 240, 300)
FLIGHT_TASK = dict(task="one_goal", actions="extended", start="fixed")
N_TRAIN_RUNS = 5
N_TRAIN_EPISODES = 100
N_VALIDATION_EPISODES = 10
TELEMETRY_HZ = 1.0
VALIDATION_POLICIES = ("checkpoint_epsilon", "greedy")
"""How a validation flight picks actions (docs/method.md §10.3): with the simulated training's
epsilon at the checkpoint (the default: thesis ch. 2 §V.B, "the random actions picked by the
policy are different between the simulated agent and the real life agent"), or fully greedy
(epsilon 1, the earlier reading)."""


def default_dir() -> Path:
    return Path(__file__).resolve().parents[2] / "data" / "flights"


def transfer_condition() -> RoomCondition:  # the simulated training whose Q-tables fly
    return RoomCondition(n_episodes=max(CHECKPOINTS), **FLIGHT_TASK)


def checkpoint_epsilon(checkpoint: int) -> float:  # of its last episode before saving
    return float(transfer_condition().epsilons()[int(checkpoint) - 1])


def _simulated(n_runs: int, seed: int):
    """(result, {checkpoint: Q-tables (n_runs, 1080, 4)}) of the simulated training of the flight task."""
    res = train([transfer_condition()], n_runs=n_runs, seed=seed, snapshot_episodes=CHECKPOINTS)
    snaps = next(iter(res.snapshots.values()))
    return res, {int(e): snaps[e] for e in CHECKPOINTS}


def _learning_flights(n_runs: int, seed: int, n_episodes: int = N_TRAIN_EPISODES, **options):
    """Experiment (a)'s flights: the flight condition for ``n_episodes`` (epsilon raised every tenth), seed key 0."""
    return fly(n_runs, seed, n_episodes=n_episodes, epsilon_every=max(1, n_episodes // 10), seed_key=0, **options)


def fly_validation(
    q: np.ndarray,
    checkpoint: int,
    seed: int = 0,
    params: EmulatorParams | None = None,
    n_episodes: int = N_VALIDATION_EPISODES,
    log_paths=None,
    policy: str = "checkpoint_epsilon",
):
    """Frozen-Q flights of the Q-tables ``q`` (n, 1080, 4) saved at ``checkpoint`` of :func:`transfer_condition`."""
    check_choice("policy", policy, VALIDATION_POLICIES)
    eps = checkpoint_epsilon(checkpoint) if policy == "checkpoint_epsilon" else 1.0
    frozen = dict(
        n_episodes=n_episodes, q_init=q, learn=False, epsilon_start=eps, epsilon_step=0.0, seed_key=int(checkpoint)
    )
    return fly(q.shape[0], seed, params=params, log_paths=log_paths, telemetry_hz=TELEMETRY_HZ, **frozen, **FLIGHT_TASK)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def generate(out_dir: str | Path | None = None, seed: int = 0) -> dict:  # every log and the manifest
    check_int("seed", seed, min_value=0)
    out = default_dir() if out_dir is None else Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    train_paths = [out / f"train_run{i}.tlog" for i in range(N_TRAIN_RUNS)]
    res = _learning_flights(N_TRAIN_RUNS, seed, log_paths=train_paths, telemetry_hz=TELEMETRY_HZ)
    files = {
        p.name: {"experiment": "a", "run": i, "episodes": N_TRAIN_EPISODES, "agent_steps": int(steps)}
        for i, (p, steps) in enumerate(zip(train_paths, res.frame.groupby("run")["steps"].sum()))
    }
    for e, q in _simulated(1, seed)[1].items():
        name = f"val_ep{e:03d}.tlog"
        r = fly_validation(q, e, seed, log_paths=[out / name])
        files[name] = dict(
            experiment="b", checkpoint=e, episodes=N_VALIDATION_EPISODES, agent_steps=int(r.frame["steps"].sum())
        )
    for name, info in files.items():
        info.update(bytes=(out / name).stat().st_size, sha256=_sha256(out / name))
    manifest = {
        "command": f"python -m visrl.flight.flights --seed {seed}",
        "visrl_version": __version__,
        "seed": seed,
        "flight_task": FLIGHT_TASK,
        "telemetry_hz": TELEMETRY_HZ,
        "emulator": "visrl.flight.params.EmulatorParams() defaults",
        "checkpoints": list(CHECKPOINTS),
        "total_bytes": int(sum(f["bytes"] for f in files.values())),
        "files": files,
    }
    atomic_write(out / "manifest.json", json.dumps(manifest, indent=2) + "\n")
    return manifest


def episodes_from_logs(logs) -> pd.DataFrame:
    """Per episode of the logs (each a :class:`FlightLog` or its path): run (index), episode (0-based), steps,
    return, success, flight_s (first to last agent record), file."""
    frames = []
    for run, log in enumerate(logs):
        if not isinstance(log, FlightLog):
            log = read_log(log, types={"NAMED_VALUE_INT", "NAMED_VALUE_FLOAT", "STATUSTEXT"})
        ep = log.episodes()
        if "success" not in ep.columns:  # a log without the end-of-episode STATUSTEXT
            ep["success"] = np.nan
        st = log.steps()
        span = st.groupby("episode")["time"].agg(["min", "max"])
        ep = ep.assign(
            run=run,
            file=Path(log.path).name,
            flight_s=(ep["episode"].map(span["max"]) - ep["episode"].map(span["min"])).to_numpy(),
        )
        ep["episode"] = ep["episode"] - ep["episode"].min()
        frames.append(ep)
    return pd.concat(frames, ignore_index=True)


def trajectory_by_episode(log) -> pd.DataFrame:
    """A log's (a :class:`FlightLog` or its path) trajectory with each sample's episode (samples between episodes
    dropped), room_x = east, room_y = north and t from the log's first sample."""
    log = log if isinstance(log, FlightLog) else read_log(log)
    traj = log.trajectory()
    ep = log.episodes().reindex(columns=["episode", "start", "end"])  # start, end NaN without STATUSTEXT
    t = traj["time"].to_numpy()
    episode = np.full(t.size, -1)
    for e, a, b in ep.itertuples(index=False):
        if np.isfinite(a) and np.isfinite(b):
            episode[(t >= a) & (t <= b)] = e
    out = traj.assign(episode=episode, room_x=traj["y"], room_y=traj["x"], t=t - t[0])
    return out[out["episode"] >= 0].reset_index(drop=True)


def simulated_training(n_runs: int, seed: int = 0, n_episodes: int = N_TRAIN_EPISODES, **cond) -> pd.DataFrame:
    c = RoomCondition(n_episodes=n_episodes, **{**FLIGHT_TASK, **cond})
    return train([c], n_runs=n_runs, seed=seed).frame.assign(variant="simulation")


VARIANTS = {
    "simulation": EmulatorParams.ideal(),
    "emulated flight": EmulatorParams(),
    "no delay": EmulatorParams().with_parts(frame_clock=False),
    "delay + wait fix": EmulatorParams().with_parts(stale_frames=False),
    "delay only": EmulatorParams.ideal().with_parts(frame_clock=True, stale_frames=True, timing=True),
}
"""Experiment (a) and the ablations (c); "no delay": the motion noise, a frame taken at the action's end."""


MOTION_VARIANTS = {
    "heading error only": EmulatorParams.ideal().with_parts(heading=True),
    "position error only": EmulatorParams.ideal().with_parts(position=True),
    "yaw drift only": EmulatorParams.ideal().with_parts(yaw_drift=True),
}
"""One motion-noise part at a time (no delay): which part moves the step counts."""


def camera_variants(strength: float = 0.5) -> dict[str, EmulatorParams]:
    """The default emulated flight through the pybullet camera and the YUV rule, with a perfect camera
    model and with the noise preset at ``strength``."""
    base = EmulatorParams()
    return {
        "clean camera": replace(base, camera=CameraModel(enabled=True, noise=CameraNoise())),
        "noisy camera": replace(base, camera=CameraModel(enabled=True, noise=preset(strength))),
    }


def variant_study(n_runs: int, seed: int = 0, variants=None, n_episodes: int = N_TRAIN_EPISODES) -> pd.DataFrame:
    """``n_runs`` runs of every variant with the same seeds, paired by run (the draws do not depend on the parts)."""
    variants = VARIANTS if variants is None else variants
    frames = []
    bar = progress_bar(len(variants), "emulated flights", "variants")
    for name, params in variants.items():
        bar.update(1)
        frames.append(_learning_flights(n_runs, seed, n_episodes, params=params).frame.assign(variant=name))
    bar.close()
    return pd.concat(frames, ignore_index=True)


def transfer_study(
    n_sim_runs: int,
    seed: int = 0,
    n_flights: int = N_VALIDATION_EPISODES,
    params: EmulatorParams | None = None,
) -> pd.DataFrame:
    """Experiment (b) at scale: Q-tables of ``n_sim_runs`` simulated trainings, each flown ``n_flights``
    episodes with each of :data:`VALIDATION_POLICIES` on the emulated drone and in simulation (same
    seeds), and the training's own :data:`N_VALIDATION_EPISODES` episodes before each checkpoint (the
    thesis' "10 episodes from the corresponding training region"). Rows: policy, checkpoint, run,
    flight, steps, success, where."""
    res, snaps = _simulated(n_sim_runs, seed)
    emulated = EmulatorParams() if params is None else params
    rows = []
    bar = progress_bar(len(CHECKPOINTS) * len(VALIDATION_POLICIES), "transfer flights", "checkpoints")
    for policy in VALIDATION_POLICIES:
        for e in CHECKPOINTS:
            bar.update(1)
            fly_e = dict(n_episodes=n_flights, policy=policy)
            for where, frame in (
                ("emulated", fly_validation(snaps[e], e, seed, params=emulated, **fly_e).frame),
                ("simulated", fly_validation(snaps[e], e, seed, params=EmulatorParams.ideal(), **fly_e).frame),
                ("training", res.frame[(res.frame.episode >= e - N_VALIDATION_EPISODES) & (res.frame.episode < e)]),
            ):
                rows.append(
                    frame[["run", "episode", "steps", "success"]]
                    .rename(columns={"episode": "flight"})
                    .assign(policy=policy, checkpoint=e, where=where)
                )
    bar.close()
    return pd.concat(rows, ignore_index=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m visrl.flight.flights", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=None, help="output folder (default: data/flights in the project)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--check", action="store_true", help="regenerate in a temp folder and compare with --out")
    args = parser.parse_args(argv)
    out = default_dir() if args.out is None else Path(args.out)
    if args.check:  # every file, the manifest included, byte for byte
        with tempfile.TemporaryDirectory() as tmp:
            names = [*generate(tmp, args.seed)["files"], "manifest.json"]
            bad = [n for n in names if not (out / n).is_file() or _sha256(out / n) != _sha256(Path(tmp) / n)]
        print(f"differ: {bad}" if bad else f"{len(names)} files identical to {out}")
        return 1 if bad else 0
    manifest = generate(out, args.seed)
    print(f"wrote {len(manifest['files'])} logs to {out} ({manifest['total_bytes'] / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

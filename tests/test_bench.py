"""The benchmark command runs and reports its keys (speed itself is never asserted here)."""

import json
import subprocess
import sys

import pytest

from visrl import bench


def test_bench_json_is_one_flat_object_on_stdout():
    proc = subprocess.run(
        [sys.executable, "-m", "visrl.bench", "--quick", "--json"], capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)  # nothing else on stdout (pybullet's banner goes to stderr)
    for key in (
        "gridworld.batched_steps_per_s",
        "gridworld.reference_steps_per_s",
        "gridworld.ratio",
        "camera.raycast_vs_pybullet_800x600",
        "room.agent_steps_per_s",
        "flight.agent_steps_per_s",
        "flight.ratio",
        "noisy_camera.chain_rgb_fps",
    ):
        assert data[key] > 0, key
    assert {k.split(".")[0] for k in data} == {"meta", *bench.SECTIONS}
    assert all(not isinstance(v, (dict, list)) for v in data.values())


def test_bench_rejects_unknown_section(capsys):
    with pytest.raises(SystemExit) as exc:
        bench.main(["--only", "nope"])
    assert exc.value.code == 2
    assert "--only must name sections from" in capsys.readouterr().err

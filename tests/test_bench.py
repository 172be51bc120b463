"""The benchmark command runs and reports its keys (speed itself is never asserted here).

In-process, at ``--smoke``: every ``--quick`` key's code at the smallest workload (the command
itself, in a process of its own, is where speed is measured).
"""

import json
import math
import os

import pytest

from visrl import bench


def test_bench_json_is_one_flat_object_on_stdout(capfd):
    assert bench.main(["--smoke", "--json"]) == 0
    data = json.loads(capfd.readouterr().out)  # nothing else on stdout
    for key in (
        "gridworld.batched_steps_per_s",
        "gridworld.reference_steps_per_s",
        "gridworld.ratio",
        "gridworld.compile_s",
        "camera.raycast_vs_pybullet_800x600",
        "room.agent_steps_per_s",
        "room.two_core_speedup",
        "flight.agent_steps_per_s",
        "flight.ratio",
        "noisy_camera.chain_rgb_fps",
        "dask.speedup_2_workers",
    ):
        assert data[key] > 0, key
    assert data["gridworld.reference_identical"] == data["dask.frames_identical"] == 1.0
    assert data["meta.quick"] == data["meta.smoke"] == 1
    assert {k.split(".")[0] for k in data} == {"meta", *bench.SECTIONS}
    assert all(not isinstance(v, (dict, list)) for v in data.values())
    measured = {k: v for k, v in data.items() if not k.startswith("meta.")}
    assert all(isinstance(v, (int, float)) and math.isfinite(v) for v in measured.values()), measured


def test_json_mode_sends_what_c_code_prints_to_stderr(capfd):
    """pybullet's C code prints its build time to file descriptor 1 on import (in this process it
    may be imported already, so the test writes there itself)."""
    with bench._stdout_to_stderr():
        os.write(1, b"pybullet build time: today\n")
    out, err = capfd.readouterr()
    assert out == "" and err == "pybullet build time: today\n"


def test_bench_text_output_of_one_section(capfd):
    assert bench.main(["--smoke", "--only", " noisy_camera,"]) == 0
    lines = capfd.readouterr().out.splitlines()
    assert lines and all(line.startswith("noisy_camera.") for line in lines)
    assert any(
        line.split()[0] == "noisy_camera.chain_yuv_fps" and float(line.split()[1].replace(",", "")) > 0
        for line in lines
    )


def test_bench_rejects_unknown_section(capsys):
    with pytest.raises(SystemExit) as exc:
        bench.main(["--only", "nope"])
    assert exc.value.code == 2
    assert "--only must name sections from" in capsys.readouterr().err

"""The benchmark command runs and reports its keys (speed itself is never asserted here)."""

import json
import subprocess
import sys

import pytest

from visrl import bench


def test_bench_json_is_one_flat_object_on_stdout():
    proc = subprocess.run([sys.executable, "-m", "visrl.bench", "--quick", "--json", "--only", "camera"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)  # nothing else on stdout (pybullet's banner goes to stderr)
    assert data["camera.raycast_vs_pybullet_800x600"] > 0
    assert all(not isinstance(v, (dict, list)) for v in data.values())


def test_bench_rejects_unknown_section(capsys):
    with pytest.raises(SystemExit) as exc:
        bench.main(["--only", "nope"])
    assert exc.value.code == 2
    assert "--only must name sections from" in capsys.readouterr().err

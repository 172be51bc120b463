"""The compiled kernels' disk cache is keyed by the package's source (visrl.core.compiled)."""

import importlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from filelock import FileLock
from numba.core import config, types

from visrl.core import compiled


def test_the_kernels_cache_in_the_folder_of_this_source():
    from visrl.room.loop import drive

    key = compiled.source_fingerprint()[:16]
    folder = Path(config.CACHE_DIR)
    assert folder.name.endswith(key)
    # the room loop calls compiled functions of other modules, which numba's own check would miss
    assert Path(drive._cache._cache_path).is_relative_to(folder)


def test_numba_cache_dir_is_respected_and_other_sources_folders_are_removed(tmp_path, monkeypatch):
    monkeypatch.setattr(config, "CACHE_DIR", config.CACHE_DIR)  # restored after the test
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    stale = tmp_path / "visrl-0123456789abcdef"
    (stale / "room").mkdir(parents=True)
    keep = tmp_path / "other-project"
    keep.mkdir()
    folder = compiled.use_source_keyed_cache()
    assert folder == tmp_path / f"visrl-{compiled.source_fingerprint()[:16]}"
    assert config.CACHE_DIR == str(folder)
    assert not stale.exists() and keep.exists()


KERNEL = "from numba import njit\n\n\n@njit(cache=True)\ndef plus_one(x):\n    return x + 1.0\n"
WAITER = """import json
from visrl.core import compiled
import lock_kernel
print("waiting", flush=True)
compiled.load_or_compile(lock_kernel.plus_one, 1.0)
stats = lock_kernel.plus_one.stats
print(json.dumps([sum(stats.cache_hits.values()), sum(stats.cache_misses.values()), lock_kernel.plus_one(1.0)]))
"""


def test_a_process_waits_for_the_compiling_one_and_loads_its_kernel(tmp_path, monkeypatch):
    """While one process holds a kernel's lock (compiling it), another's ``load_or_compile`` waits,
    then loads the saved machine code instead of compiling it a second time."""
    (tmp_path / "lock_kernel.py").write_text(KERNEL)
    (tmp_path / "waiter.py").write_text(WAITER)
    folder = tmp_path / "cache" / f"visrl-{compiled.source_fingerprint()[:16]}"  # the waiter's cache_folder()
    folder.mkdir(parents=True)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": os.pathsep.join(sys.path)}
    monkeypatch.setattr(config, "CACHE_DIR", str(folder))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "lock_kernel", raising=False)
    with FileLock(folder / "lock_kernel.plus_one.lock"):  # this process is the one compiling
        waiter = subprocess.Popen(
            [sys.executable, str(tmp_path / "waiter.py")], cwd=tmp_path, env=env, stdout=subprocess.PIPE, text=True
        )
        assert waiter.stdout.readline().strip() == "waiting"
        time.sleep(1.0)  # without the lock the waiter would compile for itself meanwhile (a cache miss)
        kernel = importlib.import_module("lock_kernel")  # decorated now: it caches in ``folder``
        kernel.plus_one.compile((types.float64,))
        assert sum(kernel.plus_one.stats.cache_misses.values()) == 1
    out, _ = waiter.communicate(timeout=120)
    assert waiter.returncode == 0
    assert json.loads(out) == [1, 0, 2.0]  # loaded (one cache hit), never compiled
    sys.modules.pop("lock_kernel", None)


def test_warm_readies_the_three_training_loops(capsys):
    """``python -m visrl.warm`` (the root conftest starts it beside the workers) leaves each loop
    compiled or loaded in its process, and says so for each."""
    from visrl import warm
    from visrl.flight import kinematics
    from visrl.gridworld import engine
    from visrl.room import loop

    assert warm.main() == 0
    said = [line.split(" loop ready in ")[0] for line in capsys.readouterr().err.splitlines()]
    assert said == ["room", "emulated drones", "gridworld"]
    assert loop.drive.overloads and kinematics.drive.overloads and engine._train_runs.overloads

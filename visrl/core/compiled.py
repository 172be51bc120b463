"""Where numba keeps the compiled kernels: a disk cache keyed by the package's source.

numba's ``cache=True`` checks only the file defining a cached function, so a kernel calling compiled functions of
other modules (the room loop calls the step rules, the learner, the ray caster) would load old machine code after one
of those changed and silently run the old rules. Keying the folder by a hash of every source file
(:func:`source_fingerprint`, also the result cache's) recompiles everything once after any change.

numba's cache has no lock: processes starting together (test workers, notebook kernels, Dask workers)
each compile the same loop, tens of seconds apiece. :func:`load_or_compile` makes one of them compile
it while the others wait and load its machine code."""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import shutil
from pathlib import Path

from filelock import FileLock
from numba.core import config

PACKAGE = Path(__file__).resolve().parents[1]


@functools.lru_cache(maxsize=1)
def source_fingerprint() -> str:
    """SHA-256 of every ``.py`` file of the package (path and content), computed once."""
    h = hashlib.sha256()
    for path in sorted(PACKAGE.rglob("*.py")):
        h.update(str(path.relative_to(PACKAGE)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _writable(folder: Path) -> bool:
    with contextlib.suppress(OSError):
        folder.mkdir(parents=True, exist_ok=True)
    return os.access(folder, os.W_OK)  # False also on a read-only file system (EROFS)


def cache_folder() -> Path:
    """``visrl/__pycache__/numba-<hash>`` (``~/.cache/visrl/`` if read-only; ``$NUMBA_CACHE_DIR/visrl-<hash>`` if set)."""
    key = source_fingerprint()[:16]
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        return Path(user) / f"visrl-{key}"
    here = PACKAGE / "__pycache__" / f"numba-{key}"
    return here if _writable(here.parent) else Path.home() / ".cache" / "visrl" / f"numba-{key}"


def use_source_keyed_cache() -> Path:
    """Point numba's cache at :func:`cache_folder` (``visrl/__init__`` calls it first); remove other sources' folders."""
    folder = cache_folder()
    config.CACHE_DIR = str(folder)
    prefix = folder.name.rsplit("-", 1)[0] + "-"
    with contextlib.suppress(OSError):
        for old in folder.parent.glob(prefix + "*"):
            if old != folder and old.is_dir():
                shutil.rmtree(old, ignore_errors=True)  # stale: compiled from other sources
    return folder


def load_or_compile(kernel, *args) -> None:
    """Have the numba dispatcher ``kernel`` ready for ``args`` before its first call in this process:
    loaded from the disk cache, or compiled and saved there by one process at a time (a file lock per
    kernel in the cache folder), so a process that finds another compiling it waits and loads the
    result. (Later calls with other argument types compile as numba does, without the lock.)"""
    if kernel.overloads:  # ready in this process (typing the arguments costs ~3 ms: a call's worth)
        return
    sig = tuple(kernel.typeof_pyval(a) for a in args)
    folder = Path(config.CACHE_DIR)
    folder.mkdir(parents=True, exist_ok=True)
    with FileLock(folder / f"{kernel.py_func.__module__}.{kernel.__name__}.lock"):
        kernel.compile(sig)

"""Where numba keeps the compiled kernels: a disk cache keyed by the package's source.

numba's disk cache (``cache=True``) checks only the file that defines a cached function. A
kernel that calls compiled functions of other modules -- the room loop calls the step rules,
the learner, the ray caster and the emulator's kinematics -- would therefore load its old
machine code after one of those files changed, and silently run the old rules. Keying the
cache folder by a hash of every source file of the package (:func:`source_fingerprint`, the
same hash the result cache uses) makes any change recompile everything once; later processes
(notebook kernels, test workers) load the kernels from that folder.

:func:`use_source_keyed_cache` runs when ``visrl`` is imported, before any kernel module: the
folder is ``visrl/__pycache__/numba-<hash>`` (or, if the package folder is read-only,
``~/.cache/visrl/numba-<hash>``; with ``NUMBA_CACHE_DIR`` set, ``<that>/visrl-<hash>``), and
folders of other hashes next to it are removed.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import shutil
from pathlib import Path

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
        probe = folder / f".probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
        return True
    return False


def cache_folder() -> Path:
    """The kernel cache folder for the current source (see the module docstring)."""
    key = source_fingerprint()[:16]
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        return Path(user) / f"visrl-{key}"
    here = PACKAGE / "__pycache__" / f"numba-{key}"
    return here if _writable(here.parent) else Path.home() / ".cache" / "visrl" / f"numba-{key}"


def use_source_keyed_cache() -> Path:
    """Point numba's cache at :func:`cache_folder` (numba reads ``CACHE_DIR`` when a cached kernel
    is defined, so before any is) and remove the folders of other source versions beside it."""
    folder = cache_folder()
    config.CACHE_DIR = str(folder)
    prefix = folder.name.rsplit("-", 1)[0] + "-"
    with contextlib.suppress(OSError):
        for old in folder.parent.glob(prefix + "*"):
            if old != folder and old.is_dir():
                shutil.rmtree(old, ignore_errors=True)  # stale: compiled from other sources
    return folder

"""Atomic file writes: a batch interrupted half-way never leaves a half-written file.

Files written here end up with mode 0644 and the folders created for them 0755, whatever the
umask and whatever mode the temporary file was created with (``mkstemp`` makes 0600), so the
outputs of a batch on a shared machine are readable by its other users.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

FILE_MODE = 0o644
"""mode of every finished file"""
DIR_MODE = 0o755
"""mode of every folder this module creates"""


def ensure_dir(path: str | os.PathLike) -> Path:
    """Create ``path`` and its missing parents with mode 0755 (existing folders are left alone)."""
    path = Path(path)
    missing = []
    p = path
    while not p.exists():
        missing.append(p)
        if p.parent == p:
            break
        p = p.parent
    path.mkdir(parents=True, exist_ok=True)
    for p in reversed(missing):
        with contextlib.suppress(OSError):  # created concurrently by another user: not ours to chmod
            os.chmod(p, DIR_MODE)
    return path


def temp_path(path: str | os.PathLike, suffix: str | None = None) -> Path:
    """A new empty temporary file next to ``path`` (same folder, so a rename onto it is atomic)."""
    path = Path(path)
    ensure_dir(path.parent)
    fd, tmp = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.name}.tmp-", suffix=path.suffix if suffix is None else suffix
    )
    os.close(fd)
    return Path(tmp)


def publish(tmp: str | os.PathLike, path: str | os.PathLike) -> Path:
    """Give ``tmp`` mode 0644 and rename it onto ``path`` (atomically)."""
    os.chmod(tmp, FILE_MODE)
    os.replace(tmp, path)
    return Path(path)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` if the block succeeds.

    The temporary file lives in the same folder (so the rename is atomic on POSIX) and keeps
    the target's suffix (so writers that infer the format from it, such as matplotlib's
    ``savefig``, still work). The finished file has mode 0644. On an exception the temporary
    file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    tmp_path = temp_path(path)
    try:
        yield tmp_path
        publish(tmp_path, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def atomic_write(path: str | os.PathLike, data: bytes | str) -> Path:
    """Write ``data`` (text is UTF-8 encoded) to ``path`` atomically and return the path."""
    payload = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())
    return Path(path)

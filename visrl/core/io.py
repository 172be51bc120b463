"""Atomic file writes (an interrupted batch never leaves a half-written file), mode 0644 and folders 0755 whatever the
umask and ``mkstemp``'s 0600, so a batch's outputs on a shared machine are readable by its other users."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

FILE_MODE = 0o644
DIR_MODE = 0o755


def ensure_dir(path: str | os.PathLike) -> Path:
    """Create ``path`` and its missing parents with mode 0755 (existing folders are left alone)."""
    path = Path(path)
    missing = [p for p in (path, *path.parents) if not p.exists()]
    path.mkdir(parents=True, exist_ok=True)
    for p in reversed(missing):
        with contextlib.suppress(OSError):  # created concurrently by another user: not ours to chmod
            os.chmod(p, DIR_MODE)
    return path


def temp_path(path: str | os.PathLike) -> Path:
    """A new empty file next to ``path`` (the rename is atomic) with its suffix (``savefig`` infers the format from it)."""
    path = Path(path)
    ensure_dir(path.parent)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.tmp-", suffix=path.suffix)
    os.close(fd)
    return Path(tmp)


def publish(tmp: str | os.PathLike, path: str | os.PathLike) -> Path:
    os.chmod(tmp, FILE_MODE)
    os.replace(tmp, path)
    return Path(path)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path, published onto ``path`` if the block succeeds, else removed."""
    tmp_path = temp_path(path)
    try:
        yield tmp_path
        publish(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def atomic_write(path: str | os.PathLike, data: bytes | str) -> Path:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data.encode("utf-8") if isinstance(data, str) else bytes(data))
            fh.flush()
            os.fsync(fh.fileno())
    return Path(path)

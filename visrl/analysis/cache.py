"""The on-disk cache of experiment results: portable files, keys that follow the code, never fatal.

An entry ``<prefix>_<key>.zip`` holds standard formats only (``meta.json``, Parquet frames, ``.npy`` arrays read with
``allow_pickle=False``): loading runs no code. :func:`cache_key` hashes the parameters with the package's source, the
format and the library versions, so an upgrade or a code change starts new entries; a damaged entry is reported and
recomputed. ``VISRL_NO_CACHE=1`` (``--no-cache``) switches it off."""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import os
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd

from visrl import __version__
from visrl.analysis.environment import installed_versions
from visrl.core.compiled import source_fingerprint
from visrl.core.io import atomic_path
from visrl.core.notebook import PROJECT_ROOT
from visrl.core.validation import env_flag

RESULTS_DIR = PROJECT_ROOT / "data" / "results"  # where cached results go by default (git-ignored)
FORMAT = 2  # version of the entry layout (1 was pickle files)
SUFFIX = ".zip"
ENV_DISABLE = "VISRL_NO_CACHE"  # environment variable: set to 1 to bypass the cache (no reads, no writes)
VERSIONED = ("numpy", "pandas", "pybullet")  # libraries whose versions are part of every key


def enabled() -> bool:
    return not env_flag(ENV_DISABLE)


def library_versions() -> dict[str, str | None]:
    return installed_versions(VERSIONED)


def cache_key(params: dict) -> str:
    # the source fingerprint also keys the compiled kernels
    code = {"version": __version__, "code": source_fingerprint(), "format": FORMAT, "libraries": library_versions()}
    return hashlib.sha256(json.dumps(code | params, sort_keys=True, default=str).encode()).hexdigest()[:16]


def entry_path(prefix: str, params: dict, results_dir: str | os.PathLike | None = None) -> Path:
    return Path(results_dir or RESULTS_DIR) / f"{prefix}_{cache_key(params)}{SUFFIX}"


def _encode(value, files: dict):
    """A room result (dicts, lists, dataclasses, scalars, frames, arrays) as JSON, its frames and arrays in ``files``."""
    if isinstance(value, pd.DataFrame):
        name = f"frames/{len(files)}.parquet"
        files[name] = value
        return {"__frame__": name}
    if isinstance(value, np.ndarray):
        name = f"arrays/{len(files)}.npy"
        files[name] = value
        return {"__array__": name}
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, dict):  # as pairs: JSON would turn the int keys of ``q`` into strings
        return {"__dict__": [[k, _encode(v, files)] for k, v in value.items()]}
    if isinstance(value, list):
        return [_encode(v, files) for v in value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _encode(dataclasses.asdict(value), files)
    raise TypeError(f"cannot cache a {type(value).__name__}")


def _decode(value, zf: zipfile.ZipFile):
    if isinstance(value, list):
        return [_decode(v, zf) for v in value]
    if not isinstance(value, dict):
        return value
    if "__frame__" in value:
        return pd.read_parquet(io.BytesIO(zf.read(value["__frame__"])))
    if "__array__" in value:
        return np.load(io.BytesIO(zf.read(value["__array__"])), allow_pickle=False)
    if "__dict__" in value:
        return {k: _decode(v, zf) for k, v in value["__dict__"]}
    raise ValueError(f"unknown node {sorted(value)}")


def save(path: str | os.PathLike, value) -> Path:
    """Write ``value`` (dicts, lists, scalars, dataclasses, frames, arrays) at ``path``, atomically."""
    files: dict = {}
    meta = {"format": FORMAT, "visrl": __version__, "libraries": library_versions(), "value": _encode(value, files)}
    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED) as zf:
            zf.writestr("meta.json", json.dumps(meta))
            for name, obj in files.items():
                buf = io.BytesIO()
                if isinstance(obj, pd.DataFrame):
                    obj.to_parquet(buf, engine="pyarrow")
                else:
                    np.save(buf, obj, allow_pickle=False)
                zf.writestr(name, buf.getvalue())
    return Path(path)


def load(path: str | os.PathLike):
    """The value stored at ``path``; ``None`` if there is none or it cannot be read (one warning says so)."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        with zipfile.ZipFile(path) as zf:
            meta = json.loads(zf.read("meta.json"))
            if meta.get("format") != FORMAT:
                raise ValueError(f"format {meta.get('format')!r}, expected {FORMAT}")
            return _decode(meta["value"], zf)
    except Exception as exc:  # damaged, truncated, foreign: never fatal, just recompute
        warnings.warn(f"cache entry {path.name} unreadable ({type(exc).__name__}: {exc}); recomputing it", stacklevel=2)
        return None


def clear(results_dir: str | os.PathLike | None = None) -> int:
    """Delete every cache entry (also old pickle ones and temporary files); returns how many."""
    folder = Path(results_dir or RESULTS_DIR)
    if not folder.is_dir():
        return 0
    stale = [p for p in folder.iterdir() if p.is_file() and (p.suffix in (SUFFIX, ".pkl") or ".tmp-" in p.name)]
    for p in stale:
        p.unlink()
    return len(stale)

"""Argument checks: each raises ``ValueError`` naming the parameter and what is allowed, so a typo
in a notebook's ``parameters`` cell fails at once and says how to fix it."""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from numbers import Integral
from typing import Any

import numpy as np

_OFF = {"0", "false", "no", "off"}


def env_flag(name: str) -> bool | None:
    """The switch in ``$name``: None unset or empty, False for 0/false/no/off, else True."""
    value = os.environ.get(name, "").strip().lower()
    return None if not value else value not in _OFF


def check_choice(name: str, value: Any, allowed: Iterable[Any]) -> Any:
    allowed = list(allowed)
    try:
        ok = value in allowed
    except TypeError:  # unhashable or incomparable values are simply not allowed
        ok = False
    if not ok:
        raise ValueError(f"{name} must be one of {', '.join(repr(a) for a in allowed)}; got {value!r}")
    return value


def check_range(
    name: str,
    value: Any,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> float:
    """A finite real number (or array) in the interval (``None``: unbounded, ``*_open``: end excluded)."""
    if type(value) in (float, np.float64) and math.isfinite(value):  # per frame in the cameras: no numpy round trip
        if (lo is None or (value > lo if lo_open else value >= lo)) and (
            hi is None or (value < hi if hi_open else value <= hi)
        ):
            return float(value)
    left = "(" if lo_open else "["
    right = ")" if hi_open else "]"
    interval = f"{left}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}{right}"
    arr = np.asarray(value)
    if arr.dtype == bool or not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise ValueError(f"{name} must be a number in {interval}; got {value!r}")
    if arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite number in {interval}; got {value!r}")
    bad = np.zeros(arr.shape, dtype=bool)
    if lo is not None:
        bad |= (arr <= lo) if lo_open else (arr < lo)
    if hi is not None:
        bad |= (arr >= hi) if hi_open else (arr > hi)
    if np.any(bad):
        shown = value if arr.ndim == 0 else arr[bad].ravel()[:5].tolist()
        raise ValueError(f"{name} must be in {interval}; got {shown!r}")
    return float(arr) if arr.ndim == 0 else value


def check_probability(name: str, value: Any) -> float:
    return check_range(name, value, 0.0, 1.0)


def check_int(name: str, value: Any, min_value: int | None = None, max_value: int | None = None) -> int:
    lo = "-inf" if min_value is None else min_value
    hi = "inf" if max_value is None else max_value
    ok = isinstance(value, Integral) and not isinstance(value, bool)
    if not ok or (min_value is not None and value < min_value) or (max_value is not None and value > max_value):
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}]; got {value!r}")
    return int(value)


def check_bool(name: str, value: Any, allow_none: bool = False) -> bool | None:
    """``True``/``False`` (``None`` when allowed): no truthy strings or numbers."""
    if value is None and allow_none:
        return None
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be {'True, False or None' if allow_none else 'True or False'}; got {value!r}")
    return bool(value)


def check_sweep(n_runs: int, seed: int, chunk_runs: int | None = None) -> int:
    n_runs = check_int("n_runs", n_runs, min_value=1)
    check_int("seed", seed, min_value=0)
    if chunk_runs is not None:
        check_int("chunk_runs", chunk_runs, min_value=1)
    return n_runs

"""Notebook 06 (sim to real): its parameters, declared once (docs/method.md §8.7)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from visrl.core.notebook import PROJECT_ROOT
from visrl.core.params import Int, NotebookParams, derived, mode
from visrl.flight.flightlog import real_log_dir

FLIGHTS_DIR = PROJECT_ROOT / "data" / "flights"


def _as_path(name: str, value: Any) -> Path:
    if isinstance(value, (str, os.PathLike)):
        return Path(value)
    raise ValueError(f"{name} must be a path; got {value!r}")


@dataclass(frozen=True)
class Folder:
    """A path (str or os.PathLike), returned as a Path; it need not exist."""

    def __call__(self, name: str, value: Any, params: Any = None) -> Path:
        return _as_path(name, value)


@dataclass(frozen=True)
class LogFiles:
    """A non-empty list of existing flight logs, returned as Paths."""

    def __call__(self, name: str, value: Any, params: Any = None) -> list[Path]:
        if isinstance(value, (str, bytes, os.PathLike)) or not isinstance(value, (list, tuple)):
            raise ValueError(f"{name} must be a list of flight-log paths; got {value!r}")
        paths = [_as_path(f"{name}[{i}]", v) for i, v in enumerate(value)]
        if not paths:
            where = f" in log_dir={str(params.log_dir)!r}" if params is not None and hasattr(params, "log_dir") else ""
            raise ValueError(f"{name} must name at least one flight log; none found{where} "
                             "(run `python -m visrl.flight.flights` to generate them)")
        for p in paths:
            if not p.is_file():
                raise ValueError(f"{name} must name existing flight logs; got {str(p)!r}")
        return paths


@dataclass(frozen=True)
class CheckpointLogs:
    """A dict checkpoint episode (int) -> existing flight log, returned with int keys and Path values."""

    def __call__(self, name: str, value: Any, params: Any = None) -> dict[int, Path]:
        if not isinstance(value, dict):
            raise ValueError(f"{name} must be a dict checkpoint -> flight-log path; got {value!r}")
        out = {}
        for k, v in value.items():
            key = Int(min=0)(f"{name} key", int(k) if isinstance(k, str) and k.isdigit() else k)
            p = _as_path(f"{name}[{k!r}]", v)
            if not p.is_file():
                raise ValueError(f"{name} must name existing flight logs; got {str(p)!r}")
            out[key] = p
        return out


def _train_logs(p: Any) -> list[Path]:
    return sorted(p.log_dir.glob("train_run*.tlog"))


def _validation_logs(p: Any) -> dict[int, Path]:
    return {int(f.stem[-3:]): f for f in sorted(p.log_dir.glob("val_ep*.tlog"))}


@dataclass(frozen=True)
class Chapter06(NotebookParams):
    """Parameters of notebooks/06_sim_to_real.ipynb."""

    notebook: ClassVar[str] = "06_sim_to_real"

    log_dir: str | None = derived(lambda p: FLIGHTS_DIR, check=Folder())
    """folder with the flight logs; None: data/flights of the project (written by `python -m visrl.flight.flights`)"""
    train_logs: list | None = derived(_train_logs, check=LogFiles())
    """list of tlog paths for (a); None: train_run*.tlog in log_dir (any real drone's logs work too)"""
    validation_logs: dict | None = derived(_validation_logs, check=CheckpointLogs())
    """dict checkpoint -> tlog path for (b); None: val_ep*.tlog in log_dir"""
    n_sim_runs: int | None = mode(full=50, quick=5, check=Int(min=2))
    """simulated runs for (a); None: 50 in full mode, 5 in quick mode"""
    n_emu_runs: int | None = mode(full=50, quick=5, check=Int(min=2))
    """emulated runs per variant for (a) and (c); None: 50 in full mode, 5 in quick mode"""
    n_transfer_runs: int | None = mode(full=50, quick=3, check=Int(min=1))
    """simulated trainings whose Q-tables are flown in (b); None: 50 in full mode, 3 in quick mode"""
    n_camera_runs: int | None = mode(full=5, quick=1, check=Int(min=0))
    """runs with the (slow) pybullet camera model in (c); None: 5 in full mode (as the thesis' flights), 1 in quick mode"""
    camera_episodes: int | None = mode(full=100, quick=20, check=Int(min=10))
    """episodes of those runs; None: 100 in full mode, 20 in quick mode"""
    real_log_dir: str | None = derived(lambda p: real_log_dir(), check=Folder())
    """folder with the third-party real logs; None: ../shared/data/flightlogs next to the project"""

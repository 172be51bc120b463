"""The parameters of the notebook runs besides nbval's: shared by the robustness and the browser tests."""

from __future__ import annotations

import dataclasses
import importlib
from pathlib import Path

from visrl.core.params import NotebookParams

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))
CHAPTERS = {
    "01": "ch01_gridworld",
    "02": "ch02_rooms",
    "03": "ch03_options",
    "04": "ch04_corridor",
    "05": "ch05_rgb_yuv",
    "06": "ch06_sim_to_real",
    "07": "ch07_deviations",
}


def chapter_params(notebook: Path) -> type[NotebookParams]:
    module = importlib.import_module(f"visrl.chapters.{CHAPTERS[notebook.name[:2]]}")
    (cls,) = [v for k, v in vars(module).items() if k.startswith("Chapter") and isinstance(v, type)]
    return cls


def fewest_runs(notebook: Path) -> dict[str, int]:
    """Every run-count parameter of the notebook at the smallest value its check accepts."""
    out = {}
    for f in dataclasses.fields(chapter_params(notebook)):
        check = f.metadata.get("check")
        if ("runs" in f.name or f.name == "n_reps") and getattr(check, "min", None) is not None:
            out[f.name] = int(check.min)
    return out

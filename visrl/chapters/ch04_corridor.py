"""Notebook 04 (the corridor): its parameters, declared once (docs/method.md §8.5)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from visrl.core.params import Int, NotebookParams, derived, mode


@dataclass(frozen=True)
class Chapter04(NotebookParams):
    """Parameters of notebooks/04_corridor.ipynb."""

    notebook: ClassVar[str] = "04_corridor"

    n_runs: int | None = mode(full=50, quick=4, check=Int(min=1))
    """independent runs; None: 50 in full mode, 4 in quick mode"""
    n_episodes: int | None = mode(full=500, quick=200, check=Int(min=10))
    """episodes per run; None: 500 full, 200 quick (epsilon raised every tenth)"""
    path_runs: int | None = derived(lambda p: min(3, p.n_runs), check=Int(min=1, max=lambda p: p.n_runs))
    """runs whose paths are recorded for the trajectory plots (at most n_runs); None: 3, or n_runs if fewer"""
    n_random: int | None = mode(full=1000, quick=100, check=Int(min=0))
    """random starts for the rule-based controller; None: 1000 full, 100 quick"""

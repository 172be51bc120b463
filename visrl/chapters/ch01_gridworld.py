"""Notebook 01 (gridworld sensitivity): its parameters, declared once (docs/method.md §8.2)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from visrl.core.params import Int, NotebookParams, Real, mode, plain


@dataclass(frozen=True)
class Chapter01(NotebookParams):
    """Parameters of notebooks/01_gridworld_sensitivity.ipynb."""

    notebook: ClassVar[str] = "01_gridworld_sensitivity"

    n_runs: int | None = mode(full=20, quick=4, check=Int(min=1))
    """seeded runs per condition; None: 20 in full mode, 4 in quick mode"""
    n_episodes: int | None = mode(full=500, quick=100, check=Int(min=1))
    """studies 1 and 4 (thesis 500); None: 500 full, 100 quick"""
    sweep_episodes: int | None = mode(full=250, quick=15, check=Int(min=1))
    """study 2: training episodes, then as many measured ones (thesis 500 + 500); None: 250 full, 15 quick"""
    size_episodes: int | None = mode(full=300, quick=12, check=Int(min=1))
    """study 3 (thesis 500, 3500 for 60 x 60); None: 300 full, 12 quick"""
    action_episodes: int | None = mode(full=2000, quick=100, check=Int(min=1))
    """study 5 (thesis 2000 and 1000, last 500); None: 2000 full, 100 quick"""
    epsilon: float = plain(0.6, check=Real(0.0, 1.0))
    """studies 1, 3, 4, 5: probability of the greedy action"""
    alpha: float = plain(0.3, check=Real(0.0, 1.0))
    """learning rate"""
    gamma: float = plain(0.95, check=Real(0.0, 1.0))
    """discount"""

"""Notebook 03 (options): its parameters, declared once (docs/method.md §8.4)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

from visrl.core.params import Bool, Choice, Int, NotebookParams, Real, Seq, mode

TASKS = ("one_goal", "two_goal")


@dataclass(frozen=True)
class Distinct:
    """A list of at least ``min_length`` distinct items, each passing ``item``; returned as a tuple.

    ``required`` items must be among them.
    """

    item: Callable
    min_length: int = 1
    required: tuple = ()

    def __call__(self, name: str, value: Any, params: Any = None) -> tuple:
        items = Seq(self.item, min_length=self.min_length)(name, value, params)
        if len(set(items)) != len(items):
            raise ValueError(f"{name} must list distinct values; got {value!r}")
        missing = [r for r in self.required if r not in items]
        if missing:
            raise ValueError(f"{name} must include {', '.join(repr(m) for m in missing)}; got {value!r}")
        return tuple(items)


@dataclass(frozen=True)
class Chapter03(NotebookParams):
    """Parameters of notebooks/03_options.ipynb."""

    notebook: ClassVar[str] = "03_options"

    n_runs: int | None = mode(full=50, quick=5, check=Int(min=2))
    """None: 50 in full mode, 5 in quick mode (one-goal studies, greedy-action bars)"""
    tasks: tuple | None = mode(full=TASKS, quick=("one_goal",), check=Distinct(Choice(TASKS), required=("one_goal",)))
    """None: ("one_goal", "two_goal") in full mode, ("one_goal",) in quick mode: tasks of the training studies (one_goal always: the bars and the sensitivity use it)"""
    n_runs_two_goal: int | None = mode(full=20, quick=3, check=Int(min=2))
    """None: 20 in full mode, 3 in quick mode (two-goal task: long episodes)"""
    n_reps: int | None = mode(full=20, quick=3, check=Int(min=2))
    """None: 20 in full mode, 3 in quick mode: runs per gamma / alpha value"""
    gammas: tuple | None = mode(full=(0.7, 0.8, 0.9, 0.99), quick=(0.9, 0.99), check=Distinct(Real(0.0, 1.0), min_length=2))
    """None: (0.7, 0.8, 0.9, 0.99) in full mode, (0.9, 0.99) in quick mode (alpha stays 0.3)"""
    alphas: tuple | None = mode(full=(0.1, 0.3, 0.5, 0.9), quick=(0.1, 0.3), check=Distinct(Real(0.0, 1.0), min_length=2))
    """None: (0.1, 0.3, 0.5, 0.9) in full mode, (0.1, 0.3) in quick mode (gamma stays 0.9)"""
    map_spacing: float | None = mode(full=0.1, quick=0.25, check=Real(0.01, 1.0))
    """None: 0.1 m in full mode, 0.25 m in quick mode (grid of the seeing-nothing maps)"""
    n_permutations: int | None = mode(full=2000, quick=500, check=Int(min=1))
    """None: 2000 in full mode, 500 in quick mode (permutation tests)"""
    cache: bool | None = mode(full=True, quick=False, check=Bool())
    """None: True in full mode (trained results stored under data/results/), False in quick mode"""

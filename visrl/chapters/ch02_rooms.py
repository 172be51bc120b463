"""Notebook 02 (one and two goals in the room): its parameters, declared once (docs/method.md §8.3)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

from visrl.core.params import Bool, Choice, Int, NotebookParams, Seq, mode, plain


@dataclass(frozen=True)
class Record:
    """A list with one item per named position, each with its own check (e.g. (task, start, actions))."""

    items: tuple[tuple[str, Callable], ...]

    def __call__(self, name: str, value: Any, params: Any = None) -> list:
        labels = ", ".join(label for label, _ in self.items)
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)) or len(value) != len(self.items):
            raise ValueError(f"{name} must be a list ({labels}); got {value!r}")
        return [check(f"{name}[{i}] ({label})", v, params) for i, ((label, check), v) in enumerate(zip(self.items, value))]


@dataclass(frozen=True)
class Chapter02(NotebookParams):
    """Parameters of notebooks/02_one_and_two_goal.ipynb."""

    notebook: ClassVar[str] = "02_one_and_two_goal"

    n_runs: int | None = mode(full=50, quick=3, check=Int(min=1))
    """runs per condition; None: 50 in full mode, 3 in quick mode"""
    episodes_one: int | None = mode(full=300, quick=60, check=Int(min=10))
    """one-goal episodes; None: 300 (docs/method.md §6.2) in full mode, 60 in quick mode"""
    episodes_two: int | None = mode(full=500, quick=100, check=Int(min=10))
    """two-goal episodes; None: 500 (docs/method.md §6.2) in full mode, 100 in quick mode"""
    width: int | None = mode(full=800, quick=400, check=Int(min=3))
    """camera width in px; None: 800 (thesis) in full mode, 400 in quick mode (thresholds scale with W x H)"""
    height: int | None = mode(full=600, quick=300, check=Int(min=2))
    """camera height in px; None: 600 in full mode, 300 in quick mode"""
    needed_episodes: list | None = mode(full=[30, 50, 100, 200, 300], quick=[30, 100], check=Seq(Int(min=10)))
    """episodes-needed study; None: [30, 50, 100, 200, 300] in full mode, [30, 100] in quick mode"""
    needed_runs: int | None = mode(full=50, quick=3, check=Int(min=1))
    """runs per episode count; None: 50 in full mode, 3 in quick mode"""
    needed_condition: list = plain(
        ["one_goal", "random", "extended"],
        check=Record((("task", Choice(("one_goal", "two_goal"))), ("start", Choice(("fixed", "random"))),
                      ("actions", Choice(("primitive", "extended"))))),
    )
    """(task, start, actions) of the episodes-needed study (reconstruction)"""
    n_rule_random: int | None = mode(full=1000, quick=100, check=Int(min=0))
    """random starts for the rule-based controller; None: 1000 in full mode, 100 in quick mode"""
    crosscheck_runs: int | None = mode(full=3, quick=2, check=Int(min=2))
    """runs per camera in the cross-check (at least 2, for a standard error); None: 3 in full mode, 2 in quick mode"""
    crosscheck_episodes: int | None = mode(full=80, quick=30, check=Int(min=10))
    """episodes of the cross-check condition; None: 80 in full mode, 30 in quick mode"""
    crosscheck_size: list | None = mode(full=[160, 120], quick=[80, 60], check=Seq(Int(min=8), length=2))
    """(width, height) of both cameras in the cross-check; None: [160, 120] full, [80, 60] quick"""
    agreement_poses: int | None = mode(full=100, quick=15, check=Int(min=1))
    """poses per task of the camera agreement check; None: 100 in full mode, 15 in quick mode"""
    agreement_size: list | None = mode(full=[800, 600], quick=[320, 240], check=Seq(Int(min=8), length=2))
    """(width, height) of the agreement check; None: [800, 600] full, [320, 240] quick"""
    use_cache: bool = plain(True, check=Bool())
    """load/store trained grids under data/results/ (keyed by every parameter and the package version)"""

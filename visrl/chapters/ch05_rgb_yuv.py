"""Notebook 05 (RGB vs YUV under a camera noise model): its parameters, declared once (docs/method.md §8.6)."""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise
from typing import Any, ClassVar

from visrl.core.params import Bool, Choice, Int, NotebookParams, Real, Seq, mode, plain
from visrl.core.validation import check_choice
from visrl.vision.noise import PRESET_COMPONENTS


@dataclass(frozen=True)
class FrameWidth:
    """An image width in [min, max] that is a multiple of 4 (4:3 frames with an even height)."""

    min: int
    max: int

    def __call__(self, name: str, value: Any, params: Any = None) -> int:
        value = Int(min=self.min, max=self.max)(name, value, params)
        if value % 4:
            raise ValueError(f"{name} must be a multiple of 4 (4:3 frames with an even width); got {value!r}")
        return value


@dataclass(frozen=True)
class Strengths:
    """Noise strengths in [0, 1], ascending, at least two, the first 0 (the noise-free reference)."""

    def __call__(self, name: str, value: Any, params: Any = None) -> tuple:
        items = Seq(Real(0.0, 1.0), min_length=2)(name, value, params)
        if items[0] != 0.0 or any(b <= a for a, b in pairwise(items)):
            raise ValueError(f"{name} must be ascending strengths in [0, 1] starting at 0 (the noise-free reference); got {value!r}")
        return tuple(items)


@dataclass(frozen=True)
class NoiseModels:
    """Camera models given as preset components: each "all" or components joined by "+"."""

    def __call__(self, name: str, value: Any, params: Any = None) -> tuple:
        def one(item_name: str, item: Any, params: Any = None) -> str:
            if not isinstance(item, str):
                raise ValueError(f"{item_name} must be 'all' or components joined by '+' from {PRESET_COMPONENTS}; got {item!r}")
            for part in PRESET_COMPONENTS if item == "all" else item.split("+"):
                check_choice(item_name, part, PRESET_COMPONENTS)
            return item

        return tuple(Seq(one)(name, value, params))


@dataclass(frozen=True)
class Chapter05(NotebookParams):
    """Parameters of notebooks/05_rgb_vs_yuv.ipynb."""

    notebook: ClassVar[str] = "05_rgb_vs_yuv"

    det_width: int | None = mode(full=320, quick=160, check=FrameWidth(8, 1600))
    """detection study image width (4:3, a multiple of 4); None: 320 full, 160 quick"""
    det_frames: int | None = mode(full=20, quick=4, check=Int(min=1))
    """noise draws per (pose, camera model); None: 20 full, 4 quick"""
    strengths: tuple | None = mode(full=(0.0, 0.25, 0.5, 0.75, 1.0), quick=(0.0, 0.5, 1.0), check=Strengths())
    """noise strengths of the grid (ascending from 0); None: 0, 0.25, ..., 1 full; 0, 0.5, 1 quick"""
    learn_width: int = plain(80, check=FrameWidth(8, 800))
    """learning study image width (4:3, a multiple of 4, thresholds scaled with the pixel count)"""
    learn_noises: tuple = plain(("sensor", "all"), check=NoiseModels())
    """camera models of the learning study (preset components)"""
    learn_strength: float = plain(0.5, check=Real(0.0, 1.0))
    """their strength (the middle of the grid, fixed before looking at results)"""
    learn_best_for_yuv: bool = plain(True, check=Bool())
    """also learn under the grid point (no blur) where YUV's F1 lead over RGB is largest"""
    min_f1_difference: float = plain(0.01, check=Real(0.0, 1.0))
    """smallest F1 difference (with intervals apart) that counts as one rule being better"""
    learn_actions: str = plain("extended", check=Choice(("primitive", "extended")))
    """action set of the emulated flights ("primitive" or "extended")"""
    n_runs: int | None = mode(full=20, quick=3, check=Int(min=1))
    """runs per (camera model, rule); None: 20 full, 3 quick (the first 5 are the thesis sample)"""
    n_episodes: int | None = mode(full=100, quick=40, check=Int(min=10))
    """episodes per run; None: 100 (flight schedule) full, 40 quick"""

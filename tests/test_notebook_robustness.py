"""Every notebook runs, in quick mode, at seeds other than 0 and with the fewest runs its parameter check accepts.

A notebook asserts only what its declared power supports, and too few runs make a claim "not
shown", never a failed assert; so any seed and any accepted run count must execute top to
bottom. These runs go through papermill like ``python -m visrl.batch`` (slow: a few minutes in
all, still part of CI).
"""

from __future__ import annotations

import dataclasses
import importlib
import json
from pathlib import Path

import pytest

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
SEEDS = (3, 7)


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


#: widest line a notebook may print (issue: tables fit the page)
MAX_WIDTH = 100


def wide_lines(executed: Path) -> list[str]:
    """Printed lines (stream and plain-text outputs) wider than :data:`MAX_WIDTH`."""
    cells = json.loads(executed.read_text())["cells"]
    out = []
    for cell in cells:
        for o in cell.get("outputs", []):
            text = o.get("text") if o.get("output_type") == "stream" else o.get("data", {}).get("text/plain")
            if text:
                lines = "".join(text).splitlines()
                out += [line for line in lines if len(line) > MAX_WIDTH and "PosixPath" not in line]
    return out


def execute(notebook: Path, tmp_path: Path, **params) -> dict:
    papermill = pytest.importorskip("papermill")
    findings = tmp_path / f"{notebook.stem}.findings.json"
    papermill.execute_notebook(
        str(notebook),
        str(tmp_path / notebook.name),
        parameters={"quick": True, "findings_path": str(findings), **params},
        cwd=str(notebook.parent),
        progress_bar=False,
        kernel_name="python3",
    )
    return json.loads(findings.read_text())


def test_every_notebook_has_a_chapter_parameter_class():
    assert {p.name[:2] for p in NOTEBOOKS} == set(CHAPTERS)


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=lambda p: p.name[:2])
def test_notebook_runs_at_another_seed(notebook, seed, tmp_path):
    data = execute(notebook, tmp_path, seed=seed)
    assert data["seed"] == seed and data["claims"], "the findings name the seed and hold the judged claims"
    assert wide_lines(tmp_path / notebook.name) == [], "printed tables and lines fit in 100 characters"
    executed = (tmp_path / notebook.name).read_text()
    assert "PosixPath(" not in executed, "no stray path reprs in the outputs"


@pytest.mark.slow
@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=lambda p: p.name[:2])
def test_notebook_runs_with_the_fewest_runs_it_accepts(notebook, tmp_path):
    runs = fewest_runs(notebook)
    data = execute(notebook, tmp_path, **runs)
    verdicts = {c["verdict"] for c in data["claims"]}
    assert verdicts <= {"reproduced", "not reproduced", "not shown", "not tested"}

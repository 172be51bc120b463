"""Every notebook runs, in quick mode, at a seed other than 0 with the fewest runs its parameter check accepts.

A notebook asserts only what its declared power supports, and too few runs make a claim "not
shown", never a failed assert; so any seed and any accepted run count must execute top to
bottom. These runs go through papermill like ``python -m visrl.batch``.

One run per notebook here, both at once: seed 3 and the fewest runs (seed 0 at the quick-mode
sizes is nbval's run, ``notebooks/*.ipynb``). Each run is checked as nbval's are
(``conftest.output_problems``: no stderr, printed lines fit in 100 characters, no path repr),
and its findings name the seed and hold judged claims with known verdicts. Each run is an xdist
unit of its own (``conftest.pytest_collection_modifyitems``), so the workers share them out.
"""

from __future__ import annotations

import json
from pathlib import Path

import nbformat
import pytest
from notebook_cases import CHAPTERS, NOTEBOOKS, fewest_runs

from conftest import output_problems

VERDICTS = {"reproduced", "not reproduced", "not shown", "not tested"}
#: the seed of the robustness runs (nbval's runs are at the notebooks' default, 0)
SEED = 3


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
@pytest.mark.parametrize(
    "notebook",
    [pytest.param(nb, id=nb.name[:2], marks=pytest.mark.xdist_group(f"robustness-{nb.stem}")) for nb in NOTEBOOKS],
)
def test_notebook_runs_at_another_seed_with_the_fewest_runs(notebook, tmp_path):
    data = execute(notebook, tmp_path, seed=SEED, **fewest_runs(notebook))
    assert data["seed"] == SEED and data["claims"], "the findings name the seed and hold the judged claims"
    assert {c["verdict"] for c in data["claims"]} <= VERDICTS
    executed = nbformat.read(tmp_path / notebook.name, as_version=4)
    problems = [f"cell {i}: {p}" for i, c in enumerate(executed.cells) for p in output_problems(c.get("outputs"))]
    assert problems == [], "no stderr, no line wider than 100 characters, no path repr"

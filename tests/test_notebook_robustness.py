"""Every notebook runs, in quick mode, at a seed other than 0 with the fewest runs its parameter check accepts.

A notebook asserts only what its declared power supports, and too few runs make a claim "not
shown", never a failed assert; so any seed and any accepted run count must execute top to
bottom. These runs go through papermill like ``python -m visrl.batch``.

One run per notebook here, both at once: seed 3 and the fewest runs (seed 0 at the quick-mode
sizes is nbval's run, ``notebooks/*.ipynb``). Each run is checked for what the two runs of
each notebook were checked for before: the findings name the seed and hold judged claims with
known verdicts, the printed lines fit in 100 characters, no path repr leaks into the outputs.
Each run is an xdist unit of its own (``conftest.pytest_collection_modifyitems``), so the
workers share them out.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from notebook_cases import CHAPTERS, NOTEBOOKS, fewest_runs

VERDICTS = {"reproduced", "not reproduced", "not shown", "not tested"}
#: widest line a notebook may print (issue: tables fit the page)
MAX_WIDTH = 100
#: the seed of the robustness runs (nbval's runs are at the notebooks' default, 0)
SEED = 3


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
@pytest.mark.parametrize(
    "notebook",
    [pytest.param(nb, id=nb.name[:2], marks=pytest.mark.xdist_group(f"robustness-{nb.stem}")) for nb in NOTEBOOKS],
)
def test_notebook_runs_at_another_seed_with_the_fewest_runs(notebook, tmp_path):
    data = execute(notebook, tmp_path, seed=SEED, **fewest_runs(notebook))
    assert data["seed"] == SEED and data["claims"], "the findings name the seed and hold the judged claims"
    assert {c["verdict"] for c in data["claims"]} <= VERDICTS
    assert wide_lines(tmp_path / notebook.name) == [], "printed tables and lines fit in 100 characters"
    assert "PosixPath(" not in (tmp_path / notebook.name).read_text(), "no stray path reprs in the outputs"

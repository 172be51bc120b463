"""Every notebook runs, in quick mode, at a seed other than 0 with the fewest runs and episodes its check accepts.

The run itself is nbval's (``notebooks/*.ipynb``): the root ``conftest.py`` gives each notebook
the robustness parameters (``notebook_cases.robustness_params``) and checks every cell's outputs
and the findings. These tests check that wiring and the checks themselves.
"""

from __future__ import annotations

import json

import pytest
from nbval.plugin import IPyNbFile

import conftest
from tests.notebook_cases import (
    CHAPTERS,
    MAX_WIDTH,
    NOTEBOOKS,
    SEED,
    findings_problems,
    output_problems,
    robustness_params,
)


def test_every_notebook_has_a_chapter_parameter_class():
    assert {p.name[:2] for p in NOTEBOOKS} == set(CHAPTERS)


@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=lambda p: p.name[:2])
def test_the_robustness_parameters_are_another_seed_and_the_fewest_runs_and_episodes(notebook):
    params = robustness_params(notebook)
    assert params.pop("seed") == SEED != 0
    assert params and all(v >= 1 for v in params.values())
    if notebook.name.startswith("06"):  # 0 camera runs would skip the camera study: the fewest that runs it
        assert params["n_camera_runs"] == 1 and params["camera_episodes"] == 10
    if notebook.name.startswith("01"):  # every episode count at the least its check accepts (2: two snapshots)
        assert {k: v for k, v in params.items() if "episodes" in k} == {"n_episodes": 2} | dict.fromkeys(
            ["sweep_episodes", "size_episodes", "size_episodes_60", "action_episodes", "reward_episodes"], 1
        )


def test_the_notebooks_are_collected_as_robustness_runs(request):
    """nbval's collector is replaced by the conftest's, which ends each notebook with its findings check."""
    notebook = NOTEBOOKS[0]
    collector = conftest.RobustnessNotebook.from_parent(request.session, path=notebook)
    assert isinstance(collector, IPyNbFile)
    items = list(collector.collect())
    code_cells = [c for c in json.loads(notebook.read_text())["cells"] if c["cell_type"] == "code"]
    assert len(items) == len(code_cells) + 1 and isinstance(items[-1], conftest.NotebookFindings)
    assert "parameters" in collector.parameters_cell.metadata["tags"]


def stream(text, name="stdout"):
    return {"output_type": "stream", "name": name, "text": text}


def test_output_problems():
    assert (
        output_problems([stream("ok\n"), {"output_type": "execute_result", "data": {"text/plain": "x" * MAX_WIDTH}}])
        == []
    )
    assert output_problems(None) == []
    (stderr,) = output_problems([stream("careful\n", "stderr")])
    assert "stderr" in stderr and "careful" in stderr
    (wide,) = output_problems([{"output_type": "display_data", "data": {"text/plain": "y" * (MAX_WIDTH + 1)}}])
    assert f"wider than {MAX_WIDTH}" in wide
    assert output_problems([stream("saved to PosixPath('/tmp/x')\n")]) == [
        "a path repr (PosixPath(...)) in the outputs"
    ]


def test_findings_problems(tmp_path):
    path = tmp_path / "f.json"
    assert "wrote no findings" in findings_problems(path)[0]
    path.write_text(
        json.dumps(
            {
                "seed": SEED,
                "claims": [{"claim_id": "a", "verdict": "not shown"}, {"claim_id": "b", "verdict": "reproduced"}],
            }
        )
    )
    assert findings_problems(path) == []
    path.write_text(json.dumps({"seed": 0, "claims": [{"claim_id": "a", "verdict": "held"}]}))
    assert len(findings_problems(path)) == 2
    path.write_text(json.dumps({"seed": SEED, "claims": []}))
    assert findings_problems(path) == ["the findings hold no judged claims"]

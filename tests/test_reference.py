"""Only the reference run writes the reference (figures/, docs/results.md, the README's glance table).

A real run of notebook 04 (the shortest) that is not the reference -- a full-mode ``--only`` run
with small ``-p`` parameters (the issue's ``--only 03 -p n_runs 10``) -- leaves the committed files
byte-identical, writes its figures and findings under its own folder, says where, and its executed
notebook has no stderr output. Which runs are the reference is checked without running anything.
(A quick run of a real notebook through the batch is not repeated here: the batch's quick folder,
its figures and the untouched full folder are tested with tiny notebooks in ``tests/test_batch.py``,
and every notebook runs in quick mode under nbval without stderr.)
"""

from pathlib import Path

import nbformat
import pytest

from visrl import batch

ROOT = Path(__file__).resolve().parents[1]


def committed() -> dict[Path, bytes]:
    files = [ROOT / "README.md", ROOT / "docs" / "results.md", *sorted((ROOT / "figures").iterdir())]
    return {p: p.read_bytes() for p in files}


def stderr_of(notebook: Path) -> list[str]:
    nb = nbformat.read(notebook, as_version=4)
    return [
        "".join(o.get("text", ""))
        for c in nb.cells
        for o in c.get("outputs", [])
        if o.get("output_type") == "stream" and o.get("name") == "stderr"
    ]


@pytest.mark.slow
def test_runs_other_than_the_reference_leave_the_committed_files_byte_identical(tmp_path, capfd):
    before = committed()
    # the fewest runs: what is written where does not depend on them
    argv = ["--only", "04", "-p", "n_runs", "1", "-p", "n_random", "10", "-p", "n_episodes", "30"]
    assert batch.main([*argv, "--output-dir", str(tmp_path)]) == 0
    out = tmp_path / "full-04-n_runs=1-n_random=10-n_episodes=30"
    printed = capfd.readouterr()
    assert f"this run's notebooks, findings and figures: {out}/" in printed.out
    assert "not the reference run" in printed.out
    assert (out / "04_corridor.findings.json").exists()
    assert sorted(p.name for p in (out / "figures").glob("04_*.png")), "its figures went to its own folder"
    assert stderr_of(out / "04_corridor.ipynb") == []
    assert "Kernel is running over TCP" not in printed.err and "pybullet build time" not in printed.err
    assert not (tmp_path / "full").exists()
    assert committed() == before


def test_only_all_notebooks_in_full_mode_at_their_defaults_is_the_reference():
    books = batch.find_notebooks()
    assert batch.is_reference(books, False, {})
    assert not batch.is_reference(books, True, {})  # quick
    assert not batch.is_reference(books, False, {"seed": 0})  # -p, even at a default value
    assert not batch.is_reference(books[:1], False, {})  # --only
    assert not batch.is_reference(batch.find_notebooks("01,02,03,04,05,06"), False, {})


def test_a_notebook_not_told_where_to_write_uses_its_own_build_folder(capsys):
    from visrl.chapters.ch04_corridor import Chapter04
    from visrl.core import notebook

    ns = {f: None for f in Chapter04.__dataclass_fields__} | {"seed": 0, "quick": True}
    p = Chapter04.resolve(ns)
    folder = notebook.INTERACTIVE_DIR / "04_corridor-quick"
    assert (Path(p.figures_dir), Path(p.findings_path)) == (folder / "figures", folder / "04_corridor.findings.json")
    assert notebook.figures_folder() == folder / "figures" and ns["figures_dir"] == p.figures_dir
    assert "this run writes its figures to" in capsys.readouterr().out
    given = Chapter04.resolve(ns | {"figures_dir": "/x/f", "findings_path": "/x/a.json", "quick": False})
    assert (given.figures_dir, given.findings_path) == ("/x/f", "/x/a.json")

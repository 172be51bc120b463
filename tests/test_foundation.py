"""The project's plumbing: validation messages, atomic writes, notebook hygiene, the batch."""

import json
import os
import re
import textwrap
from pathlib import Path

import nbformat
import numpy as np
import pytest

from visrl import batch
from visrl.analysis.claims import Findings, Verdict
from visrl.core.io import atomic_path, atomic_write
from visrl.core.notebook import resolve_quick
from visrl.core.validation import check_choice, check_int, check_probability, check_range

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))


def test_validation_messages_name_parameter_and_allowed_values():
    with pytest.raises(ValueError, match=r"task must be one of 'a', 'b'; got 'c'"):
        check_choice("task", "c", ["a", "b"])
    with pytest.raises(ValueError, match=r"epsilon must be in \[0.0, 1.0\]; got 1.5"):
        check_probability("epsilon", 1.5)
    with pytest.raises(ValueError, match=r"fov_deg must be in \(0, 180\)"):
        check_range("fov_deg", 180, 0, 180, lo_open=True, hi_open=True)
    with pytest.raises(ValueError, match=r"n_runs must be an integer in \[1, inf\]; got 0"):
        check_int("n_runs", 0, min_value=1)
    with pytest.raises(ValueError, match="n_runs must be an integer"):
        check_int("n_runs", 2.0, min_value=1)
    with pytest.raises(ValueError, match="alpha"):
        check_probability("alpha", float("nan"))
    assert check_range("x", 0.5, 0, 1) == 0.5


def test_atomic_write_leaves_no_partial_file(tmp_path):
    target = tmp_path / "out.txt"
    atomic_write(target, "first")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("interrupted")
    assert target.read_text() == "first"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_atomic_files_are_0644_and_folders_0755_whatever_the_umask(tmp_path):
    old = os.umask(0o077)
    try:
        path = atomic_write(tmp_path / "new" / "deeper" / "f.txt", "x")
    finally:
        os.umask(old)
    assert oct(path.stat().st_mode & 0o777) == "0o644"
    assert (
        oct(path.parent.stat().st_mode & 0o777) == "0o755" and oct(path.parent.parent.stat().st_mode & 0o777) == "0o755"
    )


def test_quick_mode_resolution(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    monkeypatch.delenv("VISRL_QUICK", raising=False)
    assert resolve_quick(None) is False
    monkeypatch.setenv("CI", "true")
    assert resolve_quick(None) is True
    assert resolve_quick(False) is False
    with pytest.raises(ValueError, match="quick must be True, False or None"):
        resolve_quick("yes")


def test_findings_save(tmp_path):
    f = Findings("99")
    f.judge("a", "a holds", Verdict("reproduced", "1 < 2"), kind="check")
    f.judge("b", "b fails", Verdict("not reproduced", "3 > 2"), kind="check")
    path = f.save(tmp_path / "f.json")
    data = json.loads(path.read_text())
    assert [x["claim"] for x in data["claims"]] == ["a holds", "b fails"]
    assert f.save(None) is None


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_is_committed_clean_with_one_parameters_cell(path):
    nb = nbformat.read(path, as_version=4)
    tagged = [c for c in nb.cells if "parameters" in c.get("metadata", {}).get("tags", [])]
    assert len(tagged) == 1, "exactly one cell must be tagged 'parameters'"
    src = tagged[0].source
    for name in ("quick", "seed", "figures_dir", "findings_path"):
        assert re.search(rf"^{name}\s*=", src, re.M), f"parameters cell must define {name}"
    with_outputs = [
        i for i, c in enumerate(nb.cells) if c.cell_type == "code" and (c.get("outputs") or c.get("execution_count"))
    ]
    assert not with_outputs, f"cells {with_outputs} carry outputs: commit notebooks stripped"


def test_readme_test_command_is_what_ci_runs():
    ci = (ROOT / ".ci" / "run").read_text()
    readme = (ROOT / "README.md").read_text()
    command = re.search(r"^# README test command\n(.+)$", ci, re.M).group(1).strip()
    assert command in readme
    assert command in ci.split("# README test command", 1)[1]


TINY = textwrap.dedent(
    """
    quick = None
    seed = 0
    findings_path = None
    figures_dir = None
    """
)


def _tiny_notebook(folder: Path, body: str) -> Path:
    nb = nbformat.v4.new_notebook()
    params = nbformat.v4.new_code_cell(TINY)
    params.metadata["tags"] = ["parameters"]
    nb.cells = [params, nbformat.v4.new_code_cell(body)]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    path = folder / "01_tiny.ipynb"
    nbformat.write(nb, path)
    return path


def test_batch_runs_a_notebook_and_reads_its_findings(tmp_path):
    book = _tiny_notebook(
        tmp_path,
        textwrap.dedent(
            """
        from visrl.core.validation import check_int
        check_int("seed", seed, min_value=0)  # first: the failing run below imports no more (scipy: 4 CPU-s)
        from visrl.analysis.claims import Findings, Verdict
        from visrl.analysis.thesis import claims
        from visrl.core.notebook import resolve_quick
        q = resolve_quick(quick)
        f = Findings("01")
        first = claims()["claim_id"].iloc[0]  # a thesis claim: only those count in the batch's columns
        f.judge(first, None, Verdict("reproduced" if seed % 2 == 0 else "not reproduced", f"seed={seed}"))
        f.save(findings_path)
        """
        ),
    )
    out = tmp_path / "out"
    row = batch.run_one(book, {"seed": 3}, out, quick=True, kernel=None)
    assert row["result"] == "ok" and row["reproduced"] == 0 and row["not_reproduced"] == 1
    assert (out / "01_tiny.ipynb").exists() and (out / "01_tiny.findings.json").exists()
    assert oct((out / "01_tiny.ipynb").stat().st_mode & 0o777) == "0o644"
    assert not [p for p in out.iterdir() if ".tmp-" in p.name]
    bad = batch.run_one(book, {"seed": -1}, out, quick=True, kernel=None)
    assert bad["result"] == "FAILED" and "seed must be an integer" in bad["error"]
    assert not (out / "01_tiny.findings.json").exists()  # the stale one was removed
    assert (out / "01_tiny.failed.ipynb").exists() and not (out / "01_tiny.ipynb").exists()
    assert not [p for p in out.iterdir() if ".tmp-" in p.name]


def test_batch_rejects_unknown_selection_and_parameters(capsys):
    with pytest.raises(ValueError, match="--only must list notebook numbers"):
        batch.find_notebooks("77")
    with pytest.raises(SystemExit) as exc:  # in-process: the command's argument check, without a start-up
        batch.main(["-p", "no_such_parameter", "1", "--only", NOTEBOOKS[0].name[:2]])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "no selected notebook declares it" in err
    # the error names each notebook it was given to with its parameters
    assert f"{NOTEBOOKS[0].stem}: seed, figures_dir, n_runs" in err
    assert batch.parse_value("0.5") == 0.5 and batch.parse_value("True") is True and batch.parse_value("rgb") == "rgb"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_reads_as_a_chapter_with_conclusions(path):
    from visrl.core.notebook import notebook_conclusions

    conclusions = notebook_conclusions(path)
    assert len(conclusions) >= 2, "every study ends with a '**Conclusion.**' paragraph"
    for study, text in conclusions.items():
        sentences = [s for s in text.replace("e.g.", "eg").split(". ") if s.strip()]
        assert 1 <= len(sentences) <= 6, (study, text)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_no_cell_is_repeated(path):
    # a repeated cell reruns a study (notebook 06 once ran its camera study twice) and repeats its prose
    nb = json.loads(path.read_text())
    seen = {}
    for i, cell in enumerate(nb["cells"]):
        src = "".join(cell["source"]).strip()
        if len(src) > 40:
            assert src not in seen, f"{path.name}: cell {i} repeats cell {seen[src]}"
            seen[src] = i


def test_two_conclusions_under_one_heading_are_refused(tmp_path):
    from visrl.core.notebook import notebook_conclusions

    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_markdown_cell("## 1. A study"),
        nbformat.v4.new_markdown_cell("**Conclusion.** First."),
        nbformat.v4.new_markdown_cell("**Conclusion.** Second."),
    ]
    path = tmp_path / "nb.ipynb"
    nbformat.write(nb, path)
    with pytest.raises(ValueError, match="two conclusions under the heading '1. A study'"):
        notebook_conclusions(path)


def test_counter_uniform_is_splitmix64():
    # SplitMix64 seeded with 0: its first outputs are published (Vigna's splitmix64.c;
    # the same numbers Java's SplittableRandom(0) gives)
    from visrl.core.seeding import counter_uniform

    first = [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F]
    for n, z in enumerate(first):
        assert counter_uniform(0, n) == (z >> 11) * 2.0**-53


def test_counter_streams_are_uniform_and_independent_of_draw_order():
    import scipy.stats

    from visrl.core.seeding import CounterStream, counter_uniform, run_seed_sequences, stream_keys

    seqs = run_seed_sequences(7, 50)
    keys = stream_keys(seqs)
    u = np.array([[counter_uniform(k, n) for n in range(400)] for k in keys])
    assert ((u >= 0) & (u < 1)).all()
    assert scipy.stats.kstest(u.ravel(), "uniform").pvalue > 1e-3
    # neighbouring runs' streams are uncorrelated
    assert abs(np.corrcoef(u[0], u[1])[0, 1]) < 0.2
    # a stream drawn one at a time (the references) gives the kernel's numbers
    s = CounterStream(seqs[3])
    assert [s.random() for _ in range(5)] == [counter_uniform(keys[3], n) for n in range(5)]

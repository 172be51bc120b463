"""The batch's outputs: modes kept apart, rows merged, manifest, versions, kernel environment, docs."""

import json
import os
import textwrap
from pathlib import Path

import nbformat
import pandas as pd
import pytest

from visrl import batch
from visrl.analysis import cache, report
from visrl.analysis.environment import package_versions

PARAMS = textwrap.dedent(
    """
    quick = None
    seed = 0
    findings_path = None
    figures_dir = None
    """
)

# a notebook that writes findings in the v3 format, recording what its kernel's environment says (with
# the standard library alone: importing visrl, numba with it, would cost each of its kernels 1-2 CPU-s)
BODY = textwrap.dedent(
    """
    import json, os, pathlib
    if seed < 0:
        raise ValueError("seed must be an integer >= 0")
    env = {k: os.environ.get(k) for k in ("VISRL_PROGRESS", "VISRL_NO_CACHE", "VISRL_DASK_SCHEDULER")}
    claims = [
        {"claim_id": "1", "claim": "seed is even", "verdict": "reproduced" if seed % 2 == 0 else "not reproduced",
         "evidence": f"seed={seed}", "test": "parity", "p_value": None, "p_holm": None, "margin": None,
         "runs_needed": None, "robust": False, "kind": "thesis"},
        {"claim_id": "2", "claim": "not testable here", "verdict": "not tested", "evidence": "no data", "test": None,
         "p_value": None, "p_holm": None, "margin": None, "runs_needed": None, "robust": False, "kind": "thesis"},
    ]
    counts = {"thesis": {v: sum(c["verdict"] == v for c in claims)
                         for v in ("reproduced", "not reproduced", "not shown", "not tested")}}
    pathlib.Path(findings_path).write_text(json.dumps({
        "version": 3, "notebook": NAME, "quick": quick, "seed": seed, "params": {}, "env": env, "claims": claims,
        "counts": counts,
        "comparisons": [], "figures": [NAME + "_plot.png"], "result_hashes": {"final": f"{seed:064x}"}, "conclusions": {}}))
    os.makedirs(figures_dir, exist_ok=True)
    pathlib.Path(figures_dir, NAME + "_plot.png").write_bytes(f"seed {seed}".encode())
    """
)


def tiny(folder: Path, name: str) -> Path:
    nb = nbformat.v4.new_notebook()
    params = nbformat.v4.new_code_cell(PARAMS)
    params.metadata["tags"] = ["parameters"]
    nb.cells = [params, nbformat.v4.new_code_cell(f"NAME = {name!r}\n" + BODY)]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    path = folder / f"{name}.ipynb"
    nbformat.write(nb, path)
    return path


@pytest.fixture
def books(tmp_path):
    folder = tmp_path / "notebooks"
    folder.mkdir()
    return [tiny(folder, "01_a"), tiny(folder, "02_b")]


def run(books, out, quick, user=None, tmp=None, reference=False):
    declared = {b: batch.declared_parameters(b) for b in books}
    readme = tmp / "README.md"
    if not readme.exists():
        readme.write_text(f"# x\n\n{report.START}\nold\n{report.END}\n\nrest\n")
    docs, figures = tmp / "docs" / "results.md", tmp / "figures"
    return batch.run_batch(
        books,
        user or {},
        declared,
        out,
        quick,
        reference=reference,
        to=batch.Published(docs, readme, figures, tmp / "data" / "ledger" / "pinned.json"),
    )


def test_quick_and_full_never_clobber_each_other_and_rows_merge(books, tmp_path):
    out = tmp_path / "build"
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "01_stale.png").write_bytes(b"old")  # a figure the code no longer makes
    with batch.kernel_environment(no_cache=True, scheduler="tcp://10.0.0.1:8786"):
        assert run(books, out, quick=False, tmp=tmp_path, reference=True) == 0
    full = out / "full"
    full_files = {p.name: p.read_bytes() for p in full.iterdir() if p.is_file()}
    assert {"01_a.ipynb", "01_a.findings.json", "02_b.ipynb", "summary.csv", "manifest.json", "versions.json"} <= set(
        full_files
    )
    for p in full.iterdir():
        assert oct(p.stat().st_mode & 0o777) == ("0o755" if p.is_dir() else "0o644"), p
    # the reference run published exactly the figures it made
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == ["01_a_plot.png", "02_b_plot.png"]
    assert oct(full.stat().st_mode & 0o777) == "0o755"
    # the kernels saw the batch's environment
    env = json.loads((full / "01_a.findings.json").read_text())["env"]
    assert env == {"VISRL_PROGRESS": "0", "VISRL_NO_CACHE": "1", "VISRL_DASK_SCHEDULER": "tcp://10.0.0.1:8786"}
    assert "VISRL_DASK_SCHEDULER" not in os.environ  # restored afterwards

    # a quick run of one notebook, failing: the full folder is untouched
    assert run(books[:1], out, quick=True, user={"seed": -1}, tmp=tmp_path) == 1
    assert {p.name: p.read_bytes() for p in full.iterdir() if p.is_file()} == full_files
    quick = out / "quick"
    assert (quick / "01_a.failed.ipynb").exists() and not (quick / "01_a.findings.json").exists()
    assert not (quick / "02_b.ipynb").exists()
    # then a quick run of the other notebook keeps the first one's row
    assert run(books[1:], out, quick=True, user={"seed": 2}, tmp=tmp_path) == 0
    s = pd.read_csv(quick / "summary.csv")
    assert list(s.notebook) == ["01_a", "02_b"] and list(s.result) == ["FAILED", "ok"]
    assert (quick / "01_a.failed.ipynb").exists()
    assert (quick / "figures" / "02_b_plot.png").read_bytes() == b"seed 2"  # quick figures stay in the quick folder
    assert {p.name: p.read_bytes() for p in full.iterdir() if p.is_file()} == full_files

    # a full run of 02 only with another seed is not the reference: its own folder, the reference untouched
    published = {p: p.read_bytes() for p in [tmp_path / "README.md", tmp_path / "docs" / "results.md"]}
    published |= {p: p.read_bytes() for p in (tmp_path / "figures").iterdir()}
    assert run(books[1:], out, quick=False, user={"seed": 3}, tmp=tmp_path) == 0
    own = out / "full-02-seed=3"
    assert (own / "02_b.findings.json").exists() and (own / "figures" / "02_b_plot.png").read_bytes() == b"seed 3"
    assert {p.name: p.read_bytes() for p in full.iterdir() if p.is_file()} == full_files
    assert {p: p.read_bytes() for p in published} == published and len(list((tmp_path / "figures").iterdir())) == 2
    m = json.loads((full / "manifest.json").read_text())["notebooks"]
    assert m["01_a"]["seed"] == 0 and m["02_b"]["seed"] == 0
    assert json.loads((own / "manifest.json").read_text())["notebooks"]["02_b"]["seed"] == 3
    for entry in m.values():
        assert entry["commit"] is None or len(entry["commit"]) == 40
        assert entry["dirty"] in (True, False, None)
        assert entry["versions"]["numpy"] and entry["versions"]["pandas"] and "pybullet" in entry["versions"]
    versions = json.loads((full / "versions.json").read_text())
    assert versions["packages"]["pyarrow"] and versions["python"]

    # full mode wrote the docs from both notebooks and copied the glance table into the README
    doc = (tmp_path / "docs" / "results.md").read_text()
    assert "## 01_a" in doc and "## 02_b" in doc and "[02_b_plot.png](../figures/02_b_plot.png)" in doc
    readme = (tmp_path / "README.md").read_text()
    assert "old" not in readme and "| 01_a" in readme and readme.endswith("rest\n")
    assert "[docs/results.md](docs/results.md)" in readme
    assert json.loads((tmp_path / "data" / "ledger" / "pinned.json").read_text()) == {}  # none kept


def test_kernel_environment_without_options(monkeypatch):
    monkeypatch.delenv("VISRL_NO_CACHE", raising=False)
    monkeypatch.setenv("VISRL_PROGRESS", "1")
    with batch.kernel_environment(no_cache=False, scheduler=None):
        assert os.environ["VISRL_PROGRESS"] == "0" and "VISRL_NO_CACHE" not in os.environ and cache.enabled()
    assert os.environ["VISRL_PROGRESS"] == "1"


def test_kernels_share_the_cores_unless_numba_threads_are_set(monkeypatch):
    monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)
    monkeypatch.setattr(batch, "usable_cores", lambda: 8)
    with batch.kernel_environment(no_cache=False, scheduler=None, jobs=3):
        assert os.environ["NUMBA_NUM_THREADS"] == "2"  # each of 3 kernels: 8 // 3 training threads
    assert "NUMBA_NUM_THREADS" not in os.environ
    monkeypatch.setenv("NUMBA_NUM_THREADS", "5")
    with batch.kernel_environment(no_cache=False, scheduler=None, jobs=3):
        assert os.environ["NUMBA_NUM_THREADS"] == "5"


def test_scheduler_addresses():
    assert batch.check_scheduler("local") == "local" and batch.check_scheduler(None) is None
    assert batch.check_scheduler("tcp://10.1.2.3:8786") == "tcp://10.1.2.3:8786"
    assert batch.check_scheduler("myhost:8786") == "myhost:8786"
    with pytest.raises(ValueError, match="--scheduler must be 'local' or a scheduler address"):
        batch.check_scheduler("tcp://nohost")


def test_clear_cache_command(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(cache, "RESULTS_DIR", tmp_path)
    (tmp_path / "room_x.zip").write_bytes(b"x")
    assert batch.main(["--clear-cache"]) == 0
    assert not list(tmp_path.iterdir()) and "removed 1 cached result " in capsys.readouterr().out


def test_versions_cover_every_declared_dependency():
    versions = package_versions()
    for name in ("numpy", "pandas", "pybullet", "dask", "distributed", "papermill", "pytest"):
        assert name in versions
    assert versions["numpy"]


def test_scheduler_local_starts_a_cluster_for_the_kernels(capsys):
    pytest.importorskip("dask.distributed")
    from dask.distributed import Client

    with batch.kernel_environment(no_cache=False, scheduler="local"):
        address = os.environ[batch.SCHEDULER_ENV]
        with Client(address, timeout=30) as client:
            assert client.submit(sum, [1, 2]).result() == 3
            assert len(client.scheduler_info()["workers"]) == (os.cpu_count() or 1)
    assert batch.SCHEDULER_ENV not in os.environ
    assert "dashboard http" in capsys.readouterr().out


def test_two_notebooks_at_once_give_the_same_records_as_one_at_a_time(books, tmp_path):
    one, two = tmp_path / "one", tmp_path / "two"
    declared = {b: batch.declared_parameters(b) for b in books}
    for out, jobs in ((one, 1), (two, 2)):
        readme = tmp_path / f"README_{jobs}.md"
        readme.write_text(f"# x\n\n{report.START}\nold\n{report.END}\n")
        docs = tmp_path / f"docs_{jobs}" / "results.md"
        to = batch.Published(docs=docs, readme=readme)
        assert batch.run_batch(books, {"seed": 4}, declared, out, True, jobs=jobs, to=to) == 0
    for name in ("01_a.findings.json", "02_b.findings.json"):
        assert (one / "quick" / name).read_bytes() == (two / "quick" / name).read_bytes()
    cols = ["notebook", "result", "reproduced", "not_reproduced", "not_tested"]
    a = pd.read_csv(one / "quick" / "summary.csv")[cols]
    b = pd.read_csv(two / "quick" / "summary.csv")[cols]
    pd.testing.assert_frame_equal(a, b)
    m1 = json.loads((one / "quick" / "manifest.json").read_text())["notebooks"]
    m2 = json.loads((two / "quick" / "manifest.json").read_text())["notebooks"]
    assert {k: v["result_hashes"] for k, v in m1.items()} == {k: v["result_hashes"] for k, v in m2.items()}


def test_longest_first_uses_the_last_times_and_jobs_are_checked(books, tmp_path):
    a, b = books
    assert batch.longest_first(books, {"01_a": 3.0, "02_b": 9}) == [b, a]
    assert batch.longest_first(books, {"01_a": 3.0}) == [b, a]  # no time yet: first
    assert batch.longest_first(books, {}) == [a, b]  # neither in FALLBACK_ORDER: as given
    # the times come from the run folders' manifests, a later folder's winning; a damaged one counts as none
    full, quick = tmp_path / "full", tmp_path / "quick"
    batch.merge_manifest(batch.ensure_dir(full) / "manifest.json", {"01_a": {"seconds": 5.0}}, False)
    batch.merge_manifest(batch.ensure_dir(quick) / "manifest.json", {"01_a": {"seconds": 1}, "02_b": {}}, True)
    assert batch.recorded_seconds(full, quick) == {"01_a": 1.0}
    (quick / "manifest.json").write_text("{not json")
    with pytest.warns(UserWarning, match="unreadable"):
        assert batch.recorded_seconds(full, quick, tmp_path / "none") == {"01_a": 5.0}
    # a fresh folder: the thesis notebooks in the fixed order, which packs the reference batch's times
    # onto two workers in about 532 s where the order of the numbers took 602 s (the sum: 1003 CPU-s)
    real = batch.find_notebooks()
    order = batch.longest_first(real, {})
    assert [p.name[:2] for p in order] == list(batch.FALLBACK_ORDER)
    idle = {"01": 179, "02": 111, "03": 30, "04": 18, "05": 242, "06": 218, "07": 205}
    assert batch.planned_wall([idle[p.name[:2]] for p in order], 2) == 532
    assert batch.planned_wall([idle[p.name[:2]] for p in real], 2) == 602
    assert batch.planned_wall([4, 3, 3], 1) == 10 and batch.planned_wall([], 2) == 0
    for bad in (0, 65, 1.5, True, "2"):
        with pytest.raises(ValueError, match=r"jobs must be an integer in \[1, 64\]"):
            batch.run_batch(books, {}, {}, tmp_path, True, jobs=bad)

"""The main job: execute every notebook with papermill and summarise what each found.

    python -m visrl.batch                   # full mode (thesis scale), all notebooks in order
    python -m visrl.batch --quick           # CI-sized parameters
    python -m visrl.batch --only 01,03      # pick notebooks by number
    python -m visrl.batch -p seed 3         # passed to every notebook that declares `seed`
    python -m visrl.batch --no-cache        # recompute every experiment (VISRL_NO_CACHE=1)
    python -m visrl.batch --clear-cache     # delete data/results/ entries, then exit
    python -m visrl.batch --scheduler tcp://HOST:8786   # sweeps on a Dask cluster
    python -m visrl.batch --scheduler local # a LocalCluster, one worker per core
    python -m visrl.batch --jobs 1          # one notebook at a time (default: one per core)

Full and quick runs write to separate folders, ``build/notebooks/full/`` and
``build/notebooks/quick/`` (git-ignored): the executed notebooks, each one's findings JSON,
``summary.csv`` (one row per notebook; a run updates the rows of the notebooks it ran and keeps
the others), ``manifest.json`` (per notebook: the SHA-256 of its key result frames, seed,
commit, package versions) and ``versions.json`` (the environment of the last run). A run never
touches the other mode's folder, nor the files of notebooks it was not asked to run. Full mode
also writes ``figures/`` (the notebooks do), ``docs/results.md`` and the README's "results at a
glance" table. Every file is written under a temporary name and renamed when complete (mode
0644), so an interrupted batch leaves no half-written file behind. The batch exits non-zero if
a notebook failed.

Notebooks run ``--jobs`` at a time (default: one per usable core), each in its own process
and kernel, longest first (by the last run's times in ``summary.csv``); a notebook's results
do not depend on what runs beside it, only its wall time does. Its records are merged as soon
as it finishes.

The kernels inherit ``VISRL_PROGRESS=0`` (no progress bars in executed notebooks),
``VISRL_NO_CACHE=1`` with ``--no-cache`` and ``VISRL_DASK_SCHEDULER`` with ``--scheduler``.
"""

from __future__ import annotations

import argparse
import ast
import concurrent.futures
import contextlib
import datetime
import importlib.metadata
import json
import os
import platform
import re
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pandas as pd

from visrl.analysis import cache, report
from visrl.core.io import FILE_MODE, atomic_write, ensure_dir, publish, temp_path

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
OUTPUT = ROOT / "build" / "notebooks"
DOCS = ROOT / "docs" / "results.md"
README = ROOT / "README.md"
SCHEDULER_ENV = "VISRL_DASK_SCHEDULER"
SUMMARY_COLUMNS = [
    "notebook",
    "mode",
    "seconds",
    "result",
    "reproduced",
    "not_reproduced",
    "not_shown",
    "not_tested",
    "finished",
    "not_reproduced_names",
    "error",
]


def parse_value(text: str):
    """``-p`` values: Python literals (numbers, True, None, lists, quoted strings), else a string."""
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def find_notebooks(only: str | None = None, folder: Path = NOTEBOOKS) -> list[Path]:
    books = sorted(folder.glob("[0-9][0-9]_*.ipynb"))
    if only is None:
        return books
    numbers = {b.name[:2]: b for b in books}
    wanted = [w.strip() for w in only.split(",") if w.strip()]
    unknown = [w for w in wanted if w.zfill(2) not in numbers]
    if unknown or not wanted:
        raise ValueError(f"--only must list notebook numbers from {', '.join(sorted(numbers))}; got {only!r}")
    return [numbers[w.zfill(2)] for w in sorted(set(w.zfill(2) for w in wanted))]


def declared_parameters(notebook: Path) -> dict[str, str]:
    """The notebook's parameters (papermill) and their default values as written."""
    import papermill  # deferred: heavy (nbconvert, jupyter_client) and only needed to run notebooks

    return {name: p.get("default") for name, p in papermill.inspect_notebook(str(notebook)).items()}


def mode_dir(output_dir: str | os.PathLike, quick: bool) -> Path:
    """The folder of one mode's results: ``<output_dir>/quick`` or ``<output_dir>/full``."""
    return Path(output_dir) / ("quick" if quick else "full")


# -- environment records


def _requirement_names() -> list[str]:
    """Names of the package's declared dependencies (all extras included), with the extras
    that are distributions of their own (dask[distributed] -> dask, distributed)."""
    specs: list[str] = []
    pyproject = ROOT / "pyproject.toml"
    if pyproject.exists():  # a source checkout: the declaration itself
        import tomllib  # stdlib; only needed here

        project = tomllib.loads(pyproject.read_text()).get("project", {})
        specs = list(project.get("dependencies", []))
        for extra in project.get("optional-dependencies", {}).values():
            specs += extra
    else:  # an installed package
        with contextlib.suppress(importlib.metadata.PackageNotFoundError):
            specs = [s.split(";")[0] for s in importlib.metadata.requires("visrl") or []]
    names: list[str] = []
    for spec in specs:
        m = re.match(r"\s*([A-Za-z0-9_.\-]+)\s*(?:\[([^\]]*)\])?", spec)
        if not m:
            continue
        names.append(m.group(1))
        names += [e.strip() for e in (m.group(2) or "").split(",") if e.strip()]
    return list(dict.fromkeys(names))


def package_versions() -> dict[str, str | None]:
    """Installed version of every dependency (``None`` if not installed), via importlib.metadata."""
    out = {}
    for name in _requirement_names():
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def git_state(root: Path = ROOT) -> dict:
    """``{"commit": sha or None, "dirty": bool or None}`` of the checkout the batch runs from."""

    def git(*args):
        return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=30, check=True).stdout

    try:
        commit = git("rev-parse", "HEAD").strip()
        dirty = bool(git("status", "--porcelain").strip())
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return {"commit": commit, "dirty": dirty}


def environment_record() -> dict:
    return {
        "python": platform.python_version(),
        "platform": platform.platform(terse=True),
        "packages": package_versions(),
    }


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


# -- one notebook


def run_one(
    notebook: Path, params: dict, out_dir: Path, quick: bool, kernel: str | None, progress_bar: bool = True
) -> dict:
    """Execute ``notebook`` into ``out_dir`` (the mode's folder) and return its summary row.

    Success leaves ``<stem>.ipynb`` and ``<stem>.findings.json``; failure leaves only
    ``<stem>.failed.ipynb`` (the stale results of this notebook in this mode are removed, so
    nothing reports a previous run). Other notebooks' files are never touched.
    """
    import papermill  # deferred: heavy (nbconvert, jupyter_client) and only needed to run notebooks

    out_dir = ensure_dir(out_dir)
    target = out_dir / notebook.name
    failed = out_dir / f"{notebook.stem}.failed.ipynb"
    findings = out_dir / f"{notebook.stem}.findings.json"
    previous = findings.read_bytes() if findings.exists() else None  # restored if interrupted
    findings.unlink(missing_ok=True)  # never report a previous run's findings
    tmp_nb = temp_path(target)
    parameters = {"quick": quick, "findings_path": str(findings), **params}
    start = time.perf_counter()
    result, error = "ok", ""
    try:
        papermill.execute_notebook(
            str(notebook),
            str(tmp_nb),
            parameters=parameters,
            cwd=str(notebook.parent),
            kernel_name=kernel,
            progress_bar=progress_bar,
        )
        if not findings.exists():
            result, error = "FAILED", "notebook wrote no findings"
    except KeyboardInterrupt:
        tmp_nb.unlink(missing_ok=True)
        if previous is not None:
            atomic_write(findings, previous)
        else:
            findings.unlink(missing_ok=True)
        raise
    except Exception as exc:  # a failing notebook is reported, the batch goes on
        message = str(exc).strip()
        result, error = "FAILED", f"{type(exc).__name__}: {message.splitlines()[-1] if message else ''}"
    seconds = time.perf_counter() - start
    data = None
    if result == "ok":
        try:
            data = report.read_findings(findings)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            result, error = "FAILED", f"findings JSON unreadable ({type(exc).__name__}: {exc})"
    final = target if result == "ok" else failed
    if tmp_nb.exists() and tmp_nb.stat().st_size:
        _name_output(tmp_nb, final)
        publish(tmp_nb, final)
    tmp_nb.unlink(missing_ok=True)
    (failed if result == "ok" else target).unlink(missing_ok=True)
    if result != "ok":
        findings.unlink(missing_ok=True)
    else:
        os.chmod(findings, FILE_MODE)  # however the notebook wrote it
    counts = report.verdict_counts(data)
    not_reproduced = [
        c.get("claim", "")
        for c in (data or {}).get("claims", [])
        if c.get("verdict") == "not reproduced" and report.claim_kind(c) == "thesis"
    ]
    return {
        "notebook": notebook.stem,
        "mode": "quick" if quick else "full",
        "seconds": round(seconds, 1),
        "result": result,
        "reproduced": counts["reproduced"],
        "not_reproduced": counts["not reproduced"],
        "not_shown": counts["not shown"],
        "not_tested": counts["not tested"],
        "finished": _now(),
        "not_reproduced_names": "; ".join(not_reproduced),
        "error": error,
        "_findings": data,
    }


def _name_output(tmp: Path, final: Path) -> None:
    """Record the final name, not the temporary one, as papermill's output path."""
    import nbformat  # deferred with papermill (its dependency)

    with contextlib.suppress(Exception):  # cosmetic: a notebook papermill half-wrote stays as it is
        nb = nbformat.read(tmp, as_version=4)
        nb.metadata.setdefault("papermill", {})["output_path"] = str(final)
        nbformat.write(nb, tmp)


# -- the mode folder's records, merged per notebook


def read_summary(path: Path) -> list[dict]:
    if not path.exists():
        return []
    try:
        frame = pd.read_csv(path, keep_default_na=False)
        return frame.to_dict("records")
    except Exception as exc:  # damaged: start a new one (the findings JSONs are still there)
        warnings.warn(f"{path} unreadable ({type(exc).__name__}: {exc}); writing a new one", stacklevel=2)
        return []


def merge_summary(path: Path, rows: list[dict]) -> pd.DataFrame:
    """Write ``summary.csv``: the previous rows of notebooks not in ``rows``, and ``rows``."""
    new = {r["notebook"] for r in rows}
    kept = [r for r in read_summary(path) if r.get("notebook") not in new]
    clean = [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows]
    frame = pd.DataFrame(kept + clean)
    frame = frame.reindex(columns=SUMMARY_COLUMNS + [c for c in frame.columns if c not in SUMMARY_COLUMNS])
    frame = frame.sort_values("notebook", kind="stable").reset_index(drop=True)
    atomic_write(path, frame.to_csv(index=False))
    return frame


def read_json(path: Path) -> dict:
    if not path.exists():
        return {}
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        warnings.warn(f"{path} unreadable ({type(exc).__name__}: {exc}); writing a new one", stacklevel=2)
        return {}


def manifest_entry(row: dict, params: dict, defaults: dict, git: dict, env: dict) -> dict:
    """Per notebook: result hashes (from its findings), seed, commit, dirty flag, versions."""
    f = row.get("_findings") or {}
    seed = f.get("seed")
    if seed is None:
        seed = params.get("seed", parse_value(str(defaults.get("seed"))) if "seed" in defaults else None)
    return {
        "result": row["result"],
        "finished": row["finished"],
        "seconds": row["seconds"],
        "seed": seed,
        "params": params,
        "result_hashes": f.get("result_hashes", {}),
        "figures": f.get("figures", []),
        "commit": git["commit"],
        "dirty": git["dirty"],
        "python": env["python"],
        "versions": env["packages"],
    }


def merge_manifest(path: Path, entries: dict, quick: bool) -> dict:
    """Write ``manifest.json``: previous entries of other notebooks kept, ``entries`` updated."""
    manifest = read_json(path)
    books = manifest.get("notebooks", {}) if isinstance(manifest.get("notebooks"), dict) else {}
    books.update(entries)
    manifest = {"mode": "quick" if quick else "full", "updated": _now(), "notebooks": dict(sorted(books.items()))}
    atomic_write(path, json.dumps(manifest, indent=2, sort_keys=False, default=str) + "\n")
    return manifest


def write_docs(out: Path, summary: pd.DataFrame, manifest: dict, env: dict, docs: Path, readme: Path) -> None:
    """Full mode: ``docs/results.md`` from every full-mode findings JSON, and the README's glance table."""
    rows = summary.to_dict("records")
    glance = report.write_results_doc(out, docs, rows, manifest, env)
    report.update_readme(readme, glance, link=os.path.relpath(docs, readme.parent))
    # the evidence tests/test_pinned.py re-judges, beside the docs (data/ledger/ of the same project)
    pinned = Path(docs).resolve().parent.parent / report.PINNED_JSON.relative_to(report.PROJECT_ROOT)
    report.write_pinned(out, pinned, manifest)
    print(f"wrote {docs}, the glance table in {readme.name} and {pinned}")


# -- environment for the kernels


@contextlib.contextmanager
def kernel_environment(no_cache: bool, scheduler: str | None):
    """Set the variables the notebook kernels inherit; start a LocalCluster for ``local``."""
    saved = dict(os.environ)
    try:
        with contextlib.ExitStack() as stack:
            os.environ["VISRL_PROGRESS"] = "0"
            os.environ["VISRL_STATIC_WIDGETS"] = "1"  # executed notebooks keep each widget's default figure
            if no_cache:
                os.environ[cache.ENV_DISABLE] = "1"
            if scheduler == "local":
                # deferred: dask.distributed is heavy and only needed with --scheduler local
                from dask.distributed import LocalCluster

                n = os.cpu_count() or 1
                cluster = stack.enter_context(LocalCluster(n_workers=n, threads_per_worker=1, processes=True))
                print(
                    f"Dask LocalCluster: {n} workers, scheduler {cluster.scheduler_address}, dashboard {cluster.dashboard_link}",
                    flush=True,
                )
                os.environ[SCHEDULER_ENV] = cluster.scheduler_address
            elif scheduler:
                os.environ[SCHEDULER_ENV] = scheduler
            yield
    finally:
        os.environ.clear()
        os.environ.update(saved)


def check_jobs(jobs) -> int:
    """``jobs`` as a count of notebooks run at once (1 .. 64)."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or not 1 <= jobs <= 64:
        raise ValueError(f"--jobs must be a whole number of notebooks run at once, 1 to 64; got {jobs!r}")
    return jobs


def check_scheduler(address: str | None) -> str | None:
    if address is None or address == "local":
        return address
    if not re.fullmatch(r"([a-z]+://)?[^\s/]+:\d+", address):
        raise ValueError(f"--scheduler must be 'local' or a scheduler address such as tcp://HOST:8786; got {address!r}")
    return address


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity where the platform tells)."""
    with contextlib.suppress(AttributeError):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def longest_first(books, previous: list[dict]) -> list:
    """``books`` ordered by their last recorded run time, longest first (unknown ones first, in order)."""
    seconds = {}
    for r in previous:
        with contextlib.suppress(TypeError, ValueError):
            seconds[r.get("notebook")] = float(r.get("seconds"))
    return sorted(books, key=lambda b: -seconds.get(b.stem, float("inf")))


def run_batch(
    books,
    user: dict,
    declared: dict,
    output_dir: Path,
    quick: bool,
    kernel: str | None = None,
    docs: Path = DOCS,
    readme: Path = README,
    jobs: int = 1,
) -> int:
    """Run ``books`` into the mode's folder (``jobs`` at a time), merge the records, and (full
    mode) write the docs."""
    jobs = check_jobs(jobs)
    out = ensure_dir(mode_dir(output_dir, quick))
    git, env = git_state(), environment_record()
    atomic_write(out / "versions.json", json.dumps({**env, **git, "written": _now()}, indent=2) + "\n")
    rows, entries = [], {}
    summary = None
    order = longest_first(books, read_summary(out / "summary.csv")) if jobs > 1 else list(books)
    params_of = {b: {k: v for k, v in user.items() if k in declared[b]} for b in books}

    def finished(book, row):
        nonlocal summary
        rows.append(row)
        entries[book.stem] = manifest_entry(row, params_of[book], declared[book], git, env)
        summary = merge_summary(out / "summary.csv", rows)  # after each notebook: an interrupt keeps them
        merge_manifest(out / "manifest.json", {book.stem: entries[book.stem]}, quick)
        print(f"--- {book.stem}: {row['result']} in {row['seconds']} s {row['error']}", flush=True)

    start = time.perf_counter()
    try:
        if jobs == 1:
            for book in order:
                print(f"\n=== {book.name} ({'quick' if quick else 'full'}) {params_of[book] or ''}", flush=True)
                finished(book, run_one(book, params_of[book], out, quick, kernel))
        else:
            print(f"{len(order)} notebooks, {jobs} at a time, longest first", flush=True)
            with concurrent.futures.ProcessPoolExecutor(max_workers=jobs) as pool:
                running = {}
                for book in order:
                    running[pool.submit(run_one, book, params_of[book], out, quick, kernel, False)] = book
                for done in concurrent.futures.as_completed(running):
                    finished(running[done], done.result())
    except KeyboardInterrupt:
        print("\ninterrupted: notebooks already finished are kept; the ones running were discarded", file=sys.stderr)
        return 130
    wall = time.perf_counter() - start
    rows.sort(key=lambda r: r["notebook"])
    mine = pd.DataFrame([{k: v for k, v in r.items() if not k.startswith("_")} for r in rows])
    print("\nSummary\n" + mine.drop(columns=["error", "not_reproduced_names", "finished"]).to_string(index=False))
    print(f"\n{len(rows)} notebooks in {wall:.0f} s wall time ({jobs} at a time)")
    for row in rows:
        if row["not_reproduced_names"]:
            print(f"\n{row['notebook']}: thesis claims not reproduced here")
            for name in row["not_reproduced_names"].split("; "):
                print(f"  - {name}")
    print(f"\nall {'quick' if quick else 'full'}-mode results: {out / 'summary.csv'}")
    if not quick and summary is not None:
        write_docs(out, summary, read_json(out / "manifest.json"), env, docs, readme)
    failed = [r for r in rows if r["result"] != "ok"]
    for row in failed:
        print(f"{row['notebook']}: {row['error']}", file=sys.stderr)
    return 1 if failed else 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m visrl.batch", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="CI-sized parameters instead of the thesis' scale")
    ap.add_argument("--only", help="comma-separated notebook numbers, e.g. 01,03")
    ap.add_argument(
        "-p",
        "--parameter",
        nargs=2,
        action="append",
        default=[],
        metavar=("NAME", "VALUE"),
        help="parameter passed to every notebook that declares it (repeatable)",
    )
    ap.add_argument(
        "--output-dir",
        type=Path,
        default=OUTPUT,
        help=f"results root; each mode writes its own subfolder full/ or quick/ (default {OUTPUT.relative_to(ROOT)})",
    )
    ap.add_argument(
        "--kernel", default=None, help="Jupyter kernel name (default: the notebook's, i.e. this environment's python3)"
    )
    ap.add_argument(
        "--no-cache",
        action="store_true",
        help=f"recompute every experiment: no cache reads or writes ({cache.ENV_DISABLE}=1)",
    )
    ap.add_argument(
        "--clear-cache", action="store_true", help="delete the cached experiment results (data/results/) and exit"
    )
    ap.add_argument(
        "--scheduler",
        metavar="ADDRESS|local",
        help=f"send the notebooks' sweeps to this Dask scheduler (sets {SCHEDULER_ENV}); "
        "'local' starts a LocalCluster with one worker per core",
    )
    ap.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="notebooks run at once, each in its own process (default: one per usable core, "
        f"here {usable_cores()}; 1 with --scheduler)",
    )
    ap.add_argument(
        "--docs-only",
        action="store_true",
        help="rewrite docs/results.md and the README's glance table from the last full run's results, run nothing",
    )
    args = ap.parse_args(argv)
    if args.docs_only:
        out = args.output_dir / "full"
        if not (out / "summary.csv").exists():
            ap.error(f"--docs-only needs a full run's results in {out}; run python -m visrl.batch first")
        summary = pd.read_csv(out / "summary.csv", keep_default_na=False)
        write_docs(out, summary, read_json(out / "manifest.json"), read_json(out / "versions.json"), DOCS, README)
        return 0
    if args.clear_cache:
        n = cache.clear()
        print(f"removed {n} cached result{'s' if n != 1 else ''} from {cache.RESULTS_DIR}")
        return 0
    try:
        books = find_notebooks(args.only)
        scheduler = check_scheduler(args.scheduler)
        # with a Dask scheduler the sweeps already spread over its workers: one notebook at a time
        default_jobs = 1 if scheduler else min(usable_cores(), len(books) or 1)
        jobs = check_jobs(default_jobs if args.jobs is None else args.jobs)
    except ValueError as exc:
        ap.error(str(exc))
    if not books:
        ap.error(f"no notebooks found in {NOTEBOOKS}")
    user = {name: parse_value(value) for name, value in args.parameter}
    for reserved in ("quick", "findings_path"):
        if reserved in user:
            ap.error(f"-p {reserved} is set by the batch itself (use --quick)")
    declared = {b: declared_parameters(b) for b in books}
    for name in user:
        if not any(name in d for d in declared.values()):
            allowed = sorted(set().union(*declared.values()) - {"quick", "findings_path"})
            ap.error(f"-p {name}: no selected notebook declares it; declared parameters: {', '.join(allowed)}")
    with kernel_environment(args.no_cache, scheduler):
        return run_batch(books, user, declared, args.output_dir, args.quick, args.kernel, jobs=jobs)


if __name__ == "__main__":
    sys.exit(main())

"""The main job: execute every notebook with papermill and summarise what each found.

Only the reference run (every notebook, full mode, default parameters) writes ``<output-dir>/full/`` and, if every
notebook succeeded, ``figures/`` (exactly the figures it made), ``docs/results.md`` and the README's glance table. Any
other run writes to a folder of its own (:func:`run_dir`). A run folder holds the executed notebooks, their findings
JSONs and figures, ``summary.csv`` and ``manifest.json`` (merged per notebook, so a partial run keeps the other
notebooks' rows) and ``versions.json``. Every file is written atomically (mode 0644); the batch exits non-zero if a
notebook failed.

Notebooks run ``--jobs`` at a time, each in its own process and kernel, longest first (by the last run's times); a
notebook's results do not depend on what runs beside it. The kernels inherit ``VISRL_PROGRESS=0``, ``VISRL_NO_CACHE=1``
with ``--no-cache`` and ``VISRL_DASK_SCHEDULER`` with ``--scheduler``.
"""

from __future__ import annotations

import argparse
import ast
import concurrent.futures
import contextlib
import datetime
import hashlib
import json
import multiprocessing
import os
import queue
import re
import shutil
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from unittest import mock

import pandas as pd

from visrl.analysis import cache, report
from visrl.analysis.cluster import SCHEDULER_ENV, local_cluster
from visrl.analysis.environment import environment_record, git_state
from visrl.analysis.verdicts import VERDICTS
from visrl.core.io import FILE_MODE, atomic_write, ensure_dir, publish, temp_path
from visrl.core.notebook import FIGURE_SUFFIXES, FIGURES_DIR
from visrl.core.progress import BatchProgress
from visrl.core.validation import check_int

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
OUTPUT = ROOT / "build" / "notebooks"
DOCS = ROOT / "docs" / "results.md"
README = ROOT / "README.md"
#: summary.csv's verdict columns: thesis claims per verdict ("not shown" -> not_shown)
VERDICT_COLUMNS = {v: v.replace(" ", "_") for v in VERDICTS}
SUMMARY_COLUMNS = ["notebook", "mode", "seconds", "result", *VERDICT_COLUMNS.values()]
SUMMARY_COLUMNS += ["finished", "not_reproduced_names", "error"]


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
    import papermill  # deferred: heavy (nbconvert, jupyter_client) and only needed to run notebooks

    return {name: p.get("default") for name, p in papermill.inspect_notebook(str(notebook)).items()}


def run_dir(output_dir: str | os.PathLike, quick: bool, reference: bool, books=(), user: dict | None = None) -> Path:
    """``full/`` for the reference run, ``quick/`` for quick runs, else a folder named for the run,
    ``full-<numbers>[-<name>=<value>...]``."""
    if quick:
        return Path(output_dir) / "quick"
    if reference:
        return Path(output_dir) / "full"
    name = "full-" + "_".join(b.name[:2] for b in books) + "".join(f"-{k}={v}" for k, v in (user or {}).items())
    name = re.sub(r"[^A-Za-z0-9._=+,-]+", "_", name)
    if len(name) > 80:  # many or long values: a readable start and a hash of the whole
        name = name[:60] + "-" + hashlib.sha1(name.encode()).hexdigest()[:10]
    return Path(output_dir) / name


def is_reference(books, quick: bool, user: dict) -> bool:
    return not quick and not user and list(books) == find_notebooks()


def publish_figures(made: Path, figures: Path) -> None:
    """Make ``figures`` hold exactly the figures the reference run made: new or changed files copied
    in atomically, unchanged ones left alone, the ones no longer made removed."""
    new = {p.name: p for p in made.iterdir() if p.suffix in FIGURE_SUFFIXES} if made.exists() else {}
    changed = [n for n in sorted(new) if not (old := figures / n).exists() or old.read_bytes() != new[n].read_bytes()]
    for name in changed:
        atomic_write(figures / name, new[name].read_bytes())
    gone = sorted(p.name for p in figures.glob("*") if p.suffix in FIGURE_SUFFIXES and p.name not in new)
    for name in gone:
        (figures / name).unlink()
    removed = f"; removed {len(gone)} no longer made: {', '.join(gone)}" if gone else ""
    print(f"{figures}: {len(new)} figures, {len(changed)} new or changed{removed}")


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def run_one(notebook: Path, params: dict, out_dir: Path, quick: bool, kernel: str | None) -> dict:
    """Execute ``notebook`` into ``out_dir`` and return its summary row. Success leaves ``<stem>.ipynb`` and
    ``<stem>.findings.json``, failure only ``<stem>.failed.ipynb`` (so nothing reports a previous run)."""
    import papermill  # deferred: heavy (nbconvert, jupyter_client) and only needed to run notebooks

    from visrl import engine  # deferred with papermill (it registers papermill's engine)

    def on_cell(k: int, n: int) -> None:  # in a batch worker: code cell k of n starts, for the batch's display
        _events.put((notebook.stem, k, n))

    out_dir = ensure_dir(out_dir)
    target = out_dir / notebook.name
    failed = out_dir / f"{notebook.stem}.failed.ipynb"
    findings = out_dir / f"{notebook.stem}.findings.json"
    previous = findings.read_bytes() if findings.exists() else None  # restored if interrupted
    findings.unlink(missing_ok=True)  # never report a previous run's findings
    tmp_nb = temp_path(target)
    parameters = {"quick": quick, "findings_path": str(findings), "figures_dir": str(out_dir / "figures"), **params}
    start = time.perf_counter()
    result, error = "ok", ""
    try:
        papermill.execute_notebook(
            str(notebook),
            str(tmp_nb),
            parameters=parameters,
            cwd=str(notebook.parent),
            kernel_name=kernel,
            engine_name=engine.NAME,
            progress_bar=False,  # the batch's display shows the cells
            report=on_cell if _events is not None else None,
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
            os.chmod(findings, FILE_MODE)  # however the notebook wrote it
        except (OSError, ValueError, KeyError, TypeError) as exc:
            result, error = "FAILED", f"findings JSON unreadable ({type(exc).__name__}: {exc})"
    final, stale = (target, failed) if result == "ok" else (failed, target)
    if tmp_nb.exists() and tmp_nb.stat().st_size:
        _name_output(tmp_nb, final)
        publish(tmp_nb, final)
    for path in (tmp_nb, stale) if result == "ok" else (tmp_nb, stale, findings):
        path.unlink(missing_ok=True)
    counts = report.verdict_counts(data)
    claims = (data or {}).get("claims", [])
    not_reproduced = [c["claim"] for c in claims if c["verdict"] == "not reproduced" and c["kind"] == "thesis"]
    row = {"notebook": notebook.stem, "mode": "quick" if quick else "full", "seconds": round(seconds, 1)}
    row |= {"result": result, **{col: counts[v] for v, col in VERDICT_COLUMNS.items()}, "finished": _now()}
    return row | {"not_reproduced_names": "; ".join(not_reproduced), "error": error, "_findings": data}


_events = None  # in a batch worker: the queue that carries (notebook, k, n) cell events to the display


def _start_worker(events) -> None:
    global _events
    _events = events


def _name_output(tmp: Path, final: Path) -> None:
    """Record the final name, not the temporary one, as papermill's output path."""
    import nbformat  # deferred with papermill (its dependency)

    with contextlib.suppress(Exception):  # cosmetic: a notebook papermill half-wrote stays as it is
        nb = nbformat.read(tmp, as_version=4)
        nb.metadata.setdefault("papermill", {})["output_path"] = str(final)
        nbformat.write(nb, tmp)


def _read_record(path: Path, parse, empty):
    """``parse(path)``, or ``empty`` when the file is missing or damaged (a new one is then written:
    the findings JSONs are still there)."""
    if not path.exists():
        return empty
    try:
        return parse(path)
    except Exception as exc:
        warnings.warn(f"{path} unreadable ({type(exc).__name__}: {exc}); writing a new one", stacklevel=3)
        return empty


def read_json(path: Path) -> dict:
    return _read_record(path, lambda p: json.loads(p.read_text()), {})


def merge_summary(path: Path, rows: list[dict]) -> pd.DataFrame:
    new = {r["notebook"] for r in rows}
    old = _read_record(path, lambda p: pd.read_csv(p, keep_default_na=False).to_dict("records"), [])
    kept = [r for r in old if r.get("notebook") not in new]
    frame = pd.DataFrame(kept + [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows])
    frame = frame.reindex(columns=SUMMARY_COLUMNS + [c for c in frame.columns if c not in SUMMARY_COLUMNS])
    frame = frame.sort_values("notebook", kind="stable").reset_index(drop=True)
    atomic_write(path, frame.to_csv(index=False))
    return frame


def manifest_entry(row: dict, params: dict, defaults: dict, git: dict, env: dict) -> dict:
    f = row.get("_findings") or {}
    seed = f.get("seed")
    if seed is None:
        seed = params.get("seed", parse_value(str(defaults.get("seed"))) if "seed" in defaults else None)
    entry = {k: row[k] for k in ("result", "finished", "seconds")} | {"seed": seed, "params": params}
    entry |= {"result_hashes": f.get("result_hashes", {}), "figures": f.get("figures", [])}
    return entry | git | {"python": env["python"], "versions": env["packages"]}  # git: commit and dirty


def merge_manifest(path: Path, entries: dict, quick: bool) -> None:
    books = read_json(path).get("notebooks", {})
    books = {**(books if isinstance(books, dict) else {}), **entries}
    manifest = {"mode": "quick" if quick else "full", "updated": _now(), "notebooks": dict(sorted(books.items()))}
    atomic_write(path, json.dumps(manifest, indent=2, default=str) + "\n")


@dataclass(frozen=True)
class Published:
    """Where the reference run publishes (the tests point it at a temporary folder)."""

    docs: Path = DOCS
    readme: Path = README
    figures: Path = FIGURES_DIR
    pinned: Path = report.PINNED_JSON


def write_docs(out: Path, summary: pd.DataFrame, manifest: dict, env: dict, to: Published = Published()) -> None:
    """The reference run's ``docs/results.md``, README glance table and pinned verdicts (tests/test_pinned.py)."""
    glance = report.write_results_doc(out, to.docs, summary.to_dict("records"), manifest, env, to.figures)
    report.update_readme(to.readme, glance, link=os.path.relpath(to.docs, to.readme.parent))
    report.write_pinned(out, to.pinned, manifest)
    print(f"wrote {to.docs}, the glance table in {to.readme.name} and {to.pinned}")


@contextlib.contextmanager
def kernel_environment(no_cache: bool, scheduler: str | None, jobs: int = 1):
    """The kernels' environment variables, the old ones restored afterwards (``mock.patch.dict`` does that)."""
    # VISRL_STATIC_WIDGETS: executed notebooks keep each widget's default figure
    with contextlib.ExitStack() as stack, mock.patch.dict(os.environ, VISRL_PROGRESS="0", VISRL_STATIC_WIDGETS="1"):
        # the training threads of each of the ``jobs`` kernels: their share of the cores, unless set
        os.environ.setdefault("NUMBA_NUM_THREADS", str(max(1, usable_cores() // jobs)))
        if no_cache:
            os.environ[cache.ENV_DISABLE] = "1"
        if scheduler == "local":
            os.environ[SCHEDULER_ENV] = stack.enter_context(local_cluster()).scheduler_address
        elif scheduler:
            os.environ[SCHEDULER_ENV] = scheduler
        yield


def check_scheduler(address: str | None) -> str | None:
    if address is None or address == "local":
        return address
    if not re.fullmatch(r"([a-z]+://)?[^\s/]+:\d+", address):
        raise ValueError(f"--scheduler must be 'local' or a scheduler address such as tcp://HOST:8786; got {address!r}")
    return address


def usable_cores() -> int:
    with contextlib.suppress(AttributeError):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


#: the order of the notebooks no run has timed yet (a fresh output folder): longest first by the reference batch's times
#: (idle 2-core machine, 2026-12-20: 05 242 s, 06 218, 07 205, 01 179, 02 111, 03 30, 04 18), which two workers take
#: 532 s to run in this order, 602 s in the order of the numbers (it took 10 min 8 s): tests/test_batch.py
FALLBACK_ORDER = ("05", "06", "07", "01", "02", "03", "04")


def recorded_seconds(*folders: Path) -> dict[str, float]:
    """Each notebook's last run time in these run folders' manifests (a later folder wins)."""
    seconds = {}
    for folder in folders:
        books = read_json(folder / "manifest.json").get("notebooks")
        for stem, entry in (books if isinstance(books, dict) else {}).items():
            with contextlib.suppress(KeyError, TypeError, ValueError):
                seconds[stem] = float(entry["seconds"])
    return {k: v for k, v in seconds.items() if v == v}


def longest_first(books, seconds: dict[str, float]) -> list:
    """``books`` by their recorded run time, longest first, so that no long notebook starts last while the other
    workers idle; the ones without a time go first, in :data:`FALLBACK_ORDER` (one not listed there before them)."""

    def key(book):
        if book.stem in seconds:
            return 1, -seconds[book.stem]
        return 0, FALLBACK_ORDER.index(book.name[:2]) if book.name[:2] in FALLBACK_ORDER else -1

    return sorted(books, key=key)


def planned_wall(seconds: list[float], jobs: int) -> float:
    """The wall time of notebooks taking ``seconds``, handed out in that order to ``jobs`` workers."""
    free = [0.0] * jobs
    for s in seconds:
        free[free.index(min(free))] += s
    return max(free, default=0.0)


def run_batch(
    books,
    user: dict,
    declared: dict,
    output_dir: Path,
    quick: bool,
    kernel: str | None = None,
    jobs: int = 1,
    reference: bool = False,
    to: Published = Published(),
) -> int:
    """Run ``books`` into the run's folder, ``jobs`` at a time, and merge the records; the ``reference`` run then
    publishes its figures, docs, glance table and pinned verdicts ``to`` their places, if every notebook succeeded."""
    jobs = check_int("jobs", jobs, min_value=1, max_value=64)
    out = ensure_dir(run_dir(output_dir, quick, reference, books, user))
    if reference:  # the reference's figures are made afresh, so it knows which ones it no longer makes
        shutil.rmtree(out / "figures", ignore_errors=True)
    git, env = git_state(), environment_record()
    atomic_write(out / "versions.json", json.dumps({**env, **git, "written": _now()}, indent=2) + "\n")
    rows, summary = [], None
    # a full run's times: this folder's, else the reference run's
    seconds = recorded_seconds(*([] if quick else [Path(output_dir) / "full"]), out)
    order = longest_first(books, seconds) if jobs > 1 else list(books)
    params_of = {b: {k: v for k, v in user.items() if k in declared[b]} for b in books}

    def finished(book, row):
        nonlocal summary
        rows.append(row)
        summary = merge_summary(out / "summary.csv", rows)  # after each notebook: an interrupt keeps them
        entry = manifest_entry(row, params_of[book], declared[book], git, env)
        merge_manifest(out / "manifest.json", {book.stem: entry}, quick)
        shown.finished(book.stem, row["result"] == "ok", row["seconds"], row["error"])

    mode = "quick" if quick else "full"
    print(f"{len(order)} notebooks ({mode} mode), {jobs} at a time{', longest first' if jobs > 1 else ''}", flush=True)
    if all(b.stem in seconds for b in order):
        print(f"  {planned_wall([seconds[b.stem] for b in order], jobs):.0f} s by the last times", flush=True)
    for book in order:
        if params_of[book]:
            print(f"  {book.stem}: {params_of[book]}", flush=True)
    start = time.perf_counter()
    events = multiprocessing.get_context().Queue()
    try:
        with (
            BatchProgress([b.stem for b in order], {b.stem: seconds.get(b.stem) for b in order}) as shown,
            concurrent.futures.ProcessPoolExecutor(jobs, initializer=_start_worker, initargs=(events,)) as pool,
        ):
            running = {pool.submit(run_one, book, params_of[book], out, quick, kernel): book for book in order}
            while running:
                done, _ = concurrent.futures.wait(running, timeout=0.5, return_when=concurrent.futures.FIRST_COMPLETED)
                with contextlib.suppress(queue.Empty):
                    while True:
                        shown.cell(*events.get_nowait())
                for future in done:
                    finished(running.pop(future), future.result())
                shown.tick()
    except KeyboardInterrupt:
        print("\ninterrupted: notebooks already finished are kept; the ones running were discarded", file=sys.stderr)
        return 130
    wall = time.perf_counter() - start
    rows.sort(key=lambda r: r["notebook"])
    mine = summary[summary.notebook.isin([r["notebook"] for r in rows])].drop(columns=["error", "finished"])
    print("\nSummary\n" + mine.drop(columns="not_reproduced_names").to_string(index=False))
    print(f"\n{len(rows)} notebooks in {wall:.0f} s wall time ({jobs} at a time)")
    for row in rows:
        if row["not_reproduced_names"]:
            print(f"\n{row['notebook']}: thesis claims not reproduced here")
            for name in row["not_reproduced_names"].split("; "):
                print(f"  - {name}")
    print(f"\nthis run's notebooks, findings and figures: {out}/ (summary: {out / 'summary.csv'})")
    failed = [r for r in rows if r["result"] != "ok"]
    if reference and failed:
        print(
            f"not published: {len(failed)} notebook(s) failed, so {to.figures}, {to.docs} and the README are left as they were"
        )
    elif reference and summary is not None:
        publish_figures(out / "figures", ensure_dir(to.figures))
        write_docs(out, summary, read_json(out / "manifest.json"), env, to)
    else:
        print(f"not the reference run, so {to.figures.name}/, {to.docs.name} and the README are left as they were")
    for row in failed:
        print(f"{row['notebook']}: {row['error']}", file=sys.stderr)
    return 1 if failed else 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m visrl.batch", description=__doc__.split("\n\n")[0])
    add = ap.add_argument
    add("--quick", action="store_true", help="CI-sized parameters instead of the thesis' scale")
    add("--only", help="comma-separated notebook numbers, e.g. 01,03")
    add(
        "-p",
        "--parameter",
        nargs=2,
        action="append",
        default=[],
        metavar=("NAME", "VALUE"),
        help="parameter passed to every notebook that declares it (repeatable)",
    )
    add(
        "--output-dir",
        type=Path,
        default=OUTPUT,
        help="root of the run folders: full/ (the reference run), quick/, full-<numbers>[-<name>=<value>...] "
        f"(default {OUTPUT.relative_to(ROOT)})",
    )
    add("--kernel", default=None, help="Jupyter kernel name (default: the notebook's, i.e. this environment's python3)")
    add(
        "--no-cache",
        action="store_true",
        help=f"recompute every experiment: no cache reads or writes ({cache.ENV_DISABLE}=1)",
    )
    add("--clear-cache", action="store_true", help="delete the cached experiment results (data/results/) and exit")
    add(
        "--scheduler",
        metavar="ADDRESS|local",
        help=f"send the notebooks' sweeps to this Dask scheduler (sets {SCHEDULER_ENV}); "
        "'local' starts a LocalCluster with one worker per core",
    )
    add(
        "--jobs",
        type=int,
        default=None,
        help="notebooks run at once, each in its own process (default: one per usable core, "
        f"here {usable_cores()}; 1 with --scheduler)",
    )
    add(
        "--docs-only",
        action="store_true",
        help="rewrite docs/results.md and the README's glance table from the last reference run's records "
        "(<output-dir>/full/), run nothing",
    )
    args = ap.parse_args(argv)
    if args.docs_only:
        out = args.output_dir / "full"
        if not (out / "summary.csv").exists():
            ap.error(f"--docs-only needs a full run's results in {out}; run python -m visrl.batch first")
        summary = pd.read_csv(out / "summary.csv", keep_default_na=False)
        write_docs(out, summary, read_json(out / "manifest.json"), read_json(out / "versions.json"))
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
        jobs = check_int("--jobs", default_jobs if args.jobs is None else args.jobs, min_value=1, max_value=64)
    except ValueError as exc:
        ap.error(str(exc))
    if not books:
        ap.error(f"no notebooks found in {NOTEBOOKS}")
    user = {name: parse_value(value) for name, value in args.parameter}
    if reserved := {"quick", "findings_path"} & set(user):
        ap.error(f"-p {', '.join(sorted(reserved))} is set by the batch itself (use --quick)")
    declared = {b: declared_parameters(b) for b in books}
    if unknown := [name for name in user if not any(name in d for d in declared.values())]:
        listed = "\n".join(
            f"  {b.stem}: {', '.join(n for n in d if n not in ('quick', 'findings_path'))}" for b, d in declared.items()
        )
        ap.error(f"-p {', '.join(unknown)}: no selected notebook declares it; their parameters:\n{listed}")
    reference = is_reference(books, args.quick, user)
    with kernel_environment(args.no_cache, scheduler, jobs):
        return run_batch(books, user, declared, args.output_dir, args.quick, args.kernel, jobs, reference=reference)


if __name__ == "__main__":
    sys.exit(main())

"""The main job: execute every notebook with papermill and summarise what each found.

    python -m visrl.batch                 # full mode (thesis scale), all notebooks in order
    python -m visrl.batch --quick         # CI-sized parameters
    python -m visrl.batch --only 01,03    # pick notebooks by number
    python -m visrl.batch -p seed 3       # passed to every notebook that declares `seed`

Executed copies go to ``build/notebooks/`` (git-ignored), figures to ``figures/`` (full
mode). Each notebook writes its findings as JSON next to its executed copy; the batch ends
with a table (notebook, mode, seconds, result, findings held / not held) and exits non-zero
if any notebook failed. Every file is written under a temporary name and renamed when
complete, so an interrupted batch leaves no half-written notebook behind.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

from visrl.core.io import atomic_write

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
OUTPUT = ROOT / "build" / "notebooks"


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


def declared_parameters(notebook: Path) -> set[str]:
    import papermill

    return set(papermill.inspect_notebook(str(notebook)))


def run_one(notebook: Path, params: dict, out_dir: Path, quick: bool, kernel: str | None) -> dict:
    import papermill

    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / notebook.name
    findings = out_dir / f"{notebook.stem}.findings.json"
    findings.unlink(missing_ok=True)  # never report a previous run's findings
    fd, tmp = tempfile.mkstemp(dir=out_dir, prefix=f".{notebook.name}.tmp-", suffix=".ipynb")
    os.close(fd)
    parameters = {"quick": quick, "findings_path": str(findings), **params}
    start = time.perf_counter()
    result, error = "ok", ""
    try:
        papermill.execute_notebook(
            str(notebook), tmp, parameters=parameters, cwd=str(notebook.parent),
            kernel_name=kernel, progress_bar=True,
        )
        os.replace(tmp, target)
    except KeyboardInterrupt:
        Path(tmp).unlink(missing_ok=True)
        raise
    except Exception as exc:  # a failing notebook is reported, the batch goes on
        result, error = "FAILED", f"{type(exc).__name__}: {str(exc).strip().splitlines()[-1] if str(exc).strip() else ''}"
        failed = out_dir / f"{notebook.stem}.failed.ipynb"
        if Path(tmp).exists() and Path(tmp).stat().st_size:
            os.replace(tmp, failed)
        Path(tmp).unlink(missing_ok=True)
    seconds = time.perf_counter() - start
    held, not_held = [], []
    if findings.exists():
        for f in json.loads(findings.read_text())["findings"]:
            (held if f["held"] else not_held).append(f["name"])
    elif result == "ok":
        result, error = "FAILED", "notebook wrote no findings"
    return {
        "notebook": notebook.stem, "mode": "quick" if quick else "full", "seconds": round(seconds, 1),
        "result": result, "held": len(held), "not_held": len(not_held),
        "not_held_names": "; ".join(not_held), "error": error,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m visrl.batch", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="CI-sized parameters instead of the thesis' scale")
    ap.add_argument("--only", help="comma-separated notebook numbers, e.g. 01,03")
    ap.add_argument("-p", "--parameter", nargs=2, action="append", default=[], metavar=("NAME", "VALUE"),
                    help="parameter passed to every notebook that declares it (repeatable)")
    ap.add_argument("--output-dir", type=Path, default=OUTPUT, help=f"where executed notebooks go (default {OUTPUT.relative_to(ROOT)})")
    ap.add_argument("--kernel", default=None, help="Jupyter kernel name (default: the notebook's, i.e. this environment's python3)")
    args = ap.parse_args(argv)
    try:
        books = find_notebooks(args.only)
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
    rows = []
    try:
        for book in books:
            params = {k: v for k, v in user.items() if k in declared[book]}
            print(f"\n=== {book.name} ({'quick' if args.quick else 'full'}) {params or ''}", flush=True)
            rows.append(run_one(book, params, args.output_dir, args.quick, args.kernel))
            print(f"--- {book.stem}: {rows[-1]['result']} in {rows[-1]['seconds']} s {rows[-1]['error']}", flush=True)
    except KeyboardInterrupt:
        print("\ninterrupted: notebooks already finished are kept; the one running was discarded", file=sys.stderr)
        return 130
    summary = pd.DataFrame(rows)
    print("\nSummary\n" + summary.drop(columns=["error", "not_held_names"]).to_string(index=False))
    for _, row in summary[summary.not_held > 0].iterrows():
        print(f"\n{row.notebook}: thesis findings that do not hold here")
        for name in row.not_held_names.split("; "):
            print(f"  - {name}")
    atomic_write(args.output_dir / "summary.csv", summary.to_csv(index=False))
    failed = summary[summary.result != "ok"]
    for _, row in failed.iterrows():
        print(f"{row.notebook}: {row.error}", file=sys.stderr)
    return 1 if len(failed) else 0


if __name__ == "__main__":
    sys.exit(main())

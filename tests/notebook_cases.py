"""The suite's notebook runs: which parameters they get and what their outputs must satisfy.

Each notebook is executed once by the suite, by nbval (the root ``conftest.py``) or, for the
browser test's notebooks where it can run, in JupyterLab (``tests/test_browser.py``), at the
robustness parameters :func:`robustness_params`: seed :data:`SEED` (the notebooks default to 0)
with the fewest runs and the fewest episodes its parameter check accepts. A notebook asserts only
what its declared power supports, and too few runs make a claim "not shown", never a failed
assert; so any seed and any accepted run or episode count must execute top to bottom (the
episodes' minimum found notebook 01 snapshotting every 20 episodes of a 1-episode study).
"""

from __future__ import annotations

import dataclasses
import importlib
import json
from pathlib import Path

from visrl.analysis import report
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
#: the seed of the suite's notebook runs (the reference and quick batches run at the default, 0)
SEED = 3
VERDICTS = {"reproduced", "not reproduced", "not shown", "not tested"}
#: widest line a notebook may print (issue: tables fit the page)
MAX_WIDTH = 100


def chapter_params(notebook: Path) -> type[NotebookParams]:
    module = importlib.import_module(f"visrl.chapters.{CHAPTERS[notebook.name[:2]]}")
    (cls,) = [v for k, v in vars(module).items() if k.startswith("Chapter") and isinstance(v, type)]
    return cls


def fewest(notebook: Path) -> dict[str, int]:
    """Every run-count and episode-count parameter of the notebook at the smallest value its check
    accepts that still runs the study it counts (a count whose check accepts 0 turns its study off: 1)."""
    out = {}
    for f in dataclasses.fields(chapter_params(notebook)):
        check = f.metadata.get("check")
        counts = "runs" in f.name or f.name == "n_reps" or "episodes" in f.name
        if counts and getattr(check, "min", None) is not None:
            out[f.name] = max(int(check.min), 1)
    return out


def robustness_params(notebook: Path) -> dict[str, int]:
    return {"seed": SEED, **fewest(notebook)}


def findings_file(out_dir: Path, notebook: str | Path) -> Path:
    """Where the suite's run of ``notebook`` writes its findings (in its outputs folder ``out_dir``)."""
    return Path(out_dir) / f"{Path(notebook).stem}.findings.json"


def run_params(notebook: Path, out_dir: Path) -> dict:
    """The parameters of the suite's run of ``notebook`` (nbval's or the browser test's): the robustness
    parameters, its figures and findings written to ``out_dir``."""
    outputs = {"figures_dir": str(Path(out_dir) / "figures"), "findings_path": str(findings_file(out_dir, notebook))}
    return robustness_params(notebook) | outputs


def output_problems(outputs) -> list[str]:
    """What a reader must not see in a cell's outputs (nbformat nodes or plain dicts): stderr
    (warnings, banners, log lines: shown in red), printed lines wider than :data:`MAX_WIDTH`, a
    path repr."""
    problems = []
    for o in outputs or []:
        if o.get("output_type") == "stream" and o.get("name") == "stderr":
            problems.append("the cell wrote to stderr:\n" + "".join(o.get("text", ""))[:2000])
            continue
        text = o.get("text") if o.get("output_type") == "stream" else o.get("data", {}).get("text/plain")
        wide = [line for line in "".join(text or "").splitlines() if len(line) > MAX_WIDTH]
        if wide:
            problems.append(f"printed lines wider than {MAX_WIDTH} characters:\n" + "\n".join(wide[:5]))
    if "PosixPath(" in json.dumps(list(outputs or [])):
        problems.append("a path repr (PosixPath(...)) in the outputs")
    return problems


def findings_problems(findings: Path) -> list[str]:
    """The findings a robustness run wrote: they name the seed and hold judged claims with known verdicts."""
    if not findings.is_file():
        return [f"the notebook wrote no findings to {findings}"]
    data = json.loads(findings.read_text())
    problems = []
    if data.get("seed") != SEED:
        problems.append(f"the findings name seed {data.get('seed')!r}, not {SEED}")
    if not data.get("claims"):
        problems.append("the findings hold no judged claims")
    unknown = {c.get("verdict") for c in data.get("claims", [])} - VERDICTS
    if unknown:
        problems.append(f"verdicts outside {sorted(VERDICTS)}: {sorted(map(str, unknown))}")
    # every published value the notebook emits has its old-defaults row (by table id), the time ratio's parts too
    frozen = {r["table_id"] for r in report.read_csv_rows(report.PUBLISHED_BEFORE_CSV)}
    entry = [{"notebook": findings.stem, "findings": data}]
    if missing := {k[0] for k in report.published_rows(entry)} - frozen:
        problems.append(
            f"published-value tables without a row in {report.PUBLISHED_BEFORE_CSV.name}: {sorted(missing)}"
        )
    time_claim = report.run_claims(entry).get(report.TIME_RATIO["claim_id"])
    too_few = "too few runs" in (time_claim or {}).get("evidence", "")
    if time_claim and not too_few and not report.time_ratio_rows(time_claim):
        problems.append(
            f"the time ratio's evidence no longer reads as verdicts.Ratio writes it: {time_claim['evidence']}"
        )
    return problems

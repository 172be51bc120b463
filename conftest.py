"""Test-wide settings.

The notebooks run under nbval in quick mode: ``VISRL_QUICK=1`` is set here (the root
conftest, so it also applies to ``pytest notebooks/...`` alone), before any
kernel starts, so ``python -m pytest`` gives CI-sized runs on any machine (CI also sets
``CI=true``). Figures are drawn off-screen. A notebook cell that writes to stderr fails
(:func:`pytest_runtest_call`), so every notebook's quick run is checked for warnings and banners.
The work is shared out to the xdist workers in units (:func:`pytest_collection_modifyitems`).
"""

import os

import pytest

os.environ.setdefault("VISRL_QUICK", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("VISRL_PROGRESS", "0")  # no progress bars in test kernels
os.environ.setdefault("VISRL_STATIC_WIDGETS", "1")  # widgets drawn as their default figure


#: widest line a notebook may print (issue: tables fit the page)
MAX_WIDTH = 100


def output_problems(outputs) -> list[str]:
    """What a reader must not see among a cell's outputs (nbformat nodes or plain dicts): stderr text
    (warnings, banners, log lines: shown in red), printed lines (stream and plain-text outputs)
    wider than :data:`MAX_WIDTH`, and path reprs."""
    problems = []
    for o in outputs or []:
        stream = o.get("output_type") == "stream"
        text = "".join(o.get("text", "") if stream else o.get("data", {}).get("text/plain", ""))
        if stream and o.get("name") == "stderr":
            problems.append(f"stderr:\n{text[:2000]}")
        elif "PosixPath(" in text:
            problems.append(f"a path repr: {text[:300]}")
        else:
            problems += [f"wider than {MAX_WIDTH}: {line}" for line in text.splitlines() if len(line) > MAX_WIDTH]
    return problems


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item):
    """A notebook cell run by nbval fails when it writes to stderr (the other
    :func:`output_problems` are checked on the papermill runs only: nbval's kernel shows the value
    of a cell that ends in ``;``, which papermill and JupyterLab suppress)."""
    result = yield
    written = [p for p in output_problems(getattr(item, "test_outputs", None)) if p.startswith("stderr")]
    if written:
        pytest.fail("the cell wrote to " + "\n".join(written), pytrace=False)
    return result


def pytest_collection_modifyitems(items):
    """The work units of ``--dist loadgroup --no-loadscope-reorder`` (pyproject), the slow ones first.

    A notebook's cells (they share one kernel) and a test file's tests (they share its module
    fixtures) are one unit each, as with ``--dist loadfile``; a test marked ``xdist_group`` is its
    own unit (each robustness run of a notebook, so the workers share them out). Units are handed
    out in collection order, so the notebooks and the ``slow`` tests go first: a long unit started
    last would leave the other worker idle at the end.
    """
    for item in items:
        if not item.get_closest_marker("xdist_group"):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))
    items.sort(key=lambda item: not (item.get_closest_marker("slow") or item.path.suffix == ".ipynb"))

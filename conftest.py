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


def stderr_outputs(outputs) -> list[str]:
    """The text of every stderr stream among a cell's outputs (nbformat nodes or plain dicts)."""
    return [
        "".join(o.get("text", ""))
        for o in outputs or []
        if o.get("output_type") == "stream" and o.get("name") == "stderr"
    ]


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item):
    """A notebook cell run by nbval fails when it writes to stderr (warnings, banners, log lines):
    a reader sees those in red, so every notebook must run without any."""
    result = yield
    written = stderr_outputs(getattr(item, "test_outputs", None))
    if written:
        pytest.fail("the cell wrote to stderr:\n" + "".join(written)[:2000], pytrace=False)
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

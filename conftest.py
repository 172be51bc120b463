"""Test-wide settings.

The notebooks run under nbval in quick mode: ``VISRL_QUICK=1`` is set here (the root
conftest, so it also applies to ``pytest notebooks/...`` alone), before any
kernel starts, so ``python -m pytest`` gives CI-sized runs on any machine (CI also sets
``CI=true``). Figures are drawn off-screen. A notebook cell that writes to stderr fails
(:func:`pytest_runtest_call`), so every notebook's quick run is checked for warnings and banners.
"""

import os
from pathlib import Path

import pytest

os.environ.setdefault("VISRL_QUICK", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("VISRL_PROGRESS", "0")  # no progress bars in test kernels
os.environ.setdefault("VISRL_STATIC_WIDGETS", "1")  # widgets drawn as their default figure

ROOT = Path(__file__).resolve().parent
SHARED_LOGS = ROOT.parent / "shared" / "data" / "flightlogs"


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

"""Test-wide settings.

The notebooks run under nbval in quick mode: ``VISRL_QUICK=1`` is set here (the root
conftest, so it also applies to ``pytest notebooks/...`` alone), before any
kernel starts, so ``python -m pytest`` gives CI-sized runs on any machine (CI also sets
``CI=true``). Figures are drawn off-screen.
"""

import os
from pathlib import Path

os.environ.setdefault("VISRL_QUICK", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("VISRL_PROGRESS", "0")  # no progress bars in test kernels
os.environ.setdefault("VISRL_STATIC_WIDGETS", "1")  # widgets drawn as their default figure

ROOT = Path(__file__).resolve().parent
SHARED_LOGS = ROOT.parent / "shared" / "data" / "flightlogs"

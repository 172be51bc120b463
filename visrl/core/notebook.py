"""Small helpers every notebook uses: quick/full mode, figure saving, findings.

Each notebook has one cell tagged ``parameters`` (papermill) with ``quick = None``; the next
cell calls :func:`resolve_quick`. ``quick=None`` means "quick if the environment variable
``CI`` or ``VISRL_QUICK`` is set", which is how the test suite (nbval) and CI get small
runs without editing the notebook, while a researcher opening it in JupyterLab gets the
thesis' scale. ``python -m visrl.batch --quick`` passes ``quick=True`` explicitly.

Findings: each notebook checks the thesis' findings for its chapter with
:class:`Findings` and writes them as JSON for the batch summary.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import pandas as pd

from visrl.core.io import atomic_path, atomic_write
from visrl.core.validation import check_bool

PROJECT_ROOT = Path(__file__).resolve().parents[2]
FIGURES_DIR = PROJECT_ROOT / "figures"

_FALSE = {"", "0", "false", "no", "off"}
_mode: dict[str, bool] = {}


def env_wants_quick() -> bool:
    """True when ``CI`` or ``VISRL_QUICK`` is set to something other than 0/false/no/off."""
    return any(os.environ.get(v, "").strip().lower() not in _FALSE for v in ("CI", "VISRL_QUICK"))


def resolve_quick(quick: bool | None) -> bool:
    """Resolve the notebook's ``quick`` parameter (True, False, or None = from the environment).

    The result is also remembered for :func:`save_figure`.
    """
    check_bool("quick", quick, allow_none=True)
    resolved = env_wants_quick() if quick is None else bool(quick)
    _mode["quick"] = resolved
    print(f"mode: {'quick' if resolved else 'full'}")
    return resolved


def pick(quick: bool, quick_value, full_value, given=None):
    """``given`` if the user set it, else the mode's default."""
    if given is not None:
        return given
    return quick_value if quick else full_value


def save_figure(fig, name: str, figures_dir: str | os.PathLike | None = None, *, quick: bool | None = None, dpi: int = 120):
    """Save ``fig`` as ``<figures_dir>/<name>.png`` (atomically) and return the path.

    With ``figures_dir=None`` the figure goes to the project's ``figures/`` folder in full
    mode and is not saved in quick mode (quick runs must not overwrite the full-run figures).
    """
    if quick is None:
        quick = _mode.get("quick", env_wants_quick())
    if figures_dir is None:
        if quick:
            return None
        figures_dir = FIGURES_DIR
    path = Path(figures_dir) / f"{name}.png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight")
    return path


@dataclass
class Finding:
    name: str
    held: bool
    evidence: str
    robust: bool = False


@dataclass
class Findings:
    """The thesis' findings for one notebook, each checked against what the notebook computed.

    ``report`` prints a plain statement; ``robust=True`` also asserts that the finding
    holds (use it only for what holds even at quick-mode size).
    """

    notebook: str
    items: list[Finding] = field(default_factory=list)

    def report(self, name: str, held: bool, evidence: str, robust: bool = False) -> Finding:
        held = bool(held)
        item = Finding(name, held, evidence, robust)
        self.items = [f for f in self.items if f.name != name] + [item]  # rerunning a cell replaces
        verdict = "HOLDS here" if held else "DOES NOT HOLD here"
        print(f"[{verdict}] {name}\n    evidence: {evidence}")
        if robust:
            assert held, f"robust finding failed: {name} ({evidence})"
        return item

    @property
    def n_held(self) -> int:
        return sum(f.held for f in self.items)

    def table(self) -> pd.DataFrame:
        return pd.DataFrame([asdict(f) for f in self.items], columns=["name", "held", "evidence", "robust"])

    def to_json(self) -> str:
        return json.dumps({"notebook": self.notebook, "quick": _mode.get("quick"), "findings": [asdict(f) for f in self.items]}, indent=2)

    def save(self, path: str | os.PathLike | None) -> Path | None:
        """Write the findings JSON to ``path`` (atomically); ``None`` writes nothing."""
        if path is None:
            return None
        return atomic_write(path, self.to_json())


def load_findings(path: str | os.PathLike) -> dict:
    return json.loads(Path(path).read_text())

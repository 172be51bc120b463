"""Progress bars for long sweeps: ``tqdm.auto`` in JupyterLab and terminals, silent in batch runs.

Every sweep that can take more than a few seconds wraps its work in :func:`progress_bar`. The bar
is off (a no-op with the same methods) when ``VISRL_PROGRESS`` is ``0``/``false``/``off``, and by
default under CI and pytest (the root conftest and ``python -m visrl.batch`` set
``VISRL_PROGRESS=0`` for the kernels they start), so executed notebooks and test logs are not
flooded; ``VISRL_PROGRESS=1`` forces it on.
"""

from __future__ import annotations

import os
import sys

from tqdm.auto import tqdm

_OFF = {"0", "false", "no", "off"}
_ON = {"1", "true", "yes", "on"}


def progress_enabled() -> bool:
    """Whether bars are drawn: ``VISRL_PROGRESS`` decides when set; otherwise not under CI or pytest."""
    setting = os.environ.get("VISRL_PROGRESS", "").strip().lower()
    if setting in _ON:
        return True
    if setting in _OFF:
        return False
    return not (os.environ.get("CI") or os.environ.get("PYTEST_CURRENT_TEST") or "pytest" in sys.modules)


class _Silent:
    """The interface of a tqdm bar, doing nothing (bars switched off)."""

    n = 0

    def update(self, n: int = 1) -> None:
        self.n += n

    def set_postfix(self, *args, **kwargs) -> None:
        pass

    def set_description(self, *args, **kwargs) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def progress_bar(total: int | None = None, desc: str = "", unit: str = "it", enabled: bool | None = None):
    """A ``tqdm.auto`` bar of ``total`` units, or a silent stand-in when bars are off.

    Use as a context manager and call ``update(n)``; ``unit`` names what is counted (runs,
    episodes, chunks). ``enabled`` overrides :func:`progress_enabled`.
    """
    if enabled is None:
        enabled = progress_enabled()
    if not enabled:
        return _Silent()
    return tqdm(total=total, desc=desc, unit=unit, leave=False, dynamic_ncols=True)

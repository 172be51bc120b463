"""Importing native extensions whose C code prints a banner at import time.

pybullet's C code writes "pybullet build time: <date>" to file descriptor 2 when it is
imported. That bypasses ``sys.stderr``, so it shows in every terminal and, through the kernel's
capture of fd 2, as red stderr output in every notebook that imports it. :func:`import_pybullet`
(the one place that imports pybullet) redirects fd 2 around the import only, drops the banner
line and writes anything else the import printed to ``sys.stderr``, so a real error still shows.
"""

from __future__ import annotations

import importlib
import os
import re
import sys
import tempfile
from types import ModuleType

PYBULLET_BANNER = re.compile(r"pybullet build time: .*")
"""the line pybullet prints at import (nothing else matches it)"""


def import_quietly(module: str, banner: re.Pattern) -> ModuleType:
    """Import ``module`` with fd 2 sent to a temporary file; every captured line that is not
    ``banner`` (a full match) is written to ``sys.stderr`` afterwards, also when the import fails."""
    if module in sys.modules:  # imported before: its C code printed then, nothing to capture
        return sys.modules[module]
    sys.stderr.flush()  # what Python buffered goes out before fd 2 is swapped
    with tempfile.TemporaryFile() as captured:
        saved = os.dup(2)
        try:
            os.dup2(captured.fileno(), 2)
            return importlib.import_module(module)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            captured.seek(0)
            text = captured.read().decode(errors="replace")
            rest = [line for line in text.splitlines(keepends=True) if not banner.fullmatch(line.rstrip("\r\n"))]
            if rest:
                sys.stderr.write("".join(rest))
                sys.stderr.flush()


def import_pybullet() -> ModuleType:
    """The ``pybullet`` module, imported without its build-time banner."""
    return import_quietly("pybullet", PYBULLET_BANNER)

"""Importing pybullet without the banner its C code prints at import time.

pybullet writes "pybullet build time: <date>" to file descriptor 2, bypassing ``sys.stderr``: it shows
in every terminal and as red stderr output in every notebook. :func:`import_pybullet` (the one place
that imports pybullet) redirects fd 2 around the import only and passes on every other line, so a
real error still shows.
"""

from __future__ import annotations

import importlib
import os
import re
import sys
import tempfile
from types import ModuleType

PYBULLET_BANNER = re.compile(r"pybullet build time: .*")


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
    return import_quietly("pybullet", PYBULLET_BANNER)

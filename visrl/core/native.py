"""What C code writes straight to file descriptors 1 and 2. pybullet prints "pybullet build time: <date>" to fd 2 at
import, in every terminal and as red stderr in every notebook: :func:`import_pybullet` captures fd 2 around the
import only and passes on every other line."""

from __future__ import annotations

import contextlib
import importlib
import io
import os
import re
import signal
import sys
import tempfile
from types import ModuleType

PYBULLET_BANNER = re.compile(r"pybullet build time: .*")
_ALARM = {signal.SIGALRM} if hasattr(signal, "pthread_sigmask") else set()  # POSIX only, as SIGALRM is


@contextlib.contextmanager
def fds_captured(sink: io.StringIO, fds=(1, 2)):
    """What is written to the descriptors ``fds`` goes to ``sink`` (what Python buffered goes out first)."""
    for stream in (sys.stdout, sys.stderr, sys.__stdout__, sys.__stderr__):
        with contextlib.suppress(Exception):
            stream.flush()
    saved = []
    with tempfile.TemporaryFile() as tmp:
        try:
            for fd in fds:
                with contextlib.suppress(OSError):  # a descriptor that cannot be duplicated is left alone
                    saved.append((fd, os.dup(fd)))
                    os.dup2(tmp.fileno(), fd)
            yield
        finally:
            # a read's time budget (SIGALRM) must not strike before the descriptors are back: held till then
            if _ALARM:
                signal.pthread_sigmask(signal.SIG_BLOCK, _ALARM)
            try:
                for fd, copy in saved:
                    os.dup2(copy, fd)
                    os.close(copy)
            finally:
                if _ALARM:
                    signal.pthread_sigmask(signal.SIG_UNBLOCK, _ALARM)
            tmp.seek(0)
            sink.write(tmp.read().decode("utf-8", "replace"))


def import_quietly(module: str, banner: re.Pattern) -> ModuleType:
    """Import ``module`` with fd 2 captured, then pass on every captured line that is not ``banner`` (also on failure)."""
    if module in sys.modules:  # imported before: its C code printed then, nothing to capture
        return sys.modules[module]
    captured = io.StringIO()
    try:
        with fds_captured(captured, (2,)):
            return importlib.import_module(module)
    finally:
        lines = captured.getvalue().splitlines(keepends=True)
        if rest := [line for line in lines if not banner.fullmatch(line.rstrip("\r\n"))]:
            sys.stderr.write("".join(rest))
            sys.stderr.flush()


def import_pybullet() -> ModuleType:
    return import_quietly("pybullet", PYBULLET_BANNER)

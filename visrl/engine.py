"""The papermill engine the batch runs notebooks with: nbclient's, plus cell progress and a quiet kernel.

:class:`ReportingEngine` is papermill's ``nbclient`` engine with two additions:

- ``report(k, n)`` (an engine argument of ``papermill.execute_notebook``) is called as code cell
  ``k`` of ``n`` starts, through papermill's own ``cell_start`` hook of the execution manager;
- the kernel manager provisions CurveZMQ keys for the kernel (jupyter_client's
  ``KernelManager.transport_encryption = "auto"``, honoured by kernelspecs that declare
  ``supported_encryption: curve``, as ipykernel's does), so the kernel's sockets are encrypted and
  ipykernel does not warn "Kernel is running over TCP without encryption". Where pyzmq lacks
  CurveZMQ the kernel talks over local IPC sockets instead (no TCP, so no warning either).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable

import zmq
from papermill.engines import NBClientEngine, papermill_engines
from traitlets.config import Config

NAME = "visrl"
"""the engine's name for ``papermill.execute_notebook(..., engine_name=NAME)``"""


def kernel_config() -> Config:
    """The kernel manager's settings: Curve-encrypted TCP where pyzmq has CurveZMQ, else IPC sockets."""
    if zmq.has("curve"):
        return Config({"KernelManager": {"transport_encryption": "auto"}})
    # the socket files go to a private temporary folder (jupyter_client removes them at shutdown)
    folder = tempfile.mkdtemp(prefix="visrl-kernel-")
    return Config({"KernelManager": {"transport": "ipc", "ip": os.path.join(folder, "kernel")}})


class ReportingEngine(NBClientEngine):
    """papermill's nbclient engine with ``report(k, n)`` per code cell and :func:`kernel_config`."""

    @classmethod
    def execute_managed_notebook(cls, nb_man, kernel_name, report: Callable[[int, int], None] | None = None, **kw):
        if report is not None:
            code = [i for i, cell in enumerate(nb_man.nb.cells) if cell.cell_type == "code"]
            rank = {index: k for k, index in enumerate(code, 1)}
            start = nb_man.cell_start

            def cell_start(cell, cell_index=None, **kwargs):
                if cell_index in rank:
                    report(rank[cell_index], len(code))
                return start(cell, cell_index, **kwargs)

            nb_man.cell_start = cell_start
        return super().execute_managed_notebook(nb_man, kernel_name, config=kernel_config(), **kw)


papermill_engines.register(NAME, ReportingEngine)

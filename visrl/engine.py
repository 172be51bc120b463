"""The papermill engine the batch runs notebooks with: nbclient's, plus cell progress and a quiet kernel.

``report(k, n)`` (an engine argument of ``papermill.execute_notebook``) is called as code cell ``k`` of ``n`` starts,
through papermill's ``cell_start`` hook. The kernel manager provisions CurveZMQ keys (``transport_encryption = "auto"``,
honoured by ipykernel's kernelspec), so ipykernel does not warn "Kernel is running over TCP without encryption"; where
pyzmq lacks CurveZMQ the kernel talks over local IPC sockets instead.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable

import zmq
from papermill.engines import NBClientEngine, papermill_engines
from traitlets.config import Config

NAME = "visrl"  # papermill.execute_notebook(..., engine_name=NAME)


class ReportingEngine(NBClientEngine):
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
        if zmq.has("curve"):
            config = Config({"KernelManager": {"transport_encryption": "auto"}})
        else:  # the socket files go to a private temporary folder (jupyter_client removes them at shutdown)
            ipc = os.path.join(tempfile.mkdtemp(prefix="visrl-kernel-"), "kernel")
            config = Config({"KernelManager": {"transport": "ipc", "ip": ipc}})
        return super().execute_managed_notebook(nb_man, kernel_name, config=config, **kw)


papermill_engines.register(NAME, ReportingEngine)

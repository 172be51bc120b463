"""Speed measurements: ``python -m visrl.bench [--quick | --smoke] [--json] [--only gridworld,camera]``.

Each section lives next to the code it measures (a ``bench(quick, smoke=False) -> dict`` function) and returns flat keys
with its own prefix (``gridworld.``, ``camera.``, ``room.``, ``flight.``, ``noisy_camera.``, ...). Reference and fast
implementations are measured in the same run, so the printed ratios do not depend on how busy the machine was on another
day. Speed is never asserted in the tests: this command is where it is measured. ``--smoke`` (the test suite's) runs the
code of every ``--quick`` key at the smallest workload, in seconds: the keys and types of a quick run, numbers that mean
nothing.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import os
import platform
import sys
import time

import numpy as np

# (section, module holding `bench(quick, smoke)`)
SECTIONS = {
    "gridworld": "visrl.gridworld.bench",
    "camera": "visrl.vision.cameras.bench",
    "room": "visrl.room.bench",
    "flight": "visrl.flight.emulator",
    "noisy_camera": "visrl.vision.noisy_camera",
    "dask": "visrl.analysis.experiments",
}


@contextlib.contextmanager
def _stdout_to_stderr():
    """Send everything written to file descriptor 1 (pybullet's C code prints its build
    time there on import) to stderr, so ``--json`` leaves exactly one JSON object on stdout."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m visrl.bench", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--quick", action="store_true", help="smaller workloads (a quick sanity check, not the reference numbers)"
    )
    ap.add_argument(
        "--smoke",
        action="store_true",
        help="--quick's keys at the smallest workloads, numbers that mean nothing (the tests')",
    )
    ap.add_argument("--json", action="store_true", help="print one flat JSON object and nothing else on stdout")
    ap.add_argument("--only", help=f"comma-separated sections from {', '.join(SECTIONS)}")
    args = ap.parse_args(argv)
    quick = args.quick or args.smoke
    names = list(SECTIONS)
    if args.only:
        names = [n.strip() for n in args.only.split(",") if n.strip()]
        unknown = [n for n in names if n not in SECTIONS]
        if unknown or not names:
            ap.error(f"--only must name sections from {', '.join(SECTIONS)}; got {args.only!r}")
    results: dict[str, float | str] = {
        "meta.python": platform.python_version(),
        "meta.numpy": np.__version__,
        "meta.machine": platform.machine(),
        "meta.quick": int(quick),
        "meta.smoke": int(args.smoke),
    }
    with _stdout_to_stderr() if args.json else contextlib.nullcontext():
        for name in names:
            module = importlib.import_module(SECTIONS[name])
            start = time.perf_counter()
            out = module.bench(quick, smoke=args.smoke)
            if bad := [k for k in out if not k.startswith(name + ".")]:
                raise RuntimeError(f"bench section {name!r} returned keys without its prefix: {bad}")
            results.update(out)
            results[f"meta.{name}_seconds"] = round(time.perf_counter() - start, 2)
            if not args.json:
                for k, v in out.items():
                    print(f"{k:45s} {v:,.6g}" if isinstance(v, (int, float)) else f"{k:45s} {v}", flush=True)
    if args.json:
        print(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())

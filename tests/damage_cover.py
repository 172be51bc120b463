"""Measure the damage sweep's cover again: ``python tests/damage_cover.py`` (about a minute; needs
coverage.py, ``pip install coverage``, which the test command itself does not use).

Reads every cut of every log of :mod:`tests.test_flightlog_damage` under coverage.py in branch mode,
one dynamic context per copy, and checks that the copies the test reads reach every arc of
``visrl/flight`` that all the copies reach (exit status 1 if not). It also prints a fresh greedy
cover (after the cuts always read: the copy adding the most arcs per byte, then a copy giving
frames for each log), a ``COVER_CUTS`` to paste into the test when the check fails; it may differ
from the committed one (that greedy weighed CPU time). Not collected by pytest (not a ``test_*``
file).
"""

import re
import sys
import tempfile
import warnings
import zlib
from pathlib import Path

import coverage

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the test module and its fixtures

import test_flightlog_damage as sweep  # noqa: E402

from visrl.flight import calibration as cal  # noqa: E402
from visrl.flight import flightlog as fl  # noqa: E402


class _Folders:  # the one method of pytest's tmp_path_factory that the sweep uses
    def __init__(self, root: Path):
        self.root = root

    def mktemp(self, name: str) -> Path:
        (self.root / name).mkdir()
        return self.root / name


def main() -> int:
    warnings.simplefilter("ignore")
    root = Path(tempfile.mkdtemp(prefix="visrl-damage-cover-"))
    cov = coverage.Coverage(branch=True, source=["visrl.flight"], data_file=str(root / "cov.data"))
    read, always, outcome, size = set(), set(), {}, {}
    cov.start()
    for src in sweep._sources(_Folders(root)):
        real_more = src.parent == fl.real_log_dir() and src.name not in fl.REAL_LOG_NAMES
        copies = list(sweep._damaged_copies(src.read_bytes(), zlib.crc32(src.name.encode()), 15 if real_more else 50))
        always |= {(src.name, i) for i in (0, 1, len(copies) - 1)}
        read |= always | {(src.name, i) for i in sweep.COVER_CUTS.get(src.name, ())}
        for i, (_, blob) in enumerate(copies):
            copy = root / f"{i:02d}_{src.name}"
            copy.write_bytes(blob)
            cov.switch_context(f"{src.name}|{i}")
            outcome[src.name, i], size[src.name, i] = sweep._exercise(copy), len(blob) + 1
            if i % 10 == 0:
                cal.calibrate([copy])
            copy.unlink()
    cov.stop()
    cov.save()
    data = cov.get_data()
    arcs = {}
    for name, i in outcome:
        data.set_query_contexts(["^" + re.escape(f"{name}|{i}") + "$"])
        arcs[name, i] = {(f, a) for f in data.measured_files() for a in data.arcs(f) or ()}
    every = set().union(*arcs.values())
    kept = set().union(*(arcs[c] for c in read))
    print(f"{len(every)} arcs reached by {len(arcs)} copies; the kept {len(read)} reach {len(kept & every)}")
    for f, a in sorted(every - kept):
        print("  not reached by the kept copies:", Path(f).name, a)
    chosen, covered = list(always), set().union(*(arcs[c] for c in always))
    while covered != every:
        best = max(arcs, key=lambda c: len(arcs[c] - covered) / size[c])
        chosen.append(best)
        covered |= arcs[best]
    for name in {n for n, _ in outcome}:
        if not any(n == name and outcome[n, i] == "frames" for n, i in chosen):
            chosen.append(next(c for c in outcome if c[0] == name and outcome[c] == "frames"))
    print("COVER_CUTS = {")
    for name in sorted({n for n, _ in set(chosen) - always}):
        print(f"    {name!r}: {tuple(sorted(i for n, i in set(chosen) - always if n == name))},")
    print("}")
    return 0 if kept >= every else 1


if __name__ == "__main__":
    sys.exit(main())

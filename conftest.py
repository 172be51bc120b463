"""Test-wide settings, and the suite's one execution of each notebook.

The notebooks run under nbval in quick mode: ``VISRL_QUICK=1`` is set here (the root
conftest, so it also applies to ``pytest notebooks/...`` alone), before any
kernel starts, so ``python -m pytest`` gives CI-sized runs on any machine (CI also sets
``CI=true``). Figures are drawn off-screen.

Each notebook is executed once, by nbval (:class:`RobustnessNotebook`), at the robustness
parameters of ``tests/notebook_cases.py`` (another seed than the notebooks' default, the fewest
runs and episodes), so that one kernel run checks both what nbval checks (every cell runs without
an error) and what a robustness run checks: no cell writes to stderr, prints a line wider than the page
or a path repr (:func:`pytest_runtest_call`), and the findings name the seed and hold judged
claims with known verdicts (the last item, ``findings``). The browser test's notebooks are the
exception where it can run: it runs them, with the same checks, in JupyterLab. The work is shared
out to the xdist workers in units (:func:`pytest_collection_modifyitems`).
"""

import multiprocessing
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

os.environ.setdefault("VISRL_QUICK", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("VISRL_PROGRESS", "0")  # no progress bars in test kernels
os.environ.setdefault("VISRL_STATIC_WIDGETS", "1")  # widgets drawn as their default figure
# Dask's worker processes (tests/test_distributed.py, the bench's and the batch's local clusters) are
# forked from a server that imported distributed, numpy and pandas once, rather than each spawned
# afresh: about 1.3 CPU-s less per worker (Dask's own test suite starts its workers this way)
if "forkserver" in multiprocessing.get_all_start_methods():
    os.environ.setdefault("DASK_DISTRIBUTED__WORKER__MULTIPROCESSING_METHOD", "forkserver")

# The suite's plugins are named, not loaded from every installed package's entry points (pyproject:
# --disable-plugin-autoload -p xdist -p hypothesispytest): pytest marks for assertion rewriting every module
# of a package whose entry points it loads, so each test process would import hypothesis (82 modules) and
# anyio rewritten: 3.5 CPU-s more per process.
# nbformat (nbval's) imports jsonschema, which imports rfc3987_syntax where it is installed (jupyter's
# dependencies install it) for an "iri" format check, building 35 Earley parsers: 2.8 s in every
# test process (python-jsonschema/jsonschema#1428). nbformat checks no formats, so the suite's
# processes skip that import; nbval is therefore loaded here, after this line.
sys.modules.setdefault("rfc3987_syntax", None)
pytest_plugins = ["nbval.plugin"]
pytest.register_assert_rewrite("nbval.plugin")  # as pytest_plugins would: it is imported on the next line

from nbval.plugin import IPyNbFile  # noqa: E402


def _cases():
    """``tests.notebook_cases``, imported where a notebook is run: it loads visrl (3 s), which the
    xdist controller, running no test, never needs; its workers start that much sooner."""
    import tests.notebook_cases

    return tests.notebook_cases


class RobustnessNotebook(IPyNbFile):
    """nbval's notebook with the robustness parameters appended to its parameters cell (as
    papermill's injected cell would set them), its outputs written to a folder of its own, and a
    last item that checks the findings it wrote."""

    def collect(self):
        cells = list(super().collect())
        tagged = [c for c in cells if "parameters" in c.cell.metadata.get("tags", [])]
        if len(tagged) != 1:
            raise pytest.UsageError(f"{self.path.name}: {len(tagged)} cells tagged 'parameters', not 1")
        self.parameters_cell = tagged[0].cell
        yield from cells
        yield NotebookFindings.from_parent(self, name="findings")

    def setup(self):
        self.out_dir = Path(tempfile.mkdtemp(prefix=f"visrl-{self.path.stem}-"))
        self.findings_path = _cases().findings_file(self.out_dir, self.path)
        params = _cases().run_params(self.path, self.out_dir)
        self.parameters_cell.source += "\n# the test suite's robustness parameters (conftest.py)\n" + "\n".join(
            f"{k} = {v!r}" for k, v in params.items()
        )
        super().setup()

    def teardown(self):
        super().teardown()
        shutil.rmtree(self.out_dir, ignore_errors=True)


class NotebookFindings(pytest.Item):
    """The findings of the notebook's run (after its last cell, in the same xdist unit)."""

    def runtest(self):
        problems = _cases().findings_problems(self.parent.findings_path)
        if problems:
            pytest.fail("\n".join(problems), pytrace=False)

    def reportinfo(self):
        return self.path, None, f"{self.path.name}::findings"


_WARM = pytest.StashKey[subprocess.Popen]()


def pytest_configure(config):
    """Start ``python -m visrl.warm`` beside the tests, once (not in xdist's workers): with numba's
    cache empty, every process that trains would otherwise compile the same loops for itself
    (the workers, each notebook's kernel, the browser test's). A process needing a loop that is
    being compiled waits for it (:func:`visrl.core.compiled.load_or_compile`); its output goes
    to ``build/warm.log``."""
    if hasattr(config, "workerinput") or config.option.collectonly:
        return
    try:  # a read-only checkout gets no log
        (config.rootpath / "build").mkdir(exist_ok=True)
        out = open(config.rootpath / "build" / "warm.log", "w")  # closed below: the child writes it
    except OSError:
        out = subprocess.DEVNULL
    env = {**os.environ, "VISRL_PROGRESS": "0"}
    config.stash[_WARM] = subprocess.Popen(
        [sys.executable, "-m", "visrl.warm"], cwd=config.rootpath, stdout=out, stderr=out, env=env
    )
    if out is not subprocess.DEVNULL:
        out.close()  # the child holds its own descriptor


def pytest_unconfigure(config):
    warm = config.stash.get(_WARM, None)
    if warm is not None and warm.poll() is None:
        warm.kill()  # the tests ended first (a selection, -x)
        warm.wait()


@pytest.hookimpl(wrapper=True)
def pytest_collect_file(file_path, parent):
    collected = yield
    return [RobustnessNotebook.from_parent(parent, path=file_path) if type(c) is IPyNbFile else c for c in collected]


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item):
    """A notebook cell run by nbval fails when its outputs show a reader what they must not
    (:func:`tests.notebook_cases.output_problems`: stderr in red, too wide a line, a path repr)."""
    result = yield
    outputs = getattr(item, "test_outputs", None)
    if outputs and item.cell.source.rstrip().endswith(";"):
        # IPython hides the value of a cell ending in ';' by reading the stored input history, and
        # nbval runs cells with store_history=False: drop the value a reader never sees
        outputs = [o for o in outputs if o.get("output_type") != "execute_result"]
    problems = _cases().output_problems(outputs)
    if problems:
        pytest.fail("\n".join(problems), pytrace=False)
    return result


#: CPU-seconds of the longest work units, measured with ``-n0`` on 2026-12-20 (a loaded machine;
#: notebook 02 with a cold result cache; the flight-log, bench, distributed and calibration files
#: again in round 4; the browser, bench and reference files re-estimated on 2026-12-21 after they
#: were made lighter, the damage sweep, the reference and the distributed files after round 6 cut
#: them, from before/after ratios measured then, start-up left out; the shared-logs file's unit
#: holds the pooled calibration since it calibrates that file's reads): only the order in which the
#: units are handed out depends on them
UNIT_CPU_S = {
    "tests/test_browser.py": 49,
    "notebooks/02_one_and_two_goal.ipynb": 42,
    "notebooks/06_sim_to_real.ipynb": 42,
    "notebooks/05_rgb_vs_yuv.ipynb": 31,
    "tests/test_flightlog_shared.py": 30,
    "notebooks/01_gridworld_sensitivity.ipynb": 23,
    "tests/test_distributed.py": 18,
    "tests/test_bench.py": 18,
    "tests/test_foundation.py": 17,
    "tests/test_emulator.py": 16,
    "tests/test_batch.py": 16,
    "notebooks/03_options.ipynb": 14,
    "notebooks/07_deviations.ipynb": 13,
    "tests/test_camera.py": 12,
    "notebooks/04_corridor.ipynb": 10,
    "tests/test_flightlog_damage.py": 9,
    "tests/test_calibration.py": 8,
    "tests/test_reference.py": 6,
}

#: Units handed out before all others, in this order, while ``python -m visrl.warm``
#: (:func:`pytest_configure`) compiles the training loops on a fresh clone (room 24 s, emulated
#: drones 15 s, gridworld 12 s with an empty ``NUMBA_CACHE_DIR``, 2026-12-21). The browser test
#: starts JupyterLab and Chromium before its kernel waits for the room loop; the second worker
#: runs the flight-log files, which compile no kernel (an empty cache folder stays empty; about
#: 48 CPU-s), and by then the loops are ready to load.
FIRST = (
    "tests/test_browser.py",
    "tests/test_flightlog_shared.py",
    "tests/test_calibration.py",
    "notebooks/02_one_and_two_goal.ipynb",
)


BROWSER_TEST = "tests/test_browser.py::test_notebooks_in_jupyterlab"


def pytest_collection_modifyitems(config, items):
    """The work units of ``--dist loadgroup --no-loadscope-reorder`` (pyproject), longest first.

    A notebook's cells (they share one kernel) and a test file's tests (they share its module
    fixtures) are one unit each, as with ``--dist loadfile``; a test marked ``xdist_group`` is its
    own unit. Units are handed out in collection order: :data:`FIRST`, then the longest
    (:data:`UNIT_CPU_S`, then the other ``slow`` ones): a long unit started last would leave the
    other worker idle at the end. (A worker is handed its next unit when two tests of its current one are left: a
    one-test unit comes with the next one.)

    Where the browser test is selected and can run (Playwright and chromium), its notebooks are
    run there, with the same output and findings checks, and not a second time under nbval.
    """
    browser = next((item for item in items if item.nodeid == BROWSER_TEST), None)
    if browser is not None and browser.module.chromium_path():
        by_browser = {i for i in items if i.path.suffix == ".ipynb" and i.path.name in browser.module.NOTEBOOKS}
        config.hook.pytest_deselected(items=[i for i in items if i in by_browser])
        items[:] = [i for i in items if i not in by_browser]
    for item in items:
        if not item.get_closest_marker("xdist_group"):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))

    def cost(item):  # FIRST, then a unit not in the table: 20 s if marked slow, else short
        unit = item.get_closest_marker("xdist_group").args[0]
        if unit in FIRST:
            return FIRST.index(unit) - len(FIRST) - 1000
        return -UNIT_CPU_S.get(unit, 20 if item.get_closest_marker("slow") else 0)

    items.sort(key=cost)

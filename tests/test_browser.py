"""JupyterLab in a real browser: notebooks 03 and 04 run top to bottom as a person runs them.

nbval and papermill execute notebooks without a frontend, so they cannot see what JupyterLab
shows: a slider that does not render or does not redraw, an animation that does not play, a
red stderr box. This test starts the venv's JupyterLab (127.0.0.1 only, no token or password,
its own config, data, runtime and settings folders), opens copies of the notebooks in headless
Chromium (Playwright, driving the system's ``chromium``; skipped where none is installed), runs
all cells in quick mode, at the parameters the suite runs every notebook with (another seed than
the default, the fewest runs and episodes it accepts: papermill's injected-parameters cell; what
the page must show does not depend on them), and checks the page:

- every code cell ran; no error output and no stderr output, in the notebook or in a widget;
- what the suite refuses in any notebook's outputs (:func:`tests.notebook_cases.output_problems`:
  stderr, lines wider than the page, a path repr), and the findings the run wrote
  (:func:`tests.notebook_cases.findings_problems`): the checks nbval's run of a notebook gets;
- every image output loaded;
- the slider renders live (``VISRL_STATIC_WIDGETS=0``: quick mode alone would draw it as a
  static figure, :func:`visrl.plots.widgets.static_widgets`), and moving it one step redraws its
  figure with different pixels;
- the animation shows: an animated GIF with more than one frame.

A screenshot of each notebook (its slider or animation in view) is saved under ``build/browser/``.

One notebook per kind of live output: 03 has the project's slider, 04 (the shortest notebook) an
animation made by the same ``visrl.plots.animation.animate`` as 02's and 06's. The other notebooks
run top to bottom under nbval (the root ``conftest.py``); these two do too where this test cannot
run (no chromium or Playwright), and are otherwise run once, here (a kernel run less for each).
"""

from __future__ import annotations

import base64
import io
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tests.notebook_cases import findings_file, findings_problems, output_problems, run_params

sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (the dev extra)")
papermill = pytest.importorskip("papermill")

ROOT = Path(__file__).resolve().parents[1]
SCREENSHOTS = ROOT / "build" / "browser"
# what each notebook must show: live sliders (ipywidgets.interactive) and animations (GIF outputs)
NOTEBOOKS = {
    "03_options.ipynb": {"sliders": 1, "animations": 0},
    "04_corridor.ipynb": {"sliders": 0, "animations": 1},
}
# The machine may have no network: without these Chromium stalls on refused connections
# (QUIC, component updates, sync); no sandbox because CI runs as root.
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
# Hang guards only (a notebook that stops making progress), never the synchronisation itself.
SERVER_START_S = 120
KERNEL_START_MS = 120_000
RUN_ALL_MS = 600_000
REDRAW_MS = 60_000

pytestmark = pytest.mark.slow


def chromium_path() -> str | None:
    """The system's chromium, if on PATH (the root conftest asks too: where this test can run, it is the run
    of its notebooks)."""
    return next(filter(None, map(shutil.which, ("chromium", "chromium-browser"))), None)


def _chromium() -> str:
    return chromium_path() or pytest.skip(
        "no chromium on PATH: install it (Debian: apt-get install chromium) to run the browser test"
    )


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _server_env(home: Path) -> dict[str, str]:
    """The environment of a person's JupyterLab, in quick mode, confined to ``home``.

    The root conftest's test settings are dropped: ``MPLBACKEND=Agg`` would stop ipykernel
    choosing the inline backend (no figure would show), ``VISRL_STATIC_WIDGETS=1`` and
    ``PYTEST_CURRENT_TEST`` would draw the sliders static, ``VISRL_PROGRESS=0`` would hide the
    progress bars a person sees (forced on, so the page is the same under ``CI``)."""
    env = {k: v for k, v in os.environ.items() if k not in {"MPLBACKEND", "PYTEST_CURRENT_TEST"}}
    env |= {
        "VISRL_QUICK": "1",
        "VISRL_STATIC_WIDGETS": "0",
        "VISRL_PROGRESS": "1",
        # the same bars, redrawn once a second rather than ten times (tqdm's default): every redraw
        # costs Chromium a layout and a paint (this test: 137 -> 75 CPU-s on a loaded 2-core machine)
        "TQDM_MININTERVAL": "1",
        # the kernels import this checkout's package, whatever else is installed
        "PYTHONPATH": os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]),
        "JUPYTER_CONFIG_DIR": str(home / "config"),
        "JUPYTER_DATA_DIR": str(home / "data"),
        "JUPYTER_RUNTIME_DIR": str(home / "runtime"),
        "JUPYTERLAB_SETTINGS_DIR": str(home / "settings"),
        "JUPYTERLAB_WORKSPACES_DIR": str(home / "workspaces"),
        "IPYTHONDIR": str(home / "ipython"),
        "MPLCONFIGDIR": str(home / "matplotlib"),
    }
    return env


def _stop(proc: subprocess.Popen) -> None:
    """Stop the server and its kernels (its own process group): SIGTERM, then SIGKILL."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            pass
    try:  # kernels left behind by a server that died or ignored SIGTERM
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """(base URL, server log, outputs folder) of a JupyterLab serving copies of the notebooks from a temporary
    folder; their figures and findings go to the outputs folder."""
    _chromium()  # skip before starting anything
    home = tmp_path_factory.mktemp("jupyter-home")
    # no "get notified about Jupyter news?" toast over the outputs (the machine may be offline anyway)
    notification = home / "settings" / "@jupyterlab" / "apputils-extension" / "notification.jupyterlab-settings"
    notification.parent.mkdir(parents=True)
    notification.write_text('{"fetchNews": "false", "checkForUpdates": false}')
    root, out = tmp_path_factory.mktemp("notebooks"), tmp_path_factory.mktemp("outputs")
    for name in NOTEBOOKS:  # copies (the committed notebooks stay untouched) at the suite's notebook parameters
        source = ROOT / "notebooks" / name
        nb = papermill.parameterize.parameterize_notebook(
            papermill.iorw.load_notebook_node(str(source)), run_params(source, out)
        )
        papermill.iorw.write_ipynb(nb, str(root / name))
    port = _free_port()
    jupyter = Path(sys.executable).with_name("jupyter")
    cmd = [
        str(jupyter if jupyter.exists() else "jupyter"),
        "lab",
        "--no-browser",
        "--ServerApp.ip=127.0.0.1",
        f"--ServerApp.port={port}",
        "--ServerApp.port_retries=0",
        "--IdentityProvider.token=",
        "--ServerApp.password=",
        f"--ServerApp.root_dir={root}",
        "--LabApp.expose_app_in_browser=True",  # window.jupyterapp: run all, kernel state, the cell models
        "--LabApp.news_url=None",
        "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate",
        *(["--allow-root"] if os.geteuid() == 0 else []),  # CI containers run as root
    ]
    log_path = home / "server.log"
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(
            cmd, env=_server_env(home), stdout=log, stderr=subprocess.STDOUT, cwd=root, start_new_session=True
        )
    url = f"http://127.0.0.1:{port}"
    direct = urllib.request.build_opener(urllib.request.ProxyHandler({}))  # never through an http_proxy
    try:
        deadline = time.monotonic() + SERVER_START_S
        while True:
            if proc.poll() is not None:
                pytest.fail(f"JupyterLab exited with {proc.returncode}:\n{log_path.read_text()[-3000:]}")
            try:
                with direct.open(f"{url}/api/status", timeout=2) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if time.monotonic() > deadline:
                pytest.fail(f"JupyterLab did not answer in {SERVER_START_S} s:\n{log_path.read_text()[-3000:]}")
            time.sleep(0.2)  # polling the server's status, not a synchronisation sleep
        yield url, log_path, out
    finally:
        _stop(proc)


@pytest.fixture(scope="module")
def context(lab, tmp_path_factory):
    """A headless Chromium with a fresh profile."""
    with sync_api.sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")),
            executable_path=_chromium(),
            headless=True,
            args=CHROMIUM_ARGS,
            viewport={"width": 1400, "height": 1000},
        )
        try:
            yield ctx
        finally:
            ctx.close()


# ---------------------------------------------------------------- JupyterLab, through window.jupyterapp

# ready: the notebook asked for (not another one a restored layout opened first) is the current
# widget, its model loaded and its kernel idle
KERNEL_READY = """path => {
  const w = window.jupyterapp && window.jupyterapp.shell.currentWidget;
  const k = w && w.sessionContext && w.sessionContext.session && w.sessionContext.session.kernel;
  return !!(k && k.status === 'idle' && w.context.path === path && w.context.isReady && w.content.widgets.length);
}"""
KERNEL_IDLE = """() => {
  const w = window.jupyterapp.shell.currentWidget;
  return w.sessionContext.session.kernel.status === 'idle';
}"""
# Run > Run All Cells; the command's promise settles when the last cell has run
RUN_ALL = """() => {
  window.__runAll = null;
  window.jupyterapp.commands.execute('notebook:run-all-cells').then(
    ok => { window.__runAll = {ok: ok}; }, e => { window.__runAll = {ok: false, error: String(e)}; });
}"""
# per code cell: its execution count and outputs as nbformat JSON (of the data, the plain text only,
# none for a widget: the page shows the widget, never its text)
CELLS = """() => {
  const cells = window.jupyterapp.shell.currentWidget.content.model.cells, out = [];
  for (let i = 0; i < cells.length; i++) {
    const c = cells.get(i);
    if (c.type !== 'code') continue;
    const outputs = [];
    for (let j = 0; j < c.outputs.length; j++) {
      const o = c.outputs.get(j).toJSON();
      const widget = o.data && o.data['application/vnd.jupyter.widget-view+json'];
      if (o.data) o.data = widget ? {} : {'text/plain': o.data['text/plain'] || ''};
      outputs.push(o);
    }
    out.push({index: i, count: c.executionCount, outputs: outputs});
  }
  return out;
}"""
IMAGES = """() => Array.from(document.querySelectorAll('.jp-Notebook .jp-OutputArea-output img'))
  .map(img => ({src: img.src.slice(0, 30), loaded: img.complete && img.naturalWidth > 0}))"""
STDERR = '.jp-Notebook [data-mime-type="application/vnd.jupyter.stderr"]'
SLIDER = ".jp-Notebook .widget-interact"
ANIMATION = '.jp-Notebook .jp-OutputArea-output img[src^="data:image/gif"]'


def _image(data_uri: str) -> Image.Image:
    return Image.open(io.BytesIO(base64.b64decode(data_uri.split(",", 1)[1])))


def _start(page, url: str, name: str) -> None:
    """Open the notebook in a workspace of its own, wait for its kernel, then Run > Run All Cells (returns
    at once).

    A second page on the default workspace is reloaded on an ``auto-*`` one once JupyterLab finds the
    default in use; before that it may restore the default's layout. At stop 34's CI the second page
    connected to the first notebook's kernel, showed its slider and never ran its own cells."""
    page.goto(f"{url}/lab/workspaces/{Path(name).stem}/tree/{name}?reset")
    page.wait_for_function(KERNEL_READY, arg=name, timeout=KERNEL_START_MS)
    page.evaluate(RUN_ALL)


def _outputs(page, name: str) -> list[str]:
    """Wait for Run All Cells to finish; the problems of the notebook's own outputs: errors, and what the
    suite refuses in any notebook's outputs (:func:`tests.notebook_cases.output_problems`)."""
    page.wait_for_function("() => window.__runAll !== null", timeout=RUN_ALL_MS, polling=500)
    page.wait_for_function(KERNEL_IDLE, timeout=KERNEL_START_MS)
    result, cells = page.evaluate("() => window.__runAll"), page.evaluate(CELLS)
    problems = [
        f"cell {c['index']} has an error output:\n{o['ename']}: {o['evalue']}\n" + "\n".join(o["traceback"])[:2000]
        for c in cells
        for o in c["outputs"]
        if o["output_type"] == "error"
    ]
    problems += [f"cell {c['index']}: {problem}" for c in cells for problem in output_problems(c["outputs"])]
    if not result["ok"]:
        problems.append(f"Run All Cells did not finish: {result}")
    not_run = [c["index"] for c in cells if c["count"] is None]
    if not_run:
        problems.append(f"code cells without an execution count: {not_run}")
    return problems


def _page(page, name: str) -> list[str]:
    """The problems a person would see on the page (widget outputs included)."""
    problems = []
    stderr = page.locator(STDERR)
    if stderr.count():
        problems.append(
            f"the page shows {stderr.count()} stderr output(s), the first:\n{stderr.first.text_content()[:2000]}"
        )
    broken = [img for img in page.evaluate(IMAGES) if not img["loaded"]]
    if broken:
        problems.append(f"images that did not load: {broken}")
    expected = NOTEBOOKS[name]
    shown = {"sliders": page.locator(SLIDER).count(), "animations": page.locator(ANIMATION).count()}
    if shown != expected:
        problems.append(f"expected {expected}, the page shows {shown}")
    return problems


def _slider(page) -> list[str]:
    """The slider shows, and one step to the right redraws its figure with other pixels."""
    box = page.locator(SLIDER).first
    box.scroll_into_view_if_needed()
    handle, readout = box.locator(".noUi-handle").first, box.locator(".widget-readout").first
    figure = box.locator(".jp-OutputArea-output img")
    sync_api.expect(handle).to_be_visible()
    sync_api.expect(figure.first).to_be_visible()
    before_value, before = readout.inner_text(), figure.first.get_attribute("src")
    handle.focus()
    handle.press("ArrowRight")  # noUiSlider's keyboard step: the next value, then a 'change' event
    sync_api.expect(readout).not_to_have_text(before_value, timeout=REDRAW_MS)
    page.wait_for_function(
        """([sel, before]) => { const img = document.querySelector(sel + ' .jp-OutputArea-output img');
             return !!img && img.src !== before && img.complete && img.naturalWidth > 0; }""",
        arg=[SLIDER, before],
        timeout=REDRAW_MS,
    )
    page.wait_for_function(KERNEL_IDLE, timeout=REDRAW_MS)
    after = figure.first.get_attribute("src")
    a, b = np.asarray(_image(before).convert("RGB")), np.asarray(_image(after).convert("RGB"))
    problems = []
    if a.shape == b.shape and (a == b).all():
        problems.append(f"moving the slider from {before_value} to {readout.inner_text()} gave the same figure")
    if figure.count() != 1:
        problems.append(f"after the redraw the slider shows {figure.count()} figures, not 1")
    return problems


def _animation(page) -> list[str]:
    gif = page.locator(ANIMATION).first
    gif.scroll_into_view_if_needed()
    sync_api.expect(gif).to_be_visible()
    frames = getattr(_image(gif.get_attribute("src")), "n_frames", 1)
    return [] if frames > 1 else [f"the animation output is a still image ({frames} frame)"]


def _show_highlight(page) -> None:
    """Scroll the slider or the animation into view for the screenshot (if the page has one)."""
    for selector in (SLIDER, ANIMATION):
        target = page.locator(selector).first
        if target.count():
            try:  # cells above it may still change height as they render: scroll until it stays in view
                target.scroll_into_view_if_needed()
                sync_api.expect(target).to_be_in_viewport(timeout=REDRAW_MS)
            except (AssertionError, sync_api.TimeoutError):
                pass  # the screenshot shows what there is
            return


def _checked(check, *args) -> list[str]:
    try:
        return check(*args)
    except (AssertionError, sync_api.TimeoutError) as e:
        return [f"{check.__name__.strip('_')}: {e}"]


def test_notebooks_in_jupyterlab(lab, context):
    """Both notebooks run at once (one kernel each), then each page is checked and photographed."""
    url, server_log, out = lab
    pages = {name: context.new_page() for name in NOTEBOOKS}
    problems = {}
    try:
        for name, page in pages.items():
            _start(page, url, name)
        for name, page in pages.items():
            found = (
                _checked(_outputs, page, name)
                + findings_problems(findings_file(out, name))
                + _checked(_page, page, name)
            )
            if NOTEBOOKS[name]["sliders"]:
                found += _checked(_slider, page)
            if NOTEBOOKS[name]["animations"]:
                found += _checked(_animation, page)
            if page.locator(STDERR).count():
                found.append("stderr output on the page after the interaction")
            if found:
                problems[name] = found
    finally:
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        for name, page in pages.items():
            _show_highlight(page)
            page.screenshot(path=str(SCREENSHOTS / f"{Path(name).stem}.png"))
            page.close()
    assert not problems, "\n\n".join(f"{name}:\n- " + "\n- ".join(p) for name, p in problems.items()) + (
        f"\n\nthe server's log ends:\n{server_log.read_text()[-1500:]}"
    )

"""visrl.core.progress: bars in JupyterLab and terminals, silent under CI, pytest and the batch."""

from visrl.core import progress


def test_bars_are_silent_under_pytest_and_switchable(monkeypatch):
    monkeypatch.delenv("VISRL_PROGRESS", raising=False)
    assert not progress.progress_enabled()  # pytest is running
    with progress.progress_bar(3, "x", "runs") as bar:
        bar.update(2)
        bar.set_postfix(rate=1)
    assert bar.disable  # tqdm's own switched-off bar: it draws nothing
    monkeypatch.setenv("VISRL_PROGRESS", "1")
    assert progress.progress_enabled()
    monkeypatch.setenv("VISRL_PROGRESS", "off")
    assert not progress.progress_enabled()


def test_forced_bar_is_a_tqdm_bar():
    bar = progress.progress_bar(2, "x", "runs", enabled=True)
    bar.update(1)
    assert bar.n == 1
    bar.close()


def test_batch_display_in_a_log_shows_each_state_once_with_the_times():
    import io

    from visrl.core.progress import BatchProgress

    log = io.StringIO()  # not a terminal: one line per change of state
    with BatchProgress(["07_long", "01_short"], {"07_long": 300.0, "01_short": float("nan")}, file=log) as shown:
        assert shown.weight == {"07_long": 300.0, "01_short": 300.0}  # unknown: the median of the known
        shown.cell("07_long", 1, 4)
        shown.cell("07_long", 3, 4)  # a log gets no line per cell
        shown.finished("07_long", True, 12.3)
        shown.cell("07_long", 4, 4)  # late event from the worker: ignored
        shown.finished("01_short", False, 2.0, "CellExecutionError: boom")
    lines = log.getvalue().splitlines()
    states = [line.split("] ", 1)[1] for line in lines]
    assert states == [
        "07_long   queued  (0/2 done)",
        "01_short  queued  (0/2 done)",
        "07_long   running (4 code cells)  (0/2 done)",
        "07_long   ok in 12 s  (1/2 done)",
        "01_short  FAILED in 2 s CellExecutionError: boom  (2/2 done)",
    ]
    assert lines[0].startswith("[00:00 elapsed, ? left]") and "elapsed" in lines[-1] and "00:00 left" in lines[-1]

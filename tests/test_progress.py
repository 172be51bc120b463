"""visrl.core.progress: bars in JupyterLab and terminals, silent under CI, pytest and the batch."""

from visrl.core import progress


def test_bars_are_silent_under_pytest_and_switchable(monkeypatch):
    monkeypatch.delenv("VISRL_PROGRESS", raising=False)
    assert not progress.progress_enabled()  # pytest is running
    with progress.progress_bar(3, "x", "runs") as bar:
        bar.update(2)
        bar.set_postfix(rate=1)
    assert bar.n == 2
    monkeypatch.setenv("VISRL_PROGRESS", "1")
    assert progress.progress_enabled()
    monkeypatch.setenv("VISRL_PROGRESS", "off")
    assert not progress.progress_enabled()


def test_forced_bar_is_a_tqdm_bar():
    bar = progress.progress_bar(2, "x", "runs", enabled=True)
    bar.update(1)
    assert bar.n == 1
    bar.close()

"""Progress bars: ``tqdm.auto`` in JupyterLab and terminals, off when ``VISRL_PROGRESS`` is 0/false/off and by default
under CI and pytest (the conftest and the batch set it to 0 for their kernels, so executed notebooks and logs are not
flooded); ``VISRL_PROGRESS=1`` forces them on."""

from __future__ import annotations

import contextlib
import math
import sys
import time

from tqdm.auto import tqdm

from visrl.core.validation import env_flag


def progress_enabled() -> bool:
    """Whether bars are drawn: ``VISRL_PROGRESS`` decides when set; otherwise not under CI or pytest."""
    setting = env_flag("VISRL_PROGRESS")
    if setting is not None:
        return setting
    return not (env_flag("CI") or env_flag("PYTEST_CURRENT_TEST") or "pytest" in sys.modules)


def progress_bar(total: int | None = None, desc: str = "", unit: str = "it", enabled: bool | None = None):
    enabled = progress_enabled() if enabled is None else enabled
    return tqdm(total=total, desc=desc, unit=unit, leave=False, dynamic_ncols=True, disable=not enabled)


class BatchProgress(contextlib.AbstractContextManager):
    """One display over a batch of notebooks: a line per notebook above one bar of the batch's elapsed and remaining
    time. Progress counts expected seconds (``weights``: each notebook's last run time, else the median) filled by
    the share of code cells started; a log gets one line per change."""

    def __init__(self, names, weights: dict | None = None, file=None):
        self.file = file if file is not None else sys.stderr
        self.live = bool(getattr(self.file, "isatty", lambda: False)())
        self.names = list(names)
        given = {n: float(v) for n, v in (weights or {}).items() if v is not None and math.isfinite(v) and v > 0}
        known = sorted(given.values())
        self.weight = {n: given.get(n, known[len(known) // 2] if known else 1.0) for n in self.names}
        self.share = dict.fromkeys(self.names, 0.0)
        self.done, self.ended = 0, set()
        self.start = time.perf_counter()
        self.width = max(map(len, self.names), default=0)
        self.lines, self.bar = {}, None
        if self.live:
            for i, n in enumerate(self.names):
                self.lines[n] = tqdm(total=1, bar_format="{desc}", position=i, file=self.file, leave=True)
            self.bar = tqdm(
                total=sum(self.weight.values()),
                position=len(self.names),
                file=self.file,
                leave=True,
                smoothing=0,  # remaining time from the mean rate of the whole batch so far
                dynamic_ncols=True,
                bar_format="{desc} {percentage:3.0f}%|{bar}| {elapsed} elapsed, {remaining} left",
            )
        for n in self.names:
            self._show(n, "queued")

    def _work_done(self) -> float:
        return sum(self.weight[n] * self.share[n] for n in self.names)

    def _show(self, name: str, state: str) -> None:
        text = f"{name.ljust(self.width)}  {state}"
        if self.live:
            self.lines[name].set_description_str(text)
            self.bar.set_description_str(f"{self.done}/{len(self.names)} notebooks", refresh=False)
            self.bar.update(self._work_done() - self.bar.n)
            return
        elapsed = time.perf_counter() - self.start
        fraction = self._work_done() / sum(self.weight.values())
        left = tqdm.format_interval(elapsed * (1 - fraction) / fraction) if fraction > 0 else "?"
        times = f"{tqdm.format_interval(elapsed)} elapsed, {left} left"
        print(f"[{times}] {text}  ({self.done}/{len(self.names)} done)", file=self.file, flush=True)

    def cell(self, name: str, k: int, n: int) -> None:
        """Code cell ``k`` of ``n`` of ``name`` started (ignored once finished: a worker's event can follow its result)."""
        if name in self.ended:
            return
        self.share[name] = (k - 1) / max(n, 1)
        if self.live or k == 1:  # a log gets one line per notebook start, not one per cell
            self._show(name, f"running cell {k} of {n}" if self.live else f"running ({n} code cells)")

    def finished(self, name: str, ok: bool, seconds: float, error: str = "") -> None:
        self.ended.add(name)
        self.share[name] = 1.0
        self.done += 1
        self._show(name, f"ok in {seconds:.0f} s" if ok else f"FAILED in {seconds:.0f} s {error}".rstrip())

    def tick(self) -> None:
        if self.bar is not None:
            self.bar.refresh()

    def close(self) -> None:
        if self.bar is None:
            return
        # tqdm garbles stacked bars that close one by one: clear them all, then print their final text
        final = [line.desc for line in self.lines.values()] + [str(self.bar)]
        for shown in [self.bar, *reversed(self.lines.values())]:  # bottom up
            shown.leave = False
            shown.close()
        print("\n".join(final), file=self.file, flush=True)
        self.bar = None

    def __exit__(self, *exc) -> None:
        self.close()

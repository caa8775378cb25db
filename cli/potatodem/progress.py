"""Progress of a batch of runs on stderr: a rich bar on a terminal, counted lines elsewhere.

Both show runs done out of the runs to compute (finished runs found in the store are
counted apart, as reused), failures and the estimated time left. Nothing here goes to
stdout, so ``--json`` output stays machine-readable.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    SpinnerColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)


def batch_title(labels: Sequence[str]) -> str:
    """What the runs of a batch share: ``drop 350 mm`` for ``drop 350 mm, e = 0.6840``, …"""
    if not labels:
        return "no runs"
    if len(labels) == 1:
        return labels[0]
    common = labels[0]
    for label in labels[1:]:
        while not label.startswith(common):
            common = common[:-1]
    cut = common.rfind(",")
    common = (common[:cut] if cut > 0 else common).strip(" ,=")
    return common or labels[0]


def _eta(elapsed_s: float, done: int, left: int) -> str:
    if done == 0 or left == 0:
        return "-" if left else "0 s"
    seconds = elapsed_s / done * left
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min"


class BatchProgress:
    """Progress of one batch; ``ran``/``failed`` once per run computed, then ``close``."""

    def __init__(
        self,
        title: str,
        total: int,
        reused: int,
        where: str,
        console: Console | None = None,
        report: Callable[[str], None] | None = None,
    ):
        self.title, self.total, self.reused, self.where = title, total, reused, where
        self.done = self.failures = 0
        self.started = time.perf_counter()
        self._console = console
        self._report = report
        self._bar = None
        if console is not None and console.is_terminal and total:
            self._bar = Progress(
                SpinnerColumn(),
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("[red]{task.fields[failed]} failed", justify="right"),
                TimeElapsedColumn(),
                TextColumn("ETA"),
                TimeRemainingColumn(),
                console=console,
                transient=False,
            )
            self._task = self._bar.add_task(self._description(), total=total, failed=0)
            self._bar.start()
        elif console is not None and total > 1:
            self._line(f"{title}: {total} runs to compute{self._reused()} ({where})")
        elif console is not None and not total and reused:
            self._line(f"{title}: all {reused} runs reused")

    def _reused(self) -> str:
        return f", {self.reused} reused" if self.reused else ""

    def _description(self) -> str:
        return f"{self.title}{self._reused()} · {self.where}"

    def _line(self, text: str) -> None:
        if self._console is not None:
            self._console.print(text, markup=False, highlight=False, soft_wrap=True)
        elif self._report is not None:
            self._report(text)

    def _step(self, label: str, how: str, run: str) -> None:
        self.done += 1
        if self._bar is not None:
            self._bar.update(self._task, advance=1, failed=self.failures)
            return
        if self._console is None:  # no progress display: one report line per run
            self._line(f"  {label}: {how} ({run})")
            return
        elapsed = time.perf_counter() - self.started
        failed = f", {self.failures} failed" if self.failures else ""
        eta = _eta(elapsed, self.done, self.total - self.done)
        self._line(f"  [{self.done}/{self.total}{failed}, ETA {eta}] {label}: {how} ({run})")

    def reused_run(self, label: str, run: str) -> None:
        """A run found finished (only reported where there is no progress display)."""
        if self._console is None:
            self._line(f"  {label}: reused ({run})")

    def ran(self, label: str, how: str, run: str) -> None:
        self._step(label, how, run)

    def failed(self, label: str, message: str, run: str) -> None:
        self.failures += 1
        self._step(label, f"FAILED: {message}", run)
        if self._bar is not None:  # a failure is worth a line of its own above the bar
            self._bar.console.print(
                f"  {label}: FAILED: {message} ({run})", markup=False, highlight=False
            )

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None


def stderr_console() -> Console:
    return Console(stderr=True)

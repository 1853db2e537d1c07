"""Progress of a run (cells) and of its report (steps): a tqdm bar, or plain lines off a terminal."""

from __future__ import annotations

import shutil
import sys
import time
from typing import Any

import click


def _short(name: str, width: int = 100) -> str:
    """``name`` cut in the middle to ``width`` characters (cell names repeat long labels)."""
    if len(name) <= width:
        return name
    half = (width - 1) // 2
    return f"{name[:half]}…{name[-half:]}"


def _clock(seconds: float) -> str:
    s = round(seconds)
    return (
        f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"
    )


def _size() -> dict[str, int]:
    """tqdm's ``ncols`` and ``nrows``, explicit: some pseudo-terminals report 0 × 0, which
    tqdm takes for a screen too small to draw on."""
    cols, rows = shutil.get_terminal_size((100, 20))
    return {"ncols": cols or 100, "nrows": rows or 20}


class _Progress:
    """Cells done/total with rate and ETA: a tqdm bar on a terminal, a few plain lines otherwise.

    Off a terminal (a log file, CI), a line is printed for the first computed cell, each
    further tenth of the matrix, at least every :attr:`EVERY_S` seconds, each failure and
    the last cell; a failure's error is printed in full once, later cells failing with the
    same error say so.
    """

    EVERY_S = 30.0

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.bar: Any = None
        self.tty = sys.stderr.isatty()
        self.t0: float | None = None
        self.first = 0  # cells done (stored) when the first outcome arrived, minus one
        self.calls = 0
        self.last_line = 0.0
        self.last_tenth = -1
        self.errors: set[str] = set()

    def begin(self) -> None:
        """Mark the start of the computation (the trials are loaded): rates count from here."""
        self.t0 = time.monotonic()

    def _failure(self, outcome: Any) -> str | None:
        if outcome.status == "ok":
            return None
        if outcome.error in self.errors:
            return f"failed: {_short(outcome.cell.name)} (the same error as above)"
        self.errors.add(outcome.error)
        return f"failed: {_short(outcome.cell.name)}: {outcome.error}"

    def __call__(self, outcome: Any, done: int, total: int) -> None:
        if self.quiet:
            return
        now = time.monotonic()
        if self.t0 is None:
            self.t0 = now - outcome.seconds
        if self.calls == 0:
            self.first = done - 1
        self.calls += 1
        failure = self._failure(outcome)
        if self.tty:
            self._bar(total).update(1)
            if failure:
                self.bar.write(f"segpose: {failure}")
            return
        tenth = done * 10 // max(total, 1)
        if (
            failure is None
            and done not in (self.first + 1, total)
            and tenth <= self.last_tenth
            and now - self.last_line < self.EVERY_S
        ):
            return
        self.last_line, self.last_tenth = now, tenth
        computed, elapsed = done - self.first, max(now - self.t0, 1e-9)
        rate = computed / elapsed
        # one cell (it also waited for the workers to start) says little of the rest
        eta = "done" if done == total else "ETA ?" if computed < 2 else ""
        eta = eta or f"ETA {_clock((total - done) / rate)}"
        status = "ok" if failure is None else "FAILED"
        click.echo(
            f"segpose: [{done}/{total}] {100 * done // max(total, 1)}% {rate:.2f} cells/s "
            f"{_clock(elapsed)} elapsed, {eta}; {_short(outcome.cell.name, 80)} {status}",
            err=True,
        )
        if failure:
            click.echo(f"segpose: {failure}", err=True)

    def _bar(self, total: int) -> Any:
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=self.first, unit="cell", desc="cells", **_size())
            if self.t0 is not None:  # rate and ETA from the start of the computation
                self.bar.start_t = self.bar.last_print_t = self.bar._time() - (
                    time.monotonic() - self.t0
                )
        return self.bar

    def close(self) -> None:
        """Close the bar (if any)."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None


class _ReportProgress:
    """The report's steps (tables, each group of figures) with ETA: a bar, or a line per step."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.bar: Any = None
        self.tty = sys.stderr.isatty()
        self.t0 = time.monotonic()

    def __call__(self, what: str, done: int, total: int) -> None:
        if self.quiet:
            return
        if self.tty:
            if self.bar is None:
                from tqdm import tqdm

                self.bar = tqdm(total=total, unit="step", desc="report", **_size())
            self.bar.total = total
            self.bar.set_postfix_str(_short(what, 40), refresh=False)
            self.bar.update(done - self.bar.n)
            return
        if done == 0:
            steps = f"{total} steps (figures drawn while the tables are written)"
            click.echo(f"segpose: report: {steps}", err=True)
            return
        click.echo(
            f"segpose: report [{done}/{total}] {_short(what, 80)} "
            f"({_clock(time.monotonic() - self.t0)} elapsed)",
            err=True,
        )

    def close(self) -> None:
        """Close the bar (if any)."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None

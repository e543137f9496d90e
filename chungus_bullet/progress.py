"""Progress for long commands (campaigns, `dataset make`, `train`, the evals): a tqdm bar with its
ETA on a terminal; elsewhere (CI, a log file) a plain line every few percent. `StatusLine`: an
episode's one live line (it has no total to count to)."""
from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, total: int, desc: str, initial: int = 0, unit: str = "it", stream=None, every: float = 5.0,
                 enabled: bool = True):
        self.total, self.n, self.desc, self.unit = int(total), int(initial), desc, unit
        self.stream = stream or sys.stderr
        self.enabled = enabled and self.total > 0
        self.every = every
        self._t0 = time.perf_counter()
        self._n0 = self.n
        self._last_pct = -every
        self.bar = None
        if self.enabled and getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, initial=self.n, desc=desc, unit=unit, file=self.stream, dynamic_ncols=True)
        elif self.enabled and self.n:
            self._line()

    def update(self, n: int = 1, note: str | None = None) -> None:
        self.n += n
        if not self.enabled:
            return
        if self.bar is not None:
            if note:
                self.bar.set_postfix_str(note, refresh=False)
            self.bar.update(n)
            return
        pct = 100.0 * self.n / self.total
        if pct - self._last_pct >= self.every or self.n >= self.total:
            self._line(note)

    def _line(self, note: str | None = None) -> None:
        pct = 100.0 * self.n / self.total
        self._last_pct = pct - pct % self.every
        dt = time.perf_counter() - self._t0
        done = self.n - self._n0
        eta = f", ETA {_hms(dt / done * (self.total - self.n))}" if done > 0 and self.n < self.total else ""
        self.stream.write(f"{self.desc}: {self.n}/{self.total} {self.unit}s ({pct:.0f}%), {_hms(dt)}{eta}"
                          + (f" - {note}" if note else "") + "\n")
        self.stream.flush()

    def write(self, text: str) -> None:
        """A message that does not break the bar."""
        if self.bar is not None:
            self.bar.write(text, file=self.stream)
        else:
            self.stream.write(text + "\n")
            self.stream.flush()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _hms(s: float) -> str:
    s = int(round(s))
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"


class StatusLine:
    """One live status line on a terminal (carriage return), a plain line every 10 s of simulated
    time otherwise; `message` prints a line above it."""

    def __init__(self, enabled: bool, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last_wall = 0.0
        self._last_sim = -1e9
        self._width = 0

    def update(self, text: str, sim_t: float) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if self.tty:
            if now - self._last_wall < 0.25:
                return
            self._last_wall = now
            self.stream.write("\r" + text + " " * max(0, self._width - len(text)))
            self.stream.flush()
            self._width = len(text)
        elif sim_t - self._last_sim >= 10.0:
            self._last_sim = sim_t
            self.stream.write(text + "\n")
            self.stream.flush()

    def message(self, text: str) -> None:
        if not self.enabled:
            return
        if self.tty and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self._width = 0
        self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty and self._width:
            self.stream.write("\n")
            self.stream.flush()

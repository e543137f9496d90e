"""Wall time per pipeline stage of an episode, without a timing argument on every API.

    timings = Timings()
    with timings.active():                 # the episode loop
        ...
        with stage("mapping"):             # anywhere below it: the env, a method, a predictor
            emap.update_depth(...)
        add("perception", seconds)         # a span measured by hand (a pause taken out of it)

Outside an active `Timings` both are no-ops, so a module used on its own (a test, a notebook)
times nothing. The stages are the episode's: render, perception, mapping, control, physics.
"""
from __future__ import annotations

import time
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field

STAGES = ("render", "perception", "mapping", "control", "physics")

_ACTIVE: ContextVar[Timings | None] = ContextVar("chungus_bullet_timings", default=None)


@dataclass
class Timings:
    """Wall seconds per stage, summed over the episode, and the calls (divide for per tick / call)."""
    render: float = 0.0
    perception: float = 0.0
    mapping: float = 0.0
    control: float = 0.0
    physics: float = 0.0
    calls: dict = field(default_factory=lambda: dict.fromkeys(STAGES, 0))

    def add(self, stage: str, seconds: float, calls: int = 1) -> None:
        setattr(self, stage, getattr(self, stage) + seconds)
        self.calls[stage] += calls

    def total(self) -> float:
        return sum(getattr(self, s) for s in STAGES)

    @contextmanager
    def active(self):
        """Make this the Timings that `stage` and `add` charge, for the `with` block."""
        token = _ACTIVE.set(self)
        try:
            yield self
        finally:
            _ACTIVE.reset(token)


def add(stage: str, seconds: float, calls: int = 1) -> None:
    """Charge `seconds` to `stage` of the active Timings (nothing when none is active)."""
    t = _ACTIVE.get()
    if t is not None:
        t.add(stage, seconds, calls)


@contextmanager
def stage(name: str, calls: int = 1):
    """Charge the `with` block's wall time to stage `name` of the active Timings."""
    t0 = time.perf_counter()
    try:
        yield
    finally:
        add(name, time.perf_counter() - t0, calls)

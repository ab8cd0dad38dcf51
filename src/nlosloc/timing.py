"""Time spent per stage of the pipeline, for the benchmarks.

A :class:`StageTimer` is handed down the pipeline (front end, perception,
likelihoods, filter); each stage adds its wall-clock time under its name.
Code that gets no timer pays nothing: :func:`stage` then returns a null
context.
"""

from __future__ import annotations

import time
from collections import defaultdict
from contextlib import contextmanager, nullcontext


class StageTimer:
    """Seconds and calls accumulated per stage name."""

    def __init__(self):
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)

    @contextmanager
    def __call__(self, name: str):
        """Time the enclosed block under ``name``."""
        t = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] += time.perf_counter() - t
            self.calls[name] += 1

    def as_dict(self) -> dict:
        """``{stage: {"seconds": s, "calls": n}}``."""
        return {k: {"seconds": v, "calls": self.calls[k]} for k, v in self.seconds.items()}


def stage(timer: StageTimer | None, name: str):
    """A context timing ``name`` on ``timer``, or doing nothing when ``timer`` is None."""
    return nullcontext() if timer is None else timer(name)

"""Run independent transforms of different field components concurrently.

With pyFFTW each component's transform is its own FFTW plan, and ``FFTW.execute`` releases the
GIL, so the six inverse (and three forward) transforms of a step can run on separate threads
with single-threaded plans.  Compared with FFTW's internal threads this needs two hand-offs per
phase instead of a barrier inside every plan stage, so it does not collapse when a core is busy
with another process (docs/performance.md, "Measurements behind design choices").  Each transform is still computed by one
plan, so the values do not depend on which thread ran it.
"""
from __future__ import annotations

import weakref
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Sequence


def _run_all(tasks: Sequence[Callable[[], None]]) -> None:
    for task in tasks:
        task()


class ComponentExecutor:
    """Run ``groups[w]`` (a list of zero-argument callables) on worker w, all workers at once.

    Worker 0 is the calling thread; the other ``workers - 1`` are a private thread pool, shut
    down when the executor is garbage-collected.  ``workers = 1`` runs everything inline.
    """

    def __init__(self, workers: int):
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.workers = int(workers)
        self._pool = None
        if self.workers > 1:
            self._pool = ThreadPoolExecutor(max_workers=self.workers - 1,
                                            thread_name_prefix="turbagg-fft")
            weakref.finalize(self, self._pool.shutdown, wait=False)

    def run(self, groups: Sequence[Sequence[Callable[[], None]]]) -> None:
        if len(groups) > self.workers:
            raise ValueError(f"{len(groups)} task groups for {self.workers} workers")
        if self._pool is None or len(groups) == 1:
            for g in groups:
                _run_all(g)
            return
        futures = [self._pool.submit(_run_all, g) for g in groups[1:]]
        _run_all(groups[0])
        for f in futures:
            f.result()  # re-raises a worker's exception here


def split(tasks: Sequence[Callable[[], None]], workers: int) -> list[list[Callable[[], None]]]:
    """Contiguous near-equal split of ``tasks`` into ``workers`` groups (larger groups first)."""
    workers = max(1, min(workers, len(tasks)))
    size, extra = divmod(len(tasks), workers)
    out, start = [], 0
    for w in range(workers):
        stop = start + size + (1 if w < extra else 0)
        out.append(list(tasks[start:stop]))
        start = stop
    return out

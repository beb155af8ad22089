"""ComponentExecutor: all tasks run once, groups run concurrently, errors propagate."""
import threading

import pytest

from turbagg.fluid.executor import ComponentExecutor, split


def test_split_groups():
    tasks = list(range(6))
    assert split(tasks, 2) == [[0, 1, 2], [3, 4, 5]]
    assert split(tasks[:3], 2) == [[0, 1], [2]]
    assert split(tasks[:3], 5) == [[0], [1], [2]]
    assert split(tasks, 1) == [tasks]


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_runs_every_task_once(workers):
    ex = ComponentExecutor(workers)
    seen, names = [], set()
    lock = threading.Lock()

    def task(i):
        def run():
            with lock:
                seen.append(i)
                names.add(threading.current_thread().name)
        return run

    ex.run(split([task(i) for i in range(7)], workers))
    assert sorted(seen) == list(range(7))
    assert 1 <= len(names) <= workers


def test_groups_run_concurrently():
    ex = ComponentExecutor(3)
    barrier = threading.Barrier(3, timeout=10)  # breaks (raises) unless all 3 groups overlap
    ex.run([[barrier.wait], [barrier.wait], [barrier.wait]])


def test_worker_error_propagates():
    ex = ComponentExecutor(2)

    def boom():
        raise RuntimeError("worker failed")

    with pytest.raises(RuntimeError, match="worker failed"):
        ex.run([[lambda: None], [boom]])
    with pytest.raises(ValueError):
        ex.run([[], [], []])
    with pytest.raises(ValueError):
        ComponentExecutor(0)

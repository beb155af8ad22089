"""The fluid benchmark measures what it documents (tiny size, no timed assertions).

Wall times cannot be asserted in a test, so the tests below replace the benchmark's clock by a
counter of executed FFT plans: every "duration" it reports then becomes the number of
transforms run inside the timed region, which is known exactly.  The plans are counted through
a thin wrapper around ``pyfftw.FFTW`` (and ``rfftn``/``irfftn`` for the other backends) that
records each execution and then runs the real plan, so the numbers computed are unchanged.
This checks that the step timed is the solver's step (its own pruned transforms, nothing
else), that the floor is 9 full 3-D transforms (6 inverse, 3 forward) with the step's per-plan
threads and dtype, that the "transforms as the step runs them" are the very plans of the step,
and that each reported number is the median of its own measurement.
"""
import resource
import statistics
from types import SimpleNamespace

import numpy as np
import pyfftw
import pytest
import scipy.fft

import turbagg.bench.fluid as fluid_bench
from turbagg.bench.fluid import bench_fft_backends, bench_fluid
from turbagg.fluid import initial
from turbagg.fluid.solver import FluidSolver

#: documented keys of bench_fluid (docstring; docs/performance_fluid.md lists the CLI's JSON);
#: on MPI ranks comm_bytes_per_step and comm_bytes_per_step_model join them (tests/mpi)
KEYS = {"n", "dtype", "threads", "backend", "repeats", "step_s", "fft_floor_s", "ratio",
        "fft_step_s", "ratio_step_ffts", "fft_floor_internal_s", "peak_rss_mb", "setup_s", "run_backend", "device",
        "ranks"}


class _Ledger:
    """Executed transforms, in order, and a clock that reads their count."""

    def __init__(self):
        self.log = []     # one entry per executed transform: the plan record
        self.marks = []   # the count at every clock read

    def clock(self):
        self.marks.append(len(self.log))
        return float(len(self.log))

    def intervals(self):
        """The transforms run between consecutive pairs of clock reads (t0 = clock(); work;
        clock() - t0), as lists of plan records."""
        assert len(self.marks) % 2 == 0
        return [self.log[a:b] for a, b in zip(self.marks[0::2], self.marks[1::2])]


@pytest.fixture
def ledger(monkeypatch):
    led = _Ledger()
    real_fftw = pyfftw.FFTW

    class CountingFFTW:
        """pyfftw.FFTW that records each execute() before running the real plan."""

        def __init__(self, a, b, axes, direction, flags, threads):
            self._plan = real_fftw(a, b, axes=axes, direction=direction, flags=flags,
                                   threads=threads)
            self.axes, self.direction, self.threads = tuple(axes), direction, threads
            self.dtype = a.dtype if direction == "FFTW_FORWARD" else b.dtype  # the real side
            self.full = len(self.axes) == 3

        def execute(self):
            led.log.append(self)
            self._plan.execute()

    def counting(module, name):
        real = getattr(module, name)
        tag = SimpleNamespace(axes=(0, 1, 2), full=True, threads=None, dtype=None,
                              direction="FFTW_FORWARD" if name == "rfftn" else "FFTW_BACKWARD")

        def run(*args, **kw):
            led.log.append(tag)
            return real(*args, **kw)
        monkeypatch.setattr(module, name, run)

    monkeypatch.setattr(pyfftw, "FFTW", CountingFFTW)
    for module in (scipy.fft, np.fft):
        counting(module, "rfftn")
        counting(module, "irfftn")
    monkeypatch.setattr(fluid_bench, "time", SimpleNamespace(perf_counter=led.clock))
    return led


def _kinds(plans):
    return sorted((p.axes, p.direction) for p in plans)


def _directions(plans):
    return [p.direction for p in plans]


@pytest.mark.parametrize("threads", [1, 2])
def test_bench_fluid_times_the_step_and_its_transforms(ledger, threads):
    """With the clock counting transforms, step_s is the number run by one real solver step,
    fft_step_s the same plans again, fft_floor_s exactly 9 full 3-D transforms; the ratios are
    quotients of these separate counts (4 for the 2/3 rule at n = 16: each pruned transform
    runs 4 one-dimensional stages)."""
    repeats = 3
    # an independent solver with the benchmark's documented parameters: what one step runs
    ref = FluidSolver(16, 0.001, 0.005, forcing_power=0.015, k_f=5.0, threads=threads)
    per_plan = threads // 2 if threads >= 2 else 1  # FluidSolver: 2 workers of threads // 2
    st = ref.make_state(initial.random_field(ref.grid, seed=1, energy=0.1, k_peak=3.0))
    n0 = len(ledger.log)
    ref.step(st)
    one_step = ledger.log[n0:]
    # pruned transforms (fft.py): 4 one-dimensional stages each for 6 inverse and 3 forward
    assert len(one_step) == 4 * 9 and not any(p.full for p in one_step)
    ledger.log.clear()
    ledger.marks.clear()

    r = bench_fluid(n=16, repeats=repeats, threads=threads)
    assert set(r) == KEYS
    assert (r["n"], r["dtype"], r["threads"], r["backend"], r["repeats"]) == (
        16, "float64", threads, "pyfftw", repeats)

    iv = ledger.intervals()
    assert iv[0] == []  # the solver's construction: planning executes no plan
    step_iv = [x for x in iv if x and not x[0].full]
    full_iv = [x for x in iv if x and x[0].full]
    # timed steps, then the same transforms replayed: 2 * repeats intervals of 1-D plans
    assert len(step_iv) == 2 * repeats
    for x in step_iv:
        assert len(x) == len(one_step)
        # (two workers interleave their groups: compare as multisets)
        assert _kinds(x) == _kinds(one_step)
        assert {id(p) for p in x} == {id(p) for p in step_iv[0]}  # the very same plans
        assert all(p.threads == per_plan for p in x)
    # the floor (and with 2 workers the all-threads reference): 9 full transforms each
    assert len(full_iv) == repeats * (2 if threads > 1 else 1)
    for k, x in enumerate(full_iv):
        assert sorted(_directions(x)) == ["FFTW_BACKWARD"] * 6 + ["FFTW_FORWARD"] * 3
        assert all(p.full and p.dtype == np.float64 for p in x)
        assert not {id(p) for p in x} & {id(p) for p in step_iv[0]}  # plans of their own
        floor = k < repeats
        assert all(p.threads == (per_plan if floor else threads) for p in x)
    # the warm-up and timed steps all ran: (3 + repeats) steps, then the replayed transforms
    n_1d = sum(not p.full for p in ledger.log)
    assert n_1d == (3 + repeats + repeats) * len(one_step)

    assert r["step_s"] == len(one_step)
    assert r["fft_step_s"] == len(one_step)
    assert r["fft_floor_s"] == 9
    assert r["fft_floor_internal_s"] == 9
    assert r["ratio"] == len(one_step) / 9
    assert r["ratio_step_ffts"] == 1.0
    assert r["setup_s"] == 0.0


def test_bench_fluid_reports_medians(ledger, monkeypatch):
    """Each reported time is the median of its own repeats: with a clock that adds k extra
    units at its k-th read (repeat-dependent "durations"), step_s, fft_step_s and fft_floor_s
    are the medians of their own intervals, not of another phase's."""
    base = ledger.clock
    reads = []

    def skewed():
        reads.append(None)
        return base() + len(reads) ** 2  # intervals grow with time: medians differ per phase
    monkeypatch.setattr(fluid_bench, "time", SimpleNamespace(perf_counter=skewed))
    r = bench_fluid(n=16, repeats=5, threads=1)
    marks = ledger.marks
    t = [m + (k + 1) ** 2 for k, m in enumerate(marks)]
    d = [b - a for a, b in zip(t[0::2], t[1::2])]
    setup, steps, ffts, floor = d[0], d[1:6], d[6:11], d[11:16]
    assert len(d) == 16
    assert r["setup_s"] == setup
    assert r["step_s"] == statistics.median(steps)
    assert r["fft_step_s"] == statistics.median(ffts)
    assert r["fft_floor_s"] == statistics.median(floor)
    assert len({r["step_s"], r["fft_step_s"], r["fft_floor_s"]}) == 3
    assert r["ratio"] == r["step_s"] / r["fft_floor_s"]
    assert r["ratio_step_ffts"] == r["step_s"] / r["fft_step_s"]


def test_bench_fluid_real_clock_and_memory():
    """Unpatched run: positive times, one worker (threads = 1) makes the all-threads reference
    the floor itself (documented), and peak_rss_mb is this process's getrusage peak in MiB
    (between the peaks before and after the call; a KiB/bytes mix-up is off by 1024x)."""
    ru = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    r = bench_fluid(n=16, repeats=3, threads=1)
    ru_after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    assert set(r) == KEYS
    assert all(r[k] > 0 for k in ("step_s", "fft_floor_s", "fft_step_s", "setup_s"))
    assert r["fft_floor_internal_s"] == r["fft_floor_s"]
    assert ru <= r["peak_rss_mb"] <= ru_after
    with pytest.raises(ValueError, match="repeats"):
        bench_fluid(n=16, repeats=0, threads=1)


def test_bench_fft_backends_time_one_transform_each(ledger):
    """Every backend is listed with its thread count, and each reported time covers exactly one
    transform of the named direction."""
    r = bench_fft_backends(n=8, repeats=3, threads=1)
    assert set(r) == {"pyfftw", "scipy", "numpy"}
    assert all(v["threads"] == 1 for v in r.values())
    for v in r.values():
        assert v["forward_s"] == 1.0 and v["backward_s"] == 1.0
    iv = ledger.intervals()
    assert len(iv) == 3 * 2 * 3
    assert [_directions(x) for x in iv] == [["FFTW_FORWARD"], ["FFTW_BACKWARD"]] * 9

"""Fluid step benchmark: wall time of one step against the floor set by its 9 FFTs.

``turbagg bench fluid`` calls :func:`bench_fluid`.  The floor is measured on the solver's own
FFT plans and buffers (same library, threads, dtype and plans as the step), so the ratio shows
what the step spends outside the transforms (memory passes of the fused kernels, overheads).
"""
from __future__ import annotations

import resource
import sys
import time

import numpy as np


def _peak_rss_mb() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / 1024.0 ** 2 if sys.platform == "darwin" else r / 1024.0  # bytes on macOS, KiB else


def _time_transforms(run_phases, refill, repeats, sync):
    out = []
    for _ in range(repeats):
        refill()  # the c2r inputs are overwritten by the transforms; not timed
        sync()
        t = time.perf_counter()
        run_phases()
        sync()
        out.append(time.perf_counter() - t)
    return out


def bench_fluid(n: int = 128, dtype: str = "float64", threads: int | None = None,
                fft: str = "auto", repeats: int = 20, backend: str = "cpu") -> dict:
    """Time a forced-turbulence step (nu = 0.001, dt = 0.005, P = 0.015, k_f = 5, as the paper).

    Returns a dict with ``step_s`` (median wall time of one full step after 3 warm-up steps),
    ``fft_floor_s`` (median wall time of the 9 transforms of one step, 6 inverse + 3 forward,
    as full 3-D plans of the same backend with the same per-plan threads and dtype, run on the
    same workers as the step), ``ratio = step_s / fft_floor_s``, ``fft_step_s`` and
    ``ratio_step_ffts`` (the same for the transforms exactly as the step runs them: pruned
    with the 2/3 rule, see turbagg.fluid.fft), ``fft_floor_internal_s`` (the 9 full transforms
    one after the other, each plan using all threads internally; equals fft_floor_s when the
    step uses one worker, see turbagg.fluid.executor), ``peak_rss_mb`` (peak resident
    memory of the process so far, from getrusage, taken after the timed steps), ``setup_s``
    (solver construction including FFTW planning), ``ranks`` (and on MPI ranks the bytes each
    sends per step, see :func:`_ranks`), and ``n``, ``dtype``, ``threads``,
    ``backend`` (the FFT library), ``repeats``, ``run_backend`` (``run.backend``: where the
    step ran) and ``device`` (its processor or card). On a GPU every timed interval ends by
    waiting for the device (:attr:`turbagg.backends.Backend.synchronize`).
    """
    from turbagg.backends import get_backend
    from turbagg.fluid import initial
    from turbagg.fluid.executor import split
    from turbagg.fluid.solver import FluidSolver

    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    be = get_backend(backend)
    be.set_threads(threads or 0)  # the kernels' threads, as a run sets them
    sync = be.synchronize
    t0 = time.perf_counter()
    solver = FluidSolver(n, 0.001, 0.005, dtype=dtype, forcing_power=0.015, k_f=5.0, fft=fft,
                         threads=threads or be.default_threads(), backend=be)
    setup_s = time.perf_counter() - t0
    # on MPI ranks rank 0 builds the initial field and sends each rank its block
    u_hat = initial.random_field(solver.grid, seed=1, energy=0.1, k_peak=3.0) if solver.layout.rank == 0 else None
    state = solver.make_state(u_hat)
    for _ in range(3):
        solver.step(state)

    step_t = []
    for _ in range(repeats):
        sync()
        t = time.perf_counter()
        solver.step(state)
        sync()
        step_t.append(time.perf_counter() - t)
    solver.check_finite(state)
    peak_rss_mb = _peak_rss_mb()  # before the extra floor plans below

    s = solver
    spec_in = s._spec.copy()  # the six c2r inputs of the last step

    # the transforms the step runs (pruned for band-limited data with the 2/3 rule)
    def refill_step():
        s._spec[...] = spec_in

    def step_phases():
        s._executor.run(s._bwd_groups)
        s._executor.run(s._fwd_groups)

    ffts_t = _time_transforms(step_phases, refill_step, repeats, sync)

    # the floor: the same 9 transforms unpruned (full 3-D plans), planned by the same backend
    # with the same per-plan threads and dtype, run on the same workers as the step, on
    # buffers of their own (planning scribbles on its buffers)
    def full_plans(backend):
        f_spec, f_phys, f_lamb, f_out = (backend.empty_spectral(6), backend.empty_real(6),
                                         backend.empty_real(3), backend.empty_spectral(3))
        bwd = [backend.plan_backward(f_spec[c], f_phys[c]) for c in range(6)]
        fwd = [backend.plan_forward(f_lamb[c], f_out[c]) for c in range(3)]
        f_lamb[...] = s._lamb

        def refill():
            f_spec[...] = spec_in
        return bwd, fwd, refill

    bwd, fwd, refill = full_plans(s._step_fft)
    bwd_g, fwd_g = split(bwd, s.fft_workers), split(fwd, s.fft_workers)

    def floor_phases():
        s._executor.run(bwd_g)
        s._executor.run(fwd_g)

    floor_t = _time_transforms(floor_phases, refill, repeats, sync)

    # for reference: the 9 full transforms one after the other, each plan using all threads
    # internally (the usual arrangement; it stalls when a core is busy, see executor.py)
    if s.fft_workers > 1:
        bwd_i, fwd_i, refill_i = full_plans(s.fft)  # the public backend: all threads per plan

        def internal_phases():
            for run in bwd_i + fwd_i:
                run()

        internal_t = _time_transforms(internal_phases, refill_i, repeats, sync)
    else:
        internal_t = floor_t

    step_s = float(np.median(step_t))
    floor_s = float(np.median(floor_t))
    ffts_s = float(np.median(ffts_t))
    internal_s = float(np.median(internal_t))
    out = _ranks(s, peak_rss_mb)
    return out | {
        "n": int(n),
        "dtype": solver.dtype,
        "threads": solver.threads,
        "backend": solver.fft.name,
        "repeats": int(repeats),
        "step_s": step_s,
        "fft_floor_s": floor_s,
        "ratio": step_s / floor_s,
        "fft_step_s": ffts_s,
        "ratio_step_ffts": step_s / ffts_s,
        "fft_floor_internal_s": internal_s,
        "peak_rss_mb": out["peak_rss_mb"],
        "setup_s": setup_s,
        "run_backend": be.name,
        "device": be.device(),
    }


def _ranks(solver, peak_rss_mb: float) -> dict:
    """On MPI ranks: ``ranks``, ``peak_rss_mb`` (the largest rank's), and the bytes each rank
    sends per step in the 9 transforms (6 backward, 3 forward; the step's transforms are full
    ones on ranks), ``comm_bytes_per_step`` from the transposes' MPI datatypes and
    ``comm_bytes_per_step_model`` from the slab model (:mod:`turbagg.backends.mpi_fft`). One
    process: ``ranks`` = 1 and its own peak memory."""
    layout = solver.layout
    out = {"ranks": layout.ranks, "peak_rss_mb": layout.max(float(peak_rss_mb))}
    if layout.distributed:
        forward, backward = solver.fft.sent_bytes()
        out["comm_bytes_per_step"] = 6 * backward + 3 * forward
        out["comm_bytes_per_step_model"] = 9 * solver.fft.modelled_bytes()
    return out


def bench_fft_backends(n: int = 128, dtype: str = "float64", threads: int | None = None,
                       repeats: int = 10) -> dict:
    """Median wall time of one full 3-D forward (r2c) and backward (c2r) transform per backend.

    Returns ``{backend: {"forward_s": .., "backward_s": ..}}`` for the importable backends (the
    measurement behind ``fft="auto"``, see turbagg.fluid.fft).
    """
    from turbagg.fluid.fft import BACKEND_NAMES, make_backend

    rng = np.random.default_rng(0)
    out = {}
    for name in BACKEND_NAMES:
        try:
            b = make_backend(name, n, dtype, threads)
        except ImportError:
            continue
        x, xh, y = b.empty_real(), b.empty_spectral(), b.empty_real()
        fwd = b.plan_forward(x, xh)
        spec = b.empty_spectral()
        bwd = b.plan_backward(spec, y)
        x[...] = rng.standard_normal(x.shape)
        fwd()
        ref = xh * b.scale
        tf, tb = [], []
        for _ in range(repeats):
            t = time.perf_counter()
            fwd()
            tf.append(time.perf_counter() - t)
            spec[...] = ref
            t = time.perf_counter()
            bwd()
            tb.append(time.perf_counter() - t)
        out[name] = {"forward_s": float(np.median(tf)), "backward_s": float(np.median(tb)),
                     "threads": b.threads}
    return out


if __name__ == "__main__":  # python -m turbagg.bench.fluid [n] [dtype] [threads] [--backends]
    import json

    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    kw = dict(n=int(args[0]) if args else 128, dtype=args[1] if len(args) > 1 else "float64",
              threads=int(args[2]) if len(args) > 2 else None)
    if "--backends" in sys.argv:
        print(json.dumps(bench_fft_backends(**kw), indent=1))
    else:
        print(json.dumps(bench_fluid(**kw), indent=1))

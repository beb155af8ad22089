"""The CPU backend: NumPy arrays, numba ``njit``/``prange`` kernels, pyFFTW (or scipy, NumPy)
FFTs. Each part is imported when first asked for (:class:`turbagg.backends.Backend`).

numba's thread count is process-wide: :func:`set_threads` sets it once per run, and the FFT
libraries get their threads from the run's ``fluid.threads`` through ``make_fft``.
"""
from __future__ import annotations

import os

__all__ = ["PARTS", "comm", "set_threads", "default_threads", "to_host", "to_device", "synchronize", "device", "xp",
           "fluid", "make_fft", "coupling", "particles"]

#: Every part of a run runs here.
PARTS = ("fluid", "particles", "coupling")

#: One process: no communicator.
comm = None


def set_threads(n: int) -> int:
    """Run numba's parallel loops on ``n`` threads (0: all cores; capped at
    ``NUMBA_NUM_THREADS``); returns the count set."""
    import numba

    n = int(n) or (os.cpu_count() or 1)
    n = max(1, min(n, numba.config.NUMBA_NUM_THREADS))
    numba.set_num_threads(n)
    return n


def default_threads() -> int:
    """All cores (:func:`turbagg.fluid.fft.default_threads`)."""
    from turbagg.fluid.fft import default_threads as all_cores

    return all_cores()


def to_host(a):
    """The array itself (CPU arrays are NumPy arrays)."""
    return a


def to_device(a):
    """The array itself."""
    return a


def synchronize():
    """Nothing to wait for: CPU kernels return when done."""


def device() -> str:
    """The processor: its name and core count."""
    import platform

    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"


def xp():
    import numpy

    return numpy


def fluid():
    from turbagg.fluid import kernels

    return kernels


def make_fft():
    from turbagg.fluid.fft import make_backend

    return make_backend


def coupling():
    from turbagg.backends import CouplingKernels
    from turbagg.coupling import interpolation, mts
    from turbagg.coupling.forces import fluid_forces
    from turbagg.coupling.kernels import fill_zero
    from turbagg.coupling.spreading import spread_add
    from turbagg.coupling.volume_fraction import local_volume_fraction

    return CouplingKernels(
        interpolate=interpolation.interpolate, flow_at_particles=interpolation.flow_at_particles,
        fluid_forces=fluid_forces,
        local_volume_fraction=local_volume_fraction, substep_mask=mts.substep_mask, store_pair=mts.store_pair,
        spread_add=spread_add, fill_zero=fill_zero,
    )


def particles():
    from functools import partial

    from turbagg.backends import ParticleKernels
    from turbagg.particles import contacts, integrator
    from turbagg.particles.handover import advance_split
    from turbagg.particles.held import HeldSet

    return ParticleKernels(
        advance=integrator.advance, mass_terms=integrator.mass_terms, advance_split=advance_split,
        evaluated=contacts.evaluated, hold=partial(HeldSet, integrator.advance, advance_split),
    )

"""The CUDA backend: CuPy arrays, cuFFT through ``cupy.fft``, and numba-cuda kernels lowered
from the same point functions as the CPU kernels (:mod:`turbagg.backends.cuda_fluid`).

Install with ``pip install -e '.[cuda]'``. :func:`load` (called by
:func:`turbagg.backends.get_backend`) imports CuPy and numba-cuda and asks for a device; where
either is missing it raises ImportError, which the seam turns into a BackendError (``turbagg``
exits with status 2). Nothing falls back to the CPU.

What runs here: the fluid, the DEM (:mod:`.cuda_dem`: the collision sub-steps, the free
flight, the hand-over's watch and joins, the neighbour list's checks and rebuilds, and the
look-ahead of the multiple-time-step loop) and the coupling (:mod:`.cuda_coupling`:
interpolation, local volume fraction, fluid forces, the multiple-time-step selection and the
spreading).

The fluid's state lives on the device for the whole run; copies to the host happen only for
diagnostics samples, output fields and checkpoints. The particles' state and contact set stay
on the device between a coupled run's outputs (``hold``, :class:`.cuda_dem.DeviceSet`): they
go up once after an output and come back once before the next (the run settles them,
:meth:`turbagg.coupling.stepper.CoupledStepper.settle`), and the coupling works on the same
device arrays (:mod:`turbagg.coupling.stepper`). A DEM call from outside the stepper holds and
settles them around its sub-steps. Checkpoints stay NumPy, so a checkpoint written on one
backend resumes on the other.

Tests run this entry without a GPU: :class:`CudaEntry` takes its array namespace and FFT
module, so ``CudaEntry(numpy, numpy.fft)`` under numba's CUDA simulator
(``NUMBA_ENABLE_CUDASIM=1``) runs the CUDA kernels on NumPy arrays (tests/unit/test_cuda_*.py).
"""
from __future__ import annotations

from functools import partial

__all__ = ["CudaEntry", "load", "CUDA_EXTRA"]

#: How to install what this backend needs.
CUDA_EXTRA = "pip install -e '.[cuda]' (CuPy and numba-cuda)"


class CudaEntry:
    """The CUDA entry of the backend table on the array library ``xp`` with FFT module ``fft``
    (CuPy and ``cupy.fft`` on a GPU)."""

    PARTS = ("fluid", "particles", "coupling")
    comm = None  # one process, one card

    def __init__(self, xp, fft, synchronize=None, device_name: str = "CUDA simulator"):
        self._xp, self._fft = xp, fft
        self._sync = synchronize
        self._device_name = device_name

    def synchronize(self) -> None:
        """Wait for every kernel and transform queued on the device (before reading a clock)."""
        if self._sync is not None:
            self._sync()

    def device(self) -> str:
        """The card's name."""
        return self._device_name

    def set_threads(self, n: int) -> int:
        """The GPU's kernels take no host threads: 1."""
        return 1

    def default_threads(self) -> int:
        """cuFFT takes no host threads: 1."""
        return 1

    def to_host(self, a):
        """A NumPy copy of the device array ``a`` (NumPy arrays pass through)."""
        import numpy as np

        return a if isinstance(a, np.ndarray) else a.get()

    def to_device(self, a):
        """A device copy of ``a`` (C-contiguous; a copy with NumPy standing in for CuPy too, so
        that the tests see the device's separate memory)."""
        return self._xp.array(a, order="C", copy=True)

    def xp(self):
        return self._xp

    def fluid(self):
        from turbagg.backends import cuda_fluid

        return cuda_fluid

    def make_fft(self):
        from turbagg.fluid.fft import ArrayFFT

        return partial(_make_fft, ArrayFFT, self._xp, self._fft)

    def coupling(self):
        from turbagg.backends.cuda_coupling import coupling_kernels

        return coupling_kernels(self)

    def particles(self):
        from turbagg.backends import ParticleKernels
        from turbagg.backends.cuda_dem import DeviceSet, make_advance, make_free_flight
        from turbagg.particles import contacts, integrator
        from turbagg.particles.handover import make_advance_split

        advance = make_advance(self)
        return ParticleKernels(
            advance=advance, mass_terms=integrator.mass_terms,
            advance_split=make_advance_split(advance, make_free_flight(self)),
            evaluated=contacts.evaluated, hold=partial(DeviceSet, self),
        )


def _make_fft(cls, xp, fft, library: str, n: int, dtype, threads, wisdom):
    """cuFFT for ``fluid.fft = "auto"``; a CPU FFT library named on the GPU is an error."""
    if library != "auto":
        raise ValueError(f"fluid.fft = {library!r} is a CPU FFT library; the cuda backend uses cuFFT "
                         "(leave fluid.fft = \"auto\")")
    return cls(n, dtype, threads, wisdom, xp=xp, fft=fft)


def load() -> CudaEntry:
    """The entry on CuPy and the first CUDA device; ImportError where there is none."""
    try:
        import cupy
        from numba import cuda
    except ImportError as err:
        raise ImportError(f"{err}; install the GPU stack with {CUDA_EXTRA}") from err
    try:
        count = cupy.cuda.runtime.getDeviceCount()
    except Exception as err:  # CUDARuntimeError: no driver, or no device visible
        raise ImportError(f"CuPy finds no CUDA device ({err})") from err
    if count < 1 or not cuda.is_available():
        raise ImportError("no CUDA device is visible to CuPy and numba-cuda")
    name = cupy.cuda.runtime.getDeviceProperties(cupy.cuda.Device().id)["name"]
    return CudaEntry(cupy, cupy.fft, cupy.cuda.runtime.deviceSynchronize,
                     name.decode() if isinstance(name, bytes) else str(name))

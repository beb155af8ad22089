"""FFT backends behind one narrow interface (3-D real <-> half-spectrum complex transforms).

Convention (the whole fluid package): ``u_hat = FFT(u) / N^3`` so that
``u(x_j) = sum_k u_hat(k) exp(i k.x_j)`` and ``u_hat[..., 0, 0, 0]`` is the mean velocity.

Interface (every backend)
-------------------------
``forward(x) -> x_hat`` and ``backward(x_hat) -> x``
    Normalised transforms of one 3-D field, new arrays, inputs untouched.  Exact inverses.
``plan_forward(x, out) -> callable`` / ``plan_backward(x_hat, out) -> callable``
    Hot path: returns a zero-argument callable computing, on the given buffers,
    ``out = sum_j x_j exp(-i k.x_j)`` (forward, *unscaled*: the caller multiplies by
    ``1/N^3``, fused into its next pass) or ``out = sum_k x_hat exp(i k.x)`` (backward, which
    with our normalisation is already the physical field).  ``plan_backward`` may destroy
    ``x_hat`` (FFTW's complex-to-real transforms use their input as scratch) and planning may
    overwrite both buffers: fill them after planning.
``plan_backward_truncated(x_hat, out, k_max)`` / ``plan_forward_truncated(x, out, k_max)``
    The same transforms for band-limited data (the hot path of the solver): the backward
    input must vanish outside ``|k_x|, |k_y|, |k_z| <= k_max``, and the forward output is only
    valid inside that cube (elsewhere it holds partial sums); the backward one never writes
    the input entries with ``kz > k_max``.  pyFFTW prunes the work: the 3-D
    transform is done axis by axis and the 1-D transforms of all-zero (or unwanted) lines are
    skipped, about 30 % fewer operations with the 2/3 rule; other backends run the full
    transform (same values to round-off).
``empty_real(*lead)``, ``empty_spectral(*lead)``
    Buffers with the alignment the backend's plans want.
``export_wisdom()``
    Planner state that reproduces the same plans in another process (``None`` where the
    backend has no planner).
``layout``
    The block of the global grid this process holds (:mod:`turbagg.fluid.layout`): the whole
    grid for the backends here, one slab per rank for the distributed FFTs of the mpi backend
    entry (:mod:`turbagg.backends.mpi_fft`), whose shapes and buffers are the local ones.

Backends (table ``BACKENDS``; ``"auto"`` = ``"pyfftw"``)
--------------------------------------------------------
``"pyfftw"``
    One ``pyfftw.FFTW`` object per buffer pair, planned once with FFTW_MEASURE on
    preallocated SIMD-aligned arrays, run with ``execute()`` (no copies, no checks).
``"scipy"``
    ``scipy.fft.rfftn`` / ``irfftn`` with ``workers=threads``.
``"numpy"``
    ``numpy.fft.rfftn`` / ``irfftn`` (single-threaded; ``out=`` avoids a copy).

``"auto"`` picks pyFFTW, the fastest of the three as measured by
``python -m turbagg.bench.fluid 128 float64 1 --backends`` (docs/performance.md,
"Measurements behind design choices"; docs/performance_fluid.md).

A backend that is asked for (including through ``"auto"``) and cannot be imported raises
ImportError; nothing falls back silently.

On the GPU (``run.backend = "cuda"``) the transforms are :class:`ArrayFFT` on ``cupy.fft``
(cuFFT), built by the cuda backend entry, not by this table.

Bit-for-bit restarts
--------------------
FFTW_MEASURE times candidate algorithms, so two processes may pick different plans, and two
plans differ in round-off.  To continue a run bit-for-bit, save ``export_wisdom()`` with the
checkpoint and pass it back as ``wisdom=`` when constructing the backend (it is imported with
``pyfftw.import_wisdom`` before planning, so the planner re-uses exactly the original plans,
provided the thread count, dtype, size and alignment are the same).  FFTW's wisdom is global to
the process (a property of the FFTW library, not of this module): within one process all plans
of one problem already agree.
"""
from __future__ import annotations

import importlib
import os
from typing import Callable

import numpy as np

from .grid import _resolve_dtype
from .layout import Layout

BACKEND_NAMES = ("pyfftw", "scipy", "numpy")
AUTO_BACKEND = "pyfftw"
_MODULES = {"pyfftw": "pyfftw", "scipy": "scipy.fft", "numpy": "numpy.fft"}


def _import_backend(name: str):
    try:
        return importlib.import_module(_MODULES[name])
    except ImportError as err:
        raise ImportError(
            f"FFT backend {name!r} was requested but the module {_MODULES[name]!r} cannot be "
            f"imported ({err}); install it or choose another backend explicitly "
            f"(one of {BACKEND_NAMES})") from err


def default_threads() -> int:
    """All cores: ``os.cpu_count()`` (1 if unknown)."""
    return os.cpu_count() or 1


class _Backend:
    """Shared part: shapes, dtypes, normalised convenience transforms."""

    name = "?"

    def __init__(self, n: int, dtype="float64", threads: int | None = None):
        self.n = int(n)
        self.real_dtype, self.complex_dtype = _resolve_dtype(dtype)
        self.dtype = self.real_dtype.name
        self.threads = default_threads() if threads is None else int(threads)
        if self.threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        self.real_shape = (self.n,) * 3
        self.spectral_shape = (self.n, self.n, self.n // 2 + 1)
        self.scale = 1.0 / float(self.n) ** 3  # forward normalisation 1/N^3
        self.layout = Layout(self.n)  # one process holds the whole grid (see layout.py)

    def empty_real(self, *lead: int) -> np.ndarray:
        return np.empty(tuple(lead) + self.real_shape, dtype=self.real_dtype)

    def empty_spectral(self, *lead: int) -> np.ndarray:
        return np.empty(tuple(lead) + self.spectral_shape, dtype=self.complex_dtype)

    def _check(self, a: np.ndarray, shape, dtype, what: str):
        if a.shape != shape or a.dtype != dtype:
            raise ValueError(f"{self.name} FFT: {what} must have shape {shape} and dtype "
                             f"{dtype}, got {a.shape} {a.dtype}")

    def forward(self, x: np.ndarray) -> np.ndarray:
        """Normalised forward transform ``FFT(x)/N^3`` of one real field (new array)."""
        xb = self.empty_real()
        out = self.empty_spectral()
        run = self.plan_forward(xb, out)
        xb[...] = x
        run()
        out *= self.complex_dtype.type(self.scale)
        return out

    def backward(self, x_hat: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`forward` for one half-spectrum field (new array; input kept)."""
        xb = self.empty_spectral()
        out = self.empty_real()
        run = self.plan_backward(xb, out)
        xb[...] = x_hat
        run()
        return out

    def plan_backward_truncated(self, x_hat, out, k_max: int) -> Callable[[], None]:
        """Backward transform of data that vanish outside |k_i| <= k_max (default: full)."""
        self._check_k_max(k_max)
        return self.plan_backward(x_hat, out)

    def plan_forward_truncated(self, x, out, k_max: int) -> Callable[[], None]:
        """Forward transform valid inside |k_i| <= k_max only (default: full)."""
        self._check_k_max(k_max)
        return self.plan_forward(x, out)

    def _check_k_max(self, k_max):
        if not 0 <= int(k_max) < self.n // 2:
            raise ValueError(f"k_max must satisfy 0 <= k_max < N/2 = {self.n // 2}, got {k_max}")

    def export_wisdom(self):
        return None

    def __repr__(self):
        return (f"{type(self).__name__}(n={self.n}, dtype={self.dtype!r}, "
                f"threads={self.threads})")


class PyFFTWBackend(_Backend):
    """pyFFTW ``FFTW`` objects, FFTW_MEASURE, one plan per buffer pair, ``threads`` threads."""

    name = "pyfftw"

    def __init__(self, n, dtype="float64", threads=None, wisdom=None,
                 planner_effort: str = "FFTW_MEASURE"):
        super().__init__(n, dtype, threads)
        self._pyfftw = _import_backend("pyfftw")
        if wisdom is not None:
            self._pyfftw.import_wisdom(tuple(wisdom))
        self.planner_effort = planner_effort

    def empty_real(self, *lead):
        return self._pyfftw.empty_aligned(tuple(lead) + self.real_shape, dtype=self.real_dtype)

    def empty_spectral(self, *lead):
        return self._pyfftw.empty_aligned(tuple(lead) + self.spectral_shape,
                                          dtype=self.complex_dtype)

    def plan_forward(self, x, out) -> Callable[[], None]:
        self._check(x, self.real_shape, self.real_dtype, "forward input")
        self._check(out, self.spectral_shape, self.complex_dtype, "forward output")
        plan = self._pyfftw.FFTW(x, out, axes=(0, 1, 2), direction="FFTW_FORWARD",
                                 flags=(self.planner_effort,), threads=self.threads)
        return plan.execute

    def plan_backward(self, x_hat, out) -> Callable[[], None]:
        self._check(x_hat, self.spectral_shape, self.complex_dtype, "backward input")
        self._check(out, self.real_shape, self.real_dtype, "backward output")
        plan = self._pyfftw.FFTW(x_hat, out, axes=(0, 1, 2), direction="FFTW_BACKWARD",
                                 flags=(self.planner_effort, "FFTW_DESTROY_INPUT"),
                                 threads=self.threads)
        return plan.execute

    def _plan_1d(self, a, b, axis, direction):
        flags = (self.planner_effort,)  # without FFTW_DESTROY_INPUT pyFFTW preserves the input
        return self._pyfftw.FFTW(a, b, axes=(axis,), direction=direction, flags=flags,
                                 threads=self.threads).execute

    def plan_backward_truncated(self, x_hat, out, k_max):
        """Pruned c2r: axis 1 on the kept x-rows, axis 0 on the kept kz, then c2r along z.

        Lines that are entirely zero (kx or kz outside the band) are not transformed.  The
        first two stages run in place in ``x_hat`` and touch only ``kz <= k_max``; the last
        (1-D c2r along z, planned input-preserving, which measured no slower than the
        destroying variant) writes ``out``.  So the entries ``kz > k_max`` of ``x_hat`` are
        never written: zero them once and they stay zero (the solver relies on this).
        """
        self._check_k_max(k_max)
        self._check(x_hat, self.spectral_shape, self.complex_dtype, "backward input")
        self._check(out, self.real_shape, self.real_dtype, "backward output")
        n, k, nz = self.n, int(k_max), int(k_max) + 1
        lo, hi, band = x_hat[:k + 1, :, :nz], x_hat[n - k:, :, :nz], x_hat[:, :, :nz]
        stages = [self._plan_1d(lo, lo, 1, "FFTW_BACKWARD"),
                  self._plan_1d(hi, hi, 1, "FFTW_BACKWARD") if k > 0 else None,
                  self._plan_1d(band, band, 0, "FFTW_BACKWARD"),
                  self._plan_1d(x_hat, out, 2, "FFTW_BACKWARD")]
        stages = [p for p in stages if p is not None]

        def run():
            for p in stages:
                p()
        return run

    def plan_forward_truncated(self, x, out, k_max):
        """Pruned r2c: r2c along z, axis 0 on the kept kz, axis 1 on the kept x-rows; ``out``
        is valid inside |k_i| <= k_max only."""
        self._check_k_max(k_max)
        self._check(x, self.real_shape, self.real_dtype, "forward input")
        self._check(out, self.spectral_shape, self.complex_dtype, "forward output")
        n, k, nz = self.n, int(k_max), int(k_max) + 1
        lo, hi, band = out[:k + 1, :, :nz], out[n - k:, :, :nz], out[:, :, :nz]
        stages = [self._plan_1d(x, out, 2, "FFTW_FORWARD"),
                  self._plan_1d(band, band, 0, "FFTW_FORWARD"),
                  self._plan_1d(lo, lo, 1, "FFTW_FORWARD"),
                  self._plan_1d(hi, hi, 1, "FFTW_FORWARD") if k > 0 else None]
        stages = [p for p in stages if p is not None]

        def run():
            for p in stages:
                p()
        return run

    def export_wisdom(self):
        """FFTW wisdom (tuple of bytes: double, single, long double) of this process."""
        return self._pyfftw.export_wisdom()


class ScipyBackend(_Backend):
    """``scipy.fft`` with ``workers=threads``."""

    name = "scipy"

    def __init__(self, n, dtype="float64", threads=None, wisdom=None):
        super().__init__(n, dtype, threads)
        self._fft = _import_backend("scipy")

    def plan_forward(self, x, out):
        self._check(x, self.real_shape, self.real_dtype, "forward input")
        self._check(out, self.spectral_shape, self.complex_dtype, "forward output")
        fft, w = self._fft, self.threads

        def run():
            out[...] = fft.rfftn(x, norm="backward", workers=w)
        return run

    def plan_backward(self, x_hat, out):
        self._check(x_hat, self.spectral_shape, self.complex_dtype, "backward input")
        self._check(out, self.real_shape, self.real_dtype, "backward output")
        fft, w, s = self._fft, self.threads, self.real_shape

        def run():
            out[...] = fft.irfftn(x_hat, s=s, axes=(0, 1, 2), norm="forward", workers=w)
        return run


class NumpyBackend(_Backend):
    """``numpy.fft`` (single-threaded; ``threads`` is recorded but unused)."""

    name = "numpy"

    def __init__(self, n, dtype="float64", threads=None, wisdom=None):
        super().__init__(n, dtype, threads)
        self._fft = _import_backend("numpy")

    def plan_forward(self, x, out):
        self._check(x, self.real_shape, self.real_dtype, "forward input")
        self._check(out, self.spectral_shape, self.complex_dtype, "forward output")
        fft = self._fft

        def run():
            fft.rfftn(x, norm="backward", out=out)
        return run

    def plan_backward(self, x_hat, out):
        self._check(x_hat, self.spectral_shape, self.complex_dtype, "backward input")
        self._check(out, self.real_shape, self.real_dtype, "backward output")
        fft, s = self._fft, self.real_shape

        def run():
            fft.irfftn(x_hat, s=s, axes=(0, 1, 2), norm="forward", out=out)
        return run


class ArrayFFT(_Backend):
    """The FFTs of an array library on its own arrays: ``cupy.fft`` (cuFFT, plans cached by
    CuPy) on the GPU backend, with ``numpy.fft`` standing in for it in tests. Full transforms
    for the truncated plans too (same values to round-off); each plan writes its output
    buffer from the library's result (one device copy).

    xp : the array namespace of the buffers.    fft : its FFT module (``rfftn``, ``irfftn``).
    """

    name = "cufft"

    def __init__(self, n, dtype="float64", threads=None, wisdom=None, *, xp, fft):
        super().__init__(n, dtype, threads)
        if wisdom is not None:
            raise ValueError("FFT wisdom was given but cuFFT has no planner state to import")
        self.xp, self._fft = xp, fft

    def empty_real(self, *lead):
        return self.xp.empty(tuple(lead) + self.real_shape, dtype=self.real_dtype)

    def empty_spectral(self, *lead):
        return self.xp.empty(tuple(lead) + self.spectral_shape, dtype=self.complex_dtype)

    def plan_forward(self, x, out):
        self._check(x, self.real_shape, self.real_dtype, "forward input")
        self._check(out, self.spectral_shape, self.complex_dtype, "forward output")
        fft = self._fft

        def run():
            out[...] = fft.rfftn(x, axes=(0, 1, 2), norm="backward")
        return run

    def plan_backward(self, x_hat, out):
        self._check(x_hat, self.spectral_shape, self.complex_dtype, "backward input")
        self._check(out, self.real_shape, self.real_dtype, "backward output")
        fft, s = self._fft, self.real_shape

        def run():
            out[...] = fft.irfftn(x_hat, s=s, axes=(0, 1, 2), norm="forward")
        return run


BACKENDS = {"pyfftw": PyFFTWBackend, "scipy": ScipyBackend, "numpy": NumpyBackend}


def resolve_backend(name: str) -> str:
    """The backend ``name`` stands for (``"auto"`` -> ``"pyfftw"``); ValueError if unknown."""
    if name == "auto":
        name = AUTO_BACKEND
    if name not in BACKENDS:
        raise ValueError(f"unknown FFT backend {name!r}; choose 'auto' or one of {BACKEND_NAMES}")
    return name


def make_backend(name: str, n: int, dtype="float64", threads: int | None = None,
                 wisdom=None) -> _Backend:
    """Build the FFT backend ``name`` (``"auto"``, ``"pyfftw"``, ``"scipy"``, ``"numpy"``).

    ``wisdom`` (from :meth:`export_wisdom`) is only meaningful for pyFFTW; passing it to a
    backend without a planner raises ValueError rather than being ignored.
    """
    name = resolve_backend(name)
    if wisdom is not None and name != "pyfftw":
        raise ValueError(f"FFT wisdom was given but backend {name!r} has no planner to use it")
    return BACKENDS[name](n, dtype=dtype, threads=threads, wisdom=wisdom)

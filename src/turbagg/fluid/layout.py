"""Where a field's grid points and modes live: the one process of a serial run, or the ranks
of a distributed one (:mod:`turbagg.backends.mpi_fft`).

Every FFT object (:mod:`turbagg.fluid.fft`) carries a ``layout``. The solver keeps only its
local block of each field: the points ``real_slice`` of the global ``(N, N, N)`` grid and the
modes ``spectral_slice`` of the global ``(N, N, N//2+1)`` half-spectrum. A sum or maximum over
the whole grid is the local one reduced over the ranks (:meth:`Layout.sum`, :meth:`Layout.max`).
The serial layout holds everything and reduces nothing, so the serial solver computes exactly
what it computed before layouts existed: :meth:`Layout.local` and :meth:`Layout.gather` return
their argument itself.

The kernels of :mod:`turbagg.fluid.kernels` need each mode's wavenumbers only through the
separable 1-D arrays ``kx[i], ky[j], kz[l]``, so a local block runs the same kernels with the
local slices of those arrays. They also need the retained kz to be a prefix of the local kz
axis (``l < nz_keep``): a layout never splits the kz axis of the spectrum.
"""
from __future__ import annotations

import numpy as np

__all__ = ["Layout"]


class Layout:
    """The serial layout of an ``n``-point grid: one process holds every point and mode.

    real_slice, spectral_slice : the local block, as slices of the global real grid and of the
        global half-spectrum (the whole of both here).
    real_shape, spectral_shape : the local block's shapes.
    ranks, rank : the number of processes sharing the grid, and this one's index.
    """

    ranks = 1
    rank = 0

    def __init__(self, n: int, real_slice=None, spectral_slice=None):
        self.n = int(n)
        self.global_real_shape = (self.n,) * 3
        self.global_spectral_shape = (self.n, self.n, self.n // 2 + 1)
        self.real_slice = real_slice or tuple(slice(0, s) for s in self.global_real_shape)
        self.spectral_slice = spectral_slice or tuple(slice(0, s) for s in self.global_spectral_shape)
        self.real_shape = tuple(s.stop - s.start for s in self.real_slice)
        self.spectral_shape = tuple(s.stop - s.start for s in self.spectral_slice)
        if self.spectral_shape[2] != self.global_spectral_shape[2]:
            raise ValueError("a layout must keep the whole kz axis of the spectrum on each rank")

    @property
    def distributed(self) -> bool:
        return self.ranks > 1

    def owns_origin(self) -> bool:
        """Whether the local spectral block holds the mode k = 0 (the mean flow)."""
        return all(s.start == 0 for s in self.spectral_slice)

    def sum(self, x):
        """The sum over the ranks of a local float or NumPy array (serial: ``x`` itself)."""
        return x

    def max(self, x):
        """The maximum over the ranks of a local float (serial: ``x`` itself)."""
        return x

    def local(self, a, spectral: bool = True):
        """The local block of a global array (serial: ``a`` itself). The last three axes are the
        grid's (``(..., N, N, N)`` or ``(..., N, N, N//2+1)``); an axis of length 1 broadcasts
        and is kept whole."""
        return a

    def gather(self, a, spectral: bool = True, root: bool = False):
        """The global array of every rank's local block ``a``, on every rank, or with ``root``
        on rank 0 only (None on the others; the blocks arrive one at a time, so no rank holds
        more than the whole array and one block). Serial: ``a`` itself."""
        return a

    def scatter(self, a, spectral: bool = True):
        """The local block of the global array ``a`` that rank 0 holds (the other ranks pass
        None; rank 0 sends each its block). Serial: ``a`` itself."""
        return a

    def bcast(self, value):
        """Rank 0's ``value`` on every rank (serial: ``value`` itself)."""
        return value

    def __repr__(self):
        return f"{type(self).__name__}(n={self.n}, ranks={self.ranks})"


def block_index(shape_tail, slices) -> tuple:
    """The index of a local block in an array whose last axes have lengths ``shape_tail``:
    ``slices`` on each grid axis, whole on an axis of length 1 (a broadcast axis)."""
    return (Ellipsis,) + tuple(slice(None) if m == 1 else s for m, s in zip(shape_tail, slices))


def as_block(a, slices):
    """A C-contiguous copy of the local block ``slices`` of the global array ``a``."""
    return np.ascontiguousarray(a[block_index(a.shape[-3:], slices)])

"""Distributed 3-D real FFTs on slabs: mpi4py-fft's ``PFFT`` behind the interface of
:mod:`turbagg.fluid.fft`, and the :class:`SlabLayout` of its blocks.

Decomposition (mpi4py-fft, ``slab=True``, axes (0, 1, 2)): rank r holds the physical slab
``x`` in ``[r N/R, (r+1) N/R)`` (axis 0 split) and the spectral slab ``k_y`` in its share of
axis 1, with the whole ``k_x`` and ``k_z`` axes. A forward transform is the r2c transform of
the local planes along z and y, one global transpose (an ``MPI_Alltoallw`` inside mpi4py-fft)
and the c2c transforms along x; the backward one runs the same in reverse. Per transform each
rank sends ``(R-1)/R`` of its block: the volume model of docs/performance.md, "MPI".

The plans use ``FFTW_ESTIMATE``, a choice that does not time candidate algorithms: the same
problem gets the same plan in every process, so a run restarted on the same number of ranks
continues bit for bit without exported wisdom (on 2 ranks at 128^3, ``FFTW_MEASURE`` plans were
no faster). The local transforms run one axis at a time: mpi4py-fft's ``collapse=True``
(one FFTW plan over the axes a rank holds whole) splits the spectrum along k_z instead, which
the kernels' retained-k_z prefix cannot take. The truncated plans of the interface run full
transforms (allowed by its contract; the same values to round-off).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from turbagg.fluid.fft import _Backend
from turbagg.fluid.layout import Layout, as_block, block_index

__all__ = ["SlabLayout", "DistributedFFT"]


class SlabLayout(Layout):
    """The slabs of ``comm``'s ranks (see the module docstring); sums and maxima are
    ``MPI_Allreduce`` over ``comm``, in rank order (the same order on every call, so the
    same inputs give the same bits)."""

    def __init__(self, comm, n: int, real_slice, spectral_slice):
        super().__init__(n, tuple(real_slice), tuple(spectral_slice))
        self.comm = comm
        self.ranks, self.rank = comm.Get_size(), comm.Get_rank()
        #: every rank's (real_slice, spectral_slice)
        self.blocks = comm.allgather((self.real_slice, self.spectral_slice))

    def sum(self, x):
        from mpi4py import MPI

        if isinstance(x, np.ndarray):
            out = np.empty_like(x)
            self.comm.Allreduce(np.ascontiguousarray(x), out, op=MPI.SUM)
            return out
        return type(x)(self.comm.allreduce(x, op=MPI.SUM))

    def max(self, x):
        from mpi4py import MPI

        return type(x)(self.comm.allreduce(x, op=MPI.MAX))

    def local(self, a, spectral: bool = True):
        return as_block(a, self.spectral_slice if spectral else self.real_slice)

    def _slices(self, rank: int, spectral: bool):
        return self.blocks[rank][1 if spectral else 0]

    def gather(self, a, spectral: bool = True, root: bool = False):
        shape = self.global_spectral_shape if spectral else self.global_real_shape
        if not root:
            blocks = self.comm.allgather((self._slices(self.rank, spectral), a))
            out = np.empty(a.shape[:-3] + shape, dtype=a.dtype)
            for slices, block in blocks:
                out[block_index(shape, slices)] = block
            return out
        a = np.ascontiguousarray(a)
        if self.rank != 0:
            self.comm.Send(a, dest=0)
            return None
        out = np.empty(a.shape[:-3] + shape, dtype=a.dtype)
        out[block_index(shape, self._slices(0, spectral))] = a
        for r in range(1, self.ranks):
            slices = self._slices(r, spectral)
            block = np.empty(a.shape[:-3] + tuple(s.stop - s.start for s in slices), dtype=a.dtype)
            self.comm.Recv(block, source=r)
            out[block_index(shape, slices)] = block
        return out

    def scatter(self, a, spectral: bool = True):
        lead, dtype = self.comm.bcast((a.shape[:-3], a.dtype.str) if self.rank == 0 else None, root=0)
        if self.rank == 0:
            for r in range(1, self.ranks):
                self.comm.Send(as_block(a, self._slices(r, spectral)), dest=r)
            return self.local(a, spectral)
        local = np.empty(lead + (self.spectral_shape if spectral else self.real_shape), dtype=np.dtype(dtype))
        self.comm.Recv(local, source=0)
        return local

    def bcast(self, value):
        return self.comm.bcast(value, root=0)


class DistributedFFT(_Backend):
    """mpi4py-fft's slab ``PFFT`` on ``comm`` with the interface of :mod:`turbagg.fluid.fft`:
    buffers, shapes and plans are the local blocks (``layout``), the transforms global.

    threads : FFTW threads per rank (mpi4py-fft's ``threads``)."""

    name = "mpi4py-fft"

    def __init__(self, comm, n, dtype="float64", threads=None, wisdom=None):
        super().__init__(n, dtype, threads)
        if wisdom is not None:
            raise ValueError("FFT wisdom was given but the distributed FFTs plan with FFTW_ESTIMATE "
                             "and import none")
        from mpi4py_fft import PFFT

        self._pfft = PFFT(comm, (self.n,) * 3, axes=(0, 1, 2), dtype=self.real_dtype, slab=True,
                          backend="fftw", threads=self.threads, planner_effort="FFTW_ESTIMATE")
        self.layout = SlabLayout(comm, self.n, self._pfft.local_slice(False), self._pfft.local_slice(True))
        self.real_shape, self.spectral_shape = self.layout.real_shape, self.layout.spectral_shape

    def plan_forward(self, x, out) -> Callable[[], None]:
        self._check(x, self.real_shape, self.real_dtype, "forward input")
        self._check(out, self.spectral_shape, self.complex_dtype, "forward output")
        forward = self._pfft.forward

        def run():
            forward(x, out, normalize=False)
        return run

    def plan_backward(self, x_hat, out) -> Callable[[], None]:
        self._check(x_hat, self.spectral_shape, self.complex_dtype, "backward input")
        self._check(out, self.real_shape, self.real_dtype, "backward output")
        backward = self._pfft.backward

        def run():
            backward(x_hat, out, normalize=False)
        return run

    def sent_bytes(self) -> tuple[int, int]:
        """The bytes this rank sends to the other ranks in one forward and in one backward
        transform: the sizes of the MPI subarray datatypes of the ``MPI_Alltoallw`` calls that
        mpi4py-fft posts (its ``Transfer`` objects), i.e. what goes on the wire."""
        forward = backward = 0
        for t in self._pfft.transfer:
            me = t.comm.Get_rank()
            others = [d for d in range(t.comm.Get_size()) if d != me]
            forward += sum(t._subtypesA[d].Get_size() for d in others)
            backward += sum(t._subtypesB[d].Get_size() for d in others)
        return forward, backward

    def modelled_bytes(self) -> int:
        """The model of :meth:`sent_bytes` (each direction): one global transpose of the
        half-spectrum, of which each rank keeps 1/R and sends the rest,
        ``(R - 1)/R * N^2 (N/2 + 1) / R`` complex values."""
        r, n = self.layout.ranks, self.n
        return (r - 1) * n * n * (n // 2 + 1) * self.complex_dtype.itemsize // (r * r)


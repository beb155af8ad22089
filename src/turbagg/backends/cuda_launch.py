"""How the CUDA backend launches its kernels: the launch shapes, and the lowering of an
``njit`` point function for a kernel (one fact each, shared by :mod:`.cuda_fluid`,
:mod:`.cuda_particles`, :mod:`.cuda_neighbors` and :mod:`.cuda_coupling`).

One thread per item (particle, pair or grid point): :data:`THREADS` per block of a 1-D launch,
:data:`BLOCK` for a launch over a 3-D grid (the fastest index along x, to coalesce).
"""
from __future__ import annotations

from numba import config

__all__ = ["THREADS", "BLOCK", "blocks", "blocks3", "device_function"]

#: Threads per block of a launch over items.
THREADS = 128
#: Threads per block of a launch over the points of a 3-D grid (fastest index first).
BLOCK = (32, 4, 1)


def blocks(m: int) -> int:
    """Blocks of :data:`THREADS` covering ``m`` items (at least one)."""
    return max(1, -(-int(m) // THREADS))


def blocks3(n2: int, n1: int, n0: int) -> tuple[int, int, int]:
    """Blocks of :data:`BLOCK` covering an ``n0 x n1 x n2`` grid (fastest index ``n2``)."""
    return (-(-n2 // BLOCK[0]), -(-n1 // BLOCK[1]), -(-n0 // BLOCK[2]))


def device_function(fn):
    """A point function that takes arrays, for a kernel: the ``njit`` function itself on a
    device (numba-cuda compiles it for the device), its Python function in numba's CUDA
    simulator, which hands a kernel its own array wrappers that compiled CPU code cannot take.
    (Arrays inside a tuple or record argument reach the kernel as NumPy arrays in the
    simulator, so a point function given only those may stay compiled.)"""
    return fn.py_func if config.ENABLE_CUDASIM else fn

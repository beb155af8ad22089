"""Tensor-product grid stencils shared by interpolation and force spreading.

Grid convention (as :mod:`turbagg.fluid.grid`): periodic box of side ``L = 2*pi``, ``N`` nodes
per side at ``x_i = i * dx``, ``dx = L/N``; fields are indexed ``[c, i, j, l]`` (axis 0 = x).

A stencil of width ``P`` around a point ``X`` uses, per direction, the ``P`` consecutive nodes
``base, base+1, .., base+P-1`` (mod N) with 1-D weights ``w_0 .. w_{P-1}``; the 3-D weight of
node ``(a, b, g)`` is the product ``w_x[a] w_y[b] w_z[g]``.  In grid units ``s = X/dx``::

    i_c  = floor(s + shift)           shift = 0   : i_c is the node just below X (cell-based)
                                      shift = 1/2 : i_c is the nearest node (node-centred)
    t    = s - i_c                    t in [0, 1) or [-1/2, 1/2)
    base = (i_c - (P-1)//2) mod N

and node ``base + a`` sits at the signed distance ``xi_a - t`` from ``X`` (grid units), with
``xi_a = a - (P-1)//2``.  The 1-D weights of each stencil are small numba point functions
below; their NumPy twins are in :mod:`turbagg.coupling.reference`.

Positions need not be wrapped: ``floor`` and ``mod N`` make the stencil periodic for any real
``X`` (``X = L`` is node 0).  Node exactness holds to round-off only: ``X/dx`` of a node
coordinate ``i*dx`` may come out as ``i - 1 ulp``; the weights then differ from a unit vector by
~1e-16.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numba import njit, prange

from turbagg.fluid.grid import BOX_LENGTH



@dataclass(frozen=True)
class Stencil:
    """One named tensor-product stencil (an entry of a numerics table, design rule 5).

    name : table key = config keyword.       width : P, nodes per direction.
    shift : 0 (cell-based, i_c = node below) or 0.5 (i_c = nearest node).
    order : formal order of accuracy as an interpolant (error O(dx^order)); ``None`` for a
        spreading kernel, which is not an interpolant.
    moments : highest discrete moment conserved exactly, ``sum_a (xi_a - t)^q w_a = delta_q0``
        for q = 0 .. moments (0: force only; 1: force and first moment, hence torque).
    summary : one line for docs and listings.
    kernel : numba ``(x, n, base, w) -> None`` filling base (M, 3) and w (M, 3, P).
    weights : the 1-D weight point function ``(t, w, p, d)`` the kernel calls (``w_*`` below),
        from which another backend builds its own locate kernel.
    """

    name: str
    width: int
    shift: float
    order: int | None
    moments: int
    summary: str
    kernel: Callable = None
    weights: Callable = None

    @property
    def half(self) -> int:
        return (self.width - 1) // 2

    def offsets(self) -> np.ndarray:
        """xi_a = a - (P-1)//2, node offsets from i_c (grid units), shape (P,)."""
        return np.arange(self.width, dtype=np.float64) - self.half


def check_positions(x, xp=np):
    """Positions as C-contiguous float64 (M, 3) arrays of the library ``xp``, finite
    (ValueError otherwise)."""
    x = xp.ascontiguousarray(xp.asarray(x), dtype=xp.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"positions must have shape (M, 3), got {x.shape}")
    if not bool(xp.isfinite(x).all()):
        raise ValueError("positions must be finite")
    return x


def locate(x: np.ndarray, n: int, stencil: Stencil) -> tuple[np.ndarray, np.ndarray]:
    """Stencil base nodes and 1-D weights for points ``x`` (M, 3) on the N^3 grid of side 2*pi.

    Returns ``base`` (M, 3) int64 in [0, N) and ``w`` (M, 3, P) float64 (numba kernel).
    """
    x = check_positions(x)
    base = np.empty((x.shape[0], 3), dtype=np.int64)
    w = np.empty((x.shape[0], 3, stencil.width), dtype=np.float64)
    stencil.kernel(x, n, base, w)
    return base, w


# --- shared per-axis location -------------------------------------------------------------------
@njit(cache=True, inline="always")
def locate_axis(xv, inv_dx, n, shift, half):
    """Base node (in [0, n)) and offset t of coordinate ``xv`` along one axis: i_c =
    floor(xv/dx + shift), t = xv/dx - i_c, base = (i_c - half) mod n."""
    s = xv * inv_dx
    i_c = math.floor(s + shift)
    t = s - i_c
    b = (np.int64(i_c) - half) % n
    return b, t


# --- 1-D point weights (numba) -------------------------------------------------------------------
@njit(cache=True, inline="always")
def w_linear(t, w, p, d):
    """Linear (hat) weights on nodes {0, 1}, t in [0, 1): (1 - t, t)."""
    w[p, d, 0] = 1.0 - t
    w[p, d, 1] = t


@njit(cache=True, inline="always")
def w_lagrange4(t, w, p, d):
    """Cubic Lagrange basis L_a(t) = prod_{b!=a} (t - xi_b)/(xi_a - xi_b), xi = -1, 0, 1, 2."""
    tm1 = t - 1.0
    tm2 = t - 2.0
    tp1 = t + 1.0
    w[p, d, 0] = -(t * tm1 * tm2) / 6.0
    w[p, d, 1] = (tp1 * tm1 * tm2) / 2.0
    w[p, d, 2] = -(tp1 * t * tm2) / 2.0
    w[p, d, 3] = (tp1 * t * tm1) / 6.0


@njit(cache=True, inline="always")
def roma_phi(r):
    """Roma, Peskin & Berger (1999, J. Comput. Phys. 153:509) 3-point kernel, r in grid units:
    (1 + sqrt(1 - 3 r^2))/3 for |r| <= 1/2, (5 - 3|r| - sqrt(1 - 3 (1 - |r|)^2))/6 for
    1/2 <= |r| <= 3/2, 0 beyond (arguments of sqrt clamped at 0 against round-off)."""
    a = abs(r)
    if a <= 0.5:
        return (1.0 + math.sqrt(max(1.0 - 3.0 * a * a, 0.0))) / 3.0
    if a <= 1.5:
        q = 1.0 - a
        return (5.0 - 3.0 * a - math.sqrt(max(1.0 - 3.0 * q * q, 0.0))) / 6.0
    return 0.0


@njit(cache=True, inline="always")
def w_roma3(t, w, p, d):
    """phi(xi_a - t) on xi = -1, 0, 1 around the nearest node, t in [-1/2, 1/2)."""
    w[p, d, 0] = roma_phi(-1.0 - t)
    w[p, d, 1] = roma_phi(-t)
    w[p, d, 2] = roma_phi(1.0 - t)


@njit(cache=True, inline="always")
def w_uniform3(t, w, p, d):
    """1/3 on xi = -1, 0, 1 around the nearest node (1/27 per node in 3-D)."""
    w[p, d, 0] = 1.0 / 3.0
    w[p, d, 1] = 1.0 / 3.0
    w[p, d, 2] = 1.0 / 3.0


# --- locate kernels, one per stencil (numba freezes the weight function at compile time) ---------
@njit(cache=True, parallel=True)
def locate_linear(x, n, base, w):
    inv_dx = n / BOX_LENGTH
    for p in prange(x.shape[0]):
        for d in range(3):
            b, t = locate_axis(x[p, d], inv_dx, n, 0.0, 0)
            base[p, d] = b
            w_linear(t, w, p, d)


@njit(cache=True, parallel=True)
def locate_lagrange4(x, n, base, w):
    inv_dx = n / BOX_LENGTH
    for p in prange(x.shape[0]):
        for d in range(3):
            b, t = locate_axis(x[p, d], inv_dx, n, 0.0, 1)
            base[p, d] = b
            w_lagrange4(t, w, p, d)


@njit(cache=True, parallel=True)
def locate_roma3(x, n, base, w):
    inv_dx = n / BOX_LENGTH
    for p in prange(x.shape[0]):
        for d in range(3):
            b, t = locate_axis(x[p, d], inv_dx, n, 0.5, 1)
            base[p, d] = b
            w_roma3(t, w, p, d)


@njit(cache=True, parallel=True)
def locate_uniform3(x, n, base, w):
    inv_dx = n / BOX_LENGTH
    for p in prange(x.shape[0]):
        for d in range(3):
            b, t = locate_axis(x[p, d], inv_dx, n, 0.5, 1)
            base[p, d] = b
            w_uniform3(t, w, p, d)

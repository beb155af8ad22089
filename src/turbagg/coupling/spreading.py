"""Spreading of particle point forces to a grid body-force density (paper eq. 19).

``f(x_node) = sum_n F_n delta_h(x_node - X_n)`` with a regularised delta function
``delta_h(r) = phi(r_x/dx) phi(r_y/dx) phi(r_z/dx) / dx^3``; ``f`` is a force per unit volume,
shape (3, N, N, N), on the fluid grid ``x_i = i * 2*pi/N``.  For the two-way reaction pass
``-F_F`` (see :mod:`turbagg.coupling.momentum`).  Every kernel has a discrete partition of unity,
so ``sum_nodes f dx^3 = sum_n F_n`` exactly (to round-off) for any positions.

Kernels (table ``SPREADING_KERNELS``; key = config keyword ``coupling.kernel``)
-----------------------------------------------------------------------------
``roma`` (default)
    Roma, Peskin & Berger (1999) 3-point kernel on the nearest node and its two neighbours per
    direction (27 nodes)::

        phi(r) = (1 + sqrt(1 - 3 r^2)) / 3                    |r| <= 1/2
                 (5 - 3|r| - sqrt(1 - 3 (1 - |r|)^2)) / 6     1/2 <= |r| <= 3/2

    Conserves the force (zeroth moment) and the first moment
    ``sum_nodes (x_node - X) delta_h dx^3 = 0`` exactly, hence the torque of the point force
    about any origin (physics.md section 3).
``uniform``
    The paper's literal kernel: the force is shared equally, 1/27 each, by the 27 nodes of the
    stencil made of the node nearest to the particle (whose dual cell contains it) and its 26
    neighbours, i.e. ``phi = 1/3`` per direction, divided by ``dx^3``.  **physics.md [fix]**: this
    conserves the force but *not* the first moment: ``sum (x_node - X) w = x_nearest - X``, up to
    dx/2 per direction, so the paper's claim that it is also torque-conserving does not hold.
    Kept as an option to reproduce the paper literally.

Parallelism and cost: the scatter is race-free by construction - particles are counting-sorted
by (x-slab, y-column) of their stencil (slabs of 2 planes, an even number of them); even slabs
are spread concurrently, then odd ones, so no two threads ever write the same node; the visiting
order is fixed, so the result does not depend on the thread count.  ``parallel=False`` runs
the plain serial loop in particle order (same terms, the NumPy twin's addition order).  The sort
also gains cache locality; the measured costs are in docs/performance.md.
"""
from __future__ import annotations

import numpy as np

from . import kernels
from turbagg.fluid.grid import BOX_LENGTH

from .stencil import Stencil, check_positions, locate, locate_roma3, locate_uniform3, w_roma3, w_uniform3

SPREADING_KERNELS: dict[str, Stencil] = {
    "roma": Stencil("roma", 3, 0.5, order=None, moments=1,
                    summary="Roma-Peskin 3-point, 27 nodes; conserves force and first moment",
                    kernel=locate_roma3, weights=w_roma3),
    "uniform": Stencil("uniform", 3, 0.5, order=None, moments=0,
                       summary="paper's uniform 27-node weights; conserves force only",
                       kernel=locate_uniform3, weights=w_uniform3),
}


def get_kernel(name: str) -> Stencil:
    """The spreading kernel ``name`` (ValueError listing the choices otherwise)."""
    try:
        return SPREADING_KERNELS[name]
    except KeyError:
        raise ValueError(f"unknown spreading kernel {name!r}; choose one of "
                         f"{sorted(SPREADING_KERNELS)}") from None


def _slabs(n: int, width: int) -> tuple[int, int]:
    """(n_slabs, slab_width): slabs >= P-1 planes wide, an even number >= 2 of them."""
    slab_width = max(width - 1, 1)
    n_slabs = n // slab_width
    n_slabs -= n_slabs % 2
    if n_slabs < 2:
        raise ValueError(f"grid of {n} points too small for a {width}-point spreading kernel")
    return n_slabs, slab_width


def spread_add(grid: np.ndarray, x: np.ndarray, force: np.ndarray, kernel: str = "roma",
               scale: float = 1.0, parallel: bool = True) -> np.ndarray:
    """Accumulate ``scale * F_n delta_h(x_node - X_n)`` into ``grid`` (3, N, N, N) float64.

    x (M, 3) positions;  force (M, 3);  scale multiplies every force (e.g. -dt_p/dt_f for the
    time-averaged reaction).  Returns ``grid``.  Units: [force]/[length]^3 times scale.
    """
    st = get_kernel(kernel)
    if (grid.ndim != 4 or grid.shape[0] != 3 or grid.dtype != np.float64
            or not grid.flags.c_contiguous
            or not (grid.shape[1] == grid.shape[2] == grid.shape[3])):
        raise ValueError(f"grid must be C-contiguous float64 (3, N, N, N), got "
                         f"{grid.dtype} {grid.shape}")
    n = grid.shape[1]
    force = np.ascontiguousarray(force, dtype=np.float64)
    x = check_positions(x)
    if force.shape != x.shape:
        raise ValueError(f"force {force.shape} and positions {x.shape} must both be (M, 3)")
    base, w = locate(x, n, st)
    dx = BOX_LENGTH / n
    s = float(scale) / dx**3
    if parallel:
        n_slabs, slab_width = _slabs(n, st.width)
        order, slab_start = kernels.column_order(base, n, n_slabs, slab_width)
        kernels.scatter_slabs(grid, base, w, force, s, order, slab_start)
    else:
        kernels.scatter_serial(grid, base, w, force, s)
    return grid


def spread_forces(x: np.ndarray, force: np.ndarray, n: int, kernel: str = "roma",
                  out: np.ndarray | None = None, parallel: bool = True) -> np.ndarray:
    """Body-force density (3, N, N, N) of the point forces ``force`` (M, 3) at ``x`` (M, 3).

    ``out`` (3, N, N, N) float64 is zeroed and filled if given.  Equation 19 of Dizaji &
    Marshall with the sign left to the caller.
    """
    if out is None:
        out = np.empty((3, n, n, n), dtype=np.float64)
    elif out.shape != (3, n, n, n):
        raise ValueError(f"out must have shape {(3, n, n, n)}, got {out.shape}")
    kernels.fill_zero(out)
    return spread_add(out, x, force, kernel, 1.0, parallel)

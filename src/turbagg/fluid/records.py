"""Records the fluid kernels take instead of long argument lists: named tuples of the arrays and
scalars of one grid and step (numba compiles them as plain tuples).

All are built once by :class:`turbagg.fluid.solver.FluidSolver`, cast to the working dtype.
"""
from __future__ import annotations

from collections import namedtuple

__all__ = ["Modes", "StepFactors"]

#: The retained wavenumbers: 1-D integer-valued kx, ky, kz (real dtype), the separable dealias
#: mask keep_x, keep_y (bool) and nz_keep (the kept prefix of kz; :mod:`turbagg.fluid.grid`).
Modes = namedtuple("Modes", ["kx", "ky", "kz", "keep_x", "keep_y", "nz_keep"])
#: The factors of the step of eq. 15: the viscous factor per axis ex, ey, ez
#: (exp(-nu k_x^2 dt) ...), the transform normalisation scale = 1/N^3, dt and the AB2
#: weights dt_ab1 = 3/2 dt, dt_ab2 = 1/2 dt (real dtype).
StepFactors = namedtuple("StepFactors", ["ex", "ey", "ez", "scale", "dt", "dt_ab1", "dt_ab2"])

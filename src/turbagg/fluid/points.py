"""Point functions of the spectral step: the physics of one Fourier mode or one grid point.

Dizaji & Marshall §2.2, eqs. 15-18 (physics.md §1). Each function works on scalars and
returns a tuple; the loops over the grid are the backend's (:mod:`turbagg.fluid.kernels`
compiles them into numba ``prange`` loops on the CPU, :mod:`turbagg.backends.cuda_fluid`
compiles their ``py_func`` as CUDA device functions, one thread per mode or point). They are
``inline="always"`` so the CPU loops are the same machine code as hand-written bodies, and
carry no ``fastmath``: the operation order is the one written, so both lowerings do the same
arithmetic.

Conventions: ``u_hat = FFT(u)/N^3``; wavenumbers ``kx, ky, kz`` of the mode (integer-valued,
in the real dtype); ``k2 = kx^2 + ky^2 + kz^2``; ``iu`` the imaginary unit in the complex dtype.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(inline="always", cache=True)
def curl_mode(kx, ky, kz, iu, ux, uy, uz):
    """omega_hat = i k x u_hat of one mode (the vorticity spectrum)."""
    return (iu * (ky * uz - kz * uy), iu * (kz * ux - kx * uz), iu * (kx * uy - ky * ux))


@njit(inline="always", cache=True)
def lamb_point(ux, uy, uz, wx, wy, wz):
    """The Lamb vector u x omega at one grid point (the nonlinear term of eq. 16)."""
    return (uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx)


@njit(inline="always", cache=True)
def project_mode(kx, ky, kz, k2, px, py, pz):
    """P p = p - k (k.p)/k^2 of one mode (eq. 17; physics.md [fix]: P = I - k k/k^2, and
    P = I at k = 0)."""
    if k2 == 0:
        return px, py, pz
    s = (kx * px + ky * py + kz * pz) / k2
    return px - kx * s, py - ky * s, pz - kz * s


@njit(inline="always", cache=True)
def rhs_mode(kx, ky, kz, k2, fx, fy, fz, ux, uy, uz, c_force, kf2):
    """P F of one mode, F = FFT(u x omega)/N^3 + f_F (eq. 16):

        F = 0 at k = 0 (<u x omega> = 0 in a periodic box);
        F += c_force u_hat for 0 < k^2 < kf2 (linear forcing, eq. 18 with physics.md's fix);
        then the projection P (:func:`project_mode`).

    ``fx, fy, fz`` arrive scaled by 1/N^3.
    """
    if k2 == 0:
        return 0 * fx, 0 * fy, 0 * fz
    if k2 < kf2:
        fx = fx + c_force * ux
        fy = fy + c_force * uy
        fz = fz + c_force * uz
    return project_mode(kx, ky, kz, k2, fx, fy, fz)


@njit(inline="always", cache=True)
def advance_mode(e, u, f, f_prev, first, dt, dt_ab1, dt_ab2):
    """One component of eq. 15 at one mode, with the integrating factor e = exp(-nu k^2 dt):

        first step:  e u + (dt e) F                                   (Euler + IF)
        otherwise:   e u + (dt_ab1 e) F - (dt_ab2 e e) F_prev         (AB2 + IF)

    dt_ab1 = 3/2 dt, dt_ab2 = 1/2 dt.
    """
    if first:
        return e * u + (dt * e) * f
    return e * u + (dt_ab1 * e) * f - (dt_ab2 * e * e) * f_prev


@njit(inline="always", cache=True)
def particle_force_mode(e, dt, u, p):
    """The particle force's share of eq. 15 at one mode: u + (dt e) P f_P_hat, with its own
    Euler weight (not AB2-extrapolated), so that at k = 0 (e = 1, P = I) the fluid momentum
    changes by exactly dt f_P_hat(0) (physics.md §3). ``p`` is one component of P f_P_hat."""
    return u + (dt * e) * p


@njit(inline="always", cache=True)
def mode_energy2(vx, vy, vz):
    """|u_hat|^2 = sum_c (Re^2 + Im^2) of one mode, in float64 (twice the mode's energy)."""
    s = 0.0
    re = np.float64(vx.real)
    im = np.float64(vx.imag)
    s += re * re + im * im
    re = np.float64(vy.real)
    im = np.float64(vy.imag)
    s += re * re + im * im
    re = np.float64(vz.real)
    im = np.float64(vz.imag)
    s += re * re + im * im
    return s


@njit(inline="always", cache=True)
def abs_sum_point(ux, uy, uz):
    """|u_x| + |u_y| + |u_z| at one grid point, in float64 (the CFL bound)."""
    return abs(np.float64(ux)) + abs(np.float64(uy)) + abs(np.float64(uz))

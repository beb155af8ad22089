"""Fluid force and torque on a particle: Dizaji & Marshall eqs. 6-8 and physics.md section 2.1.

All quantities are evaluated at the particle centre (point-particle model) from the fluid
velocity ``u`` and vorticity ``vorticity`` interpolated there (:mod:`.interpolation`), the
particle velocity ``v`` and rotation rate ``omega`` (Omega), the diameter ``d`` and the local
volume fraction ``phi`` (:mod:`.volume_fraction`).  Slip ``s = u - v``; relative rotation
``Omega_rel = Omega - vorticity/2``.  Units: any consistent set (the paper's: L = 2*pi,
rho_f = 1, mu = nu = 0.001); ``nu = mu / rho_f``.

Models (each switchable, :class:`FluidForceParams`)
--------------------------------------------------------
``drag`` (eqs. 6-7)     F_d = 3 pi mu d f s,   f = (1 - phi)^(1 - zeta),
                        zeta = 3.7 - 0.65 exp(-(1.5 - log10 Re_p)^2 / 2),   Re_p = |s| d / nu.
    Di Felice (1994, Int. J. Multiphase Flow 20:153).  **physics.md [fix]**: log10, as in Di
    Felice; the paper prints ln.  ``crowding=False`` uses f = 1 (Stokes drag).  At Re_p = 0
    (no slip) log10 is -inf; the code uses the limit zeta -> 3.7 (the Gaussian term vanishes),
    so f = (1 - phi)^(-2.7) is finite and the drag is 0 anyway.  zeta -> 3.7 as well for
    Re_p -> infinity; its minimum 3.05 is at Re_p = 10^1.5.  An isolated particle (phi = 0)
    has f = 1 exactly.  f diverges as phi -> 1: phi >= 1 is rejected.
``torque`` (eq. 8)      M_F = -pi mu d^3 Omega_rel   (rotational Stokes drag, Crowe et al.).
``saffman``             F_S = 1.615 d^2 (mu rho_f)^(1/2) |vorticity|^(-1/2) (s x vorticity),
    zero where the vorticity vanishes (the limit of the expression, whose size is
    ~ |s| |vorticity|^(1/2)).  Saffman (1965); no finite-Re (Mei) correction.
``magnus``              F_M = (pi/8) rho_f d^3 (s x Omega_rel)   (Rubinow & Keller 1961).

The fluid force on the particle is ``F_F = F_d + F_S + F_M``, the fluid torque ``M_F``; their
reaction on the fluid is :mod:`.momentum`.  The particle response time is
``tau_p = rho_p d^2 / (18 mu)`` (:func:`particle_response_time`).

The numba kernel :func:`fluid_forces_kernel` composes the point functions below, parallel over
particles (each iteration writes its own rows); its NumPy twin is
:func:`turbagg.coupling.reference.fluid_forces`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

SAFFMAN_COEFF = 1.615
ZETA_MAX = 3.7  # zeta at Re_p -> 0 and Re_p -> infinity


@dataclass(frozen=True)
class FluidForceParams:
    """Fluid properties and the on/off switch of each force model (plain data).

    mu : dynamic viscosity;  rho_f : fluid density (nu = mu/rho_f).
    drag, crowding, torque, saffman, magnus : model switches (module docstring).
    Config: ``coupling.lift`` sets saffman and magnus, ``coupling.drag_crowding`` crowding.
    """

    mu: float
    rho_f: float = 1.0
    drag: bool = True
    crowding: bool = True
    torque: bool = True
    saffman: bool = True
    magnus: bool = True

    def model(self) -> tuple:
        """(mu, rho_f, drag, crowding, torque, saffman, magnus) as the kernels take it."""
        return (float(self.mu), float(self.rho_f), bool(self.drag), bool(self.crowding), bool(self.torque),
                bool(self.saffman), bool(self.magnus))

    def __post_init__(self):
        if not (self.mu > 0.0 and math.isfinite(self.mu)):
            raise ValueError(f"mu must be finite and > 0, got {self.mu}")
        if not (self.rho_f > 0.0 and math.isfinite(self.rho_f)):
            raise ValueError(f"rho_f must be finite and > 0, got {self.rho_f}")


def particle_response_time(rho_p, diameter, mu):
    """Stokes response time tau_p = rho_p d^2 / (18 mu) (physics.md section 0)."""
    return rho_p * np.asarray(diameter) ** 2 / (18.0 * mu)


# --- point functions (numba; callable from Python with scalars) ---------------------------------
@njit(cache=True)
def di_felice_zeta(re_p):
    """Di Felice exponent zeta(Re_p) = 3.7 - 0.65 exp(-(1.5 - log10 Re_p)^2/2); 3.7 at Re_p <= 0."""
    if re_p <= 0.0:
        return ZETA_MAX
    q = 1.5 - math.log10(re_p)
    return ZETA_MAX - 0.65 * math.exp(-0.5 * q * q)


@njit(cache=True)
def crowding_factor(phi, re_p):
    """Drag correction f = (1 - phi)^(1 - zeta(Re_p)) (eq. 7); exactly 1 at phi = 0."""
    return (1.0 - phi) ** (1.0 - di_felice_zeta(re_p))


@njit(cache=True, inline="always")
def _cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(cache=True, inline="always")
def fluid_load(slip, vorticity, omega, d, phi, model):
    """F_F and M_F on one particle (module docstring), as (f_x, f_y, f_z, m_x, m_y, m_z):
    ``slip`` s = u - v, ``vorticity`` and the particle's rotation rate ``omega`` (3-tuples at its
    centre), diameter ``d``, local volume fraction ``phi`` and the ``model`` tuple of
    :meth:`FluidForceParams.model` (mu, rho_f and the switches drag, crowding, torque, saffman,
    magnus). The point function every lowering of :func:`fluid_forces_kernel` calls."""
    mu, rho_f, drag, crowding, torque, saffman, magnus = model
    sx, sy, sz = slip
    wx, wy, wz = vorticity
    rx = omega[0] - 0.5 * wx
    ry = omega[1] - 0.5 * wy
    rz = omega[2] - 0.5 * wz
    fx = 0.0
    fy = 0.0
    fz = 0.0
    if drag:
        f = 1.0
        if crowding:
            re_p = math.sqrt(sx * sx + sy * sy + sz * sz) * d / (mu / rho_f)
            f = crowding_factor(phi, re_p)
        cd = 3.0 * math.pi * mu * d * f
        fx += cd * sx
        fy += cd * sy
        fz += cd * sz
    if saffman:
        wmag = math.sqrt(wx * wx + wy * wy + wz * wz)
        if wmag > 0.0:
            cs = SAFFMAN_COEFF * math.sqrt(mu * rho_f) * d * d / math.sqrt(wmag)
            qx, qy, qz = _cross(sx, sy, sz, wx, wy, wz)
            fx += cs * qx
            fy += cs * qy
            fz += cs * qz
    if magnus:
        cm = math.pi / 8.0 * rho_f * d * d * d
        qx, qy, qz = _cross(sx, sy, sz, rx, ry, rz)
        fx += cm * qx
        fy += cm * qy
        fz += cm * qz
    if torque:
        ct = -math.pi * mu * d * d * d
        return fx, fy, fz, ct * rx, ct * ry, ct * rz
    return fx, fy, fz, 0.0, 0.0, 0.0


@njit(cache=True, inline="always")
def fluid_load_one(u, vorticity, v, omega, diameter, phi, model, p, force, moment):
    """:func:`fluid_load` of particle p into row p of ``force`` and ``moment`` (the body of
    :func:`fluid_forces_kernel` on every backend)."""
    f0, f1, f2, m0, m1, m2 = fluid_load((u[p, 0] - v[p, 0], u[p, 1] - v[p, 1], u[p, 2] - v[p, 2]),
                                        (vorticity[p, 0], vorticity[p, 1], vorticity[p, 2]),
                                        (omega[p, 0], omega[p, 1], omega[p, 2]), diameter[p], phi[p], model)
    force[p, 0] = f0
    force[p, 1] = f1
    force[p, 2] = f2
    moment[p, 0] = m0
    moment[p, 1] = m1
    moment[p, 2] = m2


@njit(cache=True, parallel=True)
def fluid_forces_kernel(u, vorticity, v, omega, diameter, phi, model, force, moment):
    """F_F (M, 3) into ``force`` and M_F (M, 3) into ``moment`` (overwritten), one
    :func:`fluid_load` per particle.

    u, vorticity, v, omega (M, 3);  diameter, phi (M,);  model the tuple of
    :meth:`FluidForceParams.model`: mu, rho_f floats and the switches drag, crowding, torque,
    saffman, magnus.
    """
    for p in prange(u.shape[0]):
        fluid_load_one(u, vorticity, v, omega, diameter, phi, model, p, force, moment)


def _vec(a, m, name, xp):
    a = xp.ascontiguousarray(xp.asarray(a), dtype=xp.float64)
    if a.shape != (m, 3):
        raise ValueError(f"{name} must have shape ({m}, 3), got {a.shape}")
    return a


def _per_particle(a, m, xp):
    """``a`` (a scalar or (M,)) as a C-contiguous float64 (M,) array of ``xp`` (a new array
    where ``a`` is broadcast, so never a read-only view)."""
    a = xp.asarray(a, dtype=xp.float64)
    return xp.ascontiguousarray(a) if a.shape == (m,) else xp.broadcast_to(a, (m,)).copy()


def check_force_inputs(params: FluidForceParams, u, vorticity, v, omega, diameter, phi=None, force=None,
                       moment=None, xp=np):
    """The inputs of :func:`fluid_forces` checked and made C-contiguous float64 arrays of the
    library ``xp``, with ``phi`` None as zeros and missing outputs allocated; returns them in
    the same order."""
    u = xp.ascontiguousarray(xp.asarray(u), dtype=xp.float64)
    m = u.shape[0]
    u = _vec(u, m, "u", xp)
    vorticity = _vec(vorticity, m, "vorticity", xp)
    v = _vec(v, m, "v", xp)
    omega = _vec(omega, m, "omega", xp)
    diameter = _per_particle(diameter, m, xp)
    phi = xp.zeros(m) if phi is None else _per_particle(phi, m, xp)
    if params.drag and params.crowding and m and not (float(phi.min()) >= 0.0 and float(phi.max()) < 1.0):
        raise ValueError(f"local volume fraction must lie in [0, 1) for the crowding "
                         f"correction, got range [{float(phi.min())}, {float(phi.max())}]")
    force = xp.empty((m, 3)) if force is None else force
    moment = xp.empty((m, 3)) if moment is None else moment
    for a, name in ((force, "force"), (moment, "moment")):
        if a.shape != (m, 3) or a.dtype != xp.float64 or not a.flags.c_contiguous:
            raise ValueError(f"{name} must be C-contiguous float64 ({m}, 3)")
    return u, vorticity, v, omega, diameter, phi, force, moment


def fluid_forces(params: FluidForceParams, u, vorticity, v, omega, diameter, phi=None,
                 force=None, moment=None) -> tuple[np.ndarray, np.ndarray]:
    """Fluid force F_F and torque M_F on M particles (eqs. 6-8 with Saffman and Magnus lift).

    u, vorticity : fluid velocity and vorticity at the centres (M, 3).
    v, omega : particle velocity and rotation rate (M, 3).   diameter : (M,) or scalar.
    phi : local volume fraction (M,) in [0, 1); ``None`` means 0 (isolated particles).
    force, moment : optional (M, 3) float64 outputs.   Returns (force, moment).
    """
    u, vorticity, v, omega, diameter, phi, force, moment = check_force_inputs(
        params, u, vorticity, v, omega, diameter, phi, force, moment)
    fluid_forces_kernel(u, vorticity, v, omega, diameter, phi, params.model(), force, moment)
    return force, moment
